//! Observation features and reward shaping for learning on the runner — both opt-in
//! ([`ObservationConfig`], [`Shaping`]); by default the runner gives the exact 2017 observation
//! and reward.
//!
//! # The feature frame (49 values), and its fixed normalisation
//! Every entry is `(value - offset) / scale` with the constants below, then clipped to ±10.
//! The constants are fixed, not a running filter: the 2017 observation holds constants (the
//! psoas strengths at difficulty 0, `[100, 0, 0]` with no obstacle ahead) that a running filter
//! would divide by a vanishing spread, and fixed constants keep a trained agent valid on any
//! later run.
//!
//! | entries | value | offset | scale |
//! |---|---|---|---|
//! | `pelvis_tilt` | pelvis rotation (rad) | 0 | 0.3 |
//! | `pelvis_y` | pelvis height (m) | 0.9 | 0.1 |
//! | `pelvis_tilt_speed` | rad/s | 0 | 3 |
//! | `pelvis_vx`, `pelvis_vy` | pelvis velocity (m/s) | 0 | 2 |
//! | 6 joint angles (`hip_flexion_r` …) | rad | 0 | 1 |
//! | 6 joint speeds | rad/s | 0 | 10 |
//! | `com_dx`, `com_dy` | centre of mass relative to the pelvis (m) | 0 | 0.2 |
//! | `com_vx`, `com_vy` | centre-of-mass velocity (m/s) | 0 | 2 |
//! | `head_dx/dy`, `torso_dx/dy` | relative to the pelvis (m) | 0 | 0.5 |
//! | `toes_r_dx`, `talus_r_dx` … | feet x relative to the pelvis (m) | 0 | 0.5 |
//! | `toes_r_y`, `talus_r_y` … | feet height above the floor (m) | 0 | 0.2 |
//! | `toes_r_vx/vy`, `talus_r_vx/vy` … | feet velocity (m/s, exact, not differenced) | 0 | 2 |
//! | `strength_iliopsoas_r/l` | psoas strength factor | 1 | 0.1 |
//! | `next_obstacle_dx/y/r` | next obstacle ahead: dx clipped to [0, 3] m; none: (3, 0, 0) | 0 | 1.5 / 0.1 / 0.1 |
//! | `prev_obstacle_dx/y/r` | the last obstacle passed, kept in view while the feet cross it: dx clipped to [-3, 0]; none: (-3, 0, 0) | 0 | 1.5 / 0.1 / 0.1 |
//!
//! Right entries come before left ones, so the mirror map swaps each `_r` entry with its `_l`.
//! With `history = h`, the observation is the current frame followed by the frames `lag`,
//! `2 lag`, … `h lag` control steps back (the seed teams' frame stack; at the episode start the
//! oldest frames repeat the first).

use serde::{Deserialize, Serialize};

/// What the runner observes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObservationConfig {
    /// The 49-value normalised feature frame (module docs) instead of the 2017 41 values.
    pub features: bool,
    /// Past feature frames appended (frame stack; features only) (0-64; default 0).
    pub history: usize,
    /// Control steps between stacked frames (0-1000, 0 read as 1; default 4).
    pub history_lag: usize,
    /// Observed obstacle radii rounded up to a multiple of this (m; 0, the default: exact):
    /// IMCL's ceiling (2017, 4th), obstacles seen a little larger than they are and in fewer
    /// sizes. The physics keeps the true radius.
    pub obstacle_radius_ceil: f64,
}

impl ObservationConfig {
    /// The radius an obstacle of radius `r` is observed with.
    pub fn observed_radius(&self, r: f64) -> f64 {
        let q = self.obstacle_radius_ceil;
        if q > 0.0 { (r / q).ceil() * q } else { r }
    }
}

impl Default for ObservationConfig {
    fn default() -> Self {
        Self {
            features: false,
            history: 0,
            history_lag: 4,
            obstacle_radius_ceil: 0.0,
        }
    }
}

/// Optional reward shaping, added to the 2017 reward in `info.shaping` (the step's `reward`
/// stays the true 2017 reward, which every evaluation reports). All rates are per second of
/// simulated time, so they compare directly with the true reward's 1 per metre (1 per m/s).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Shaping {
    /// Extra reward per second per m/s of pelvis forward speed, capped at `velocity_cap`.
    pub velocity: f64,
    /// Forward speed above this earns no velocity bonus (m/s): a lunge or a fall forward earns
    /// no more than running at the cap.
    pub velocity_cap: f64,
    /// Reward per second for staying up.
    pub alive: f64,
    /// Penalty per second per (m/s)^2 of the pelvis forward speed's distance from
    /// `velocity_target` (osim-rl 2018's `9 - (vx - 3)^2`, scaled): with `alive`, standing
    /// still earns `alive - velocity_match * velocity_target^2` and only running at the target
    /// earns the whole `alive`. Default 0 (off).
    pub velocity_match: f64,
    /// The forward speed `velocity_match` rewards most (m/s; default 2).
    pub velocity_target: f64,
    /// Whether `velocity_match` also penalises speeds above `velocity_target` (default true,
    /// osim-rl 2018's two-sided term); false makes the target a floor that running faster
    /// never costs, so with an uncapped `velocity` nothing stops an agent outrunning it.
    pub velocity_match_above: bool,
    /// Reward per second per radian of knee flexion, up to 0.5 rad per knee.
    pub knee_bend: f64,
    /// Penalty per second per straight leg (knee flexed less than 0.1 rad).
    pub straight_leg: f64,
    /// One-off penalty when the episode ends by a fall.
    pub fall: f64,
    /// Penalty per release rebound ([`super::RunEnv::release_rebounds`]: a foot's
    /// heel-releases-toe state switching back within 10 ms). OpenSim's integrator crawls
    /// through such chatter (minutes per 10 ms step), so a gait that lives on it does not run
    /// there. Default 0 (off).
    pub release_rebound: f64,
}

impl Default for Shaping {
    fn default() -> Self {
        Self {
            velocity: 0.0,
            velocity_cap: 3.0,
            alive: 0.0,
            velocity_match: 0.0,
            velocity_target: 2.0,
            velocity_match_above: true,
            knee_bend: 0.0,
            straight_leg: 0.0,
            fall: 0.0,
            release_rebound: 0.0,
        }
    }
}

impl Shaping {
    /// Reject terms that cannot mean anything, naming the field.
    pub fn check(&self) -> anyhow::Result<()> {
        let terms = [
            ("velocity", self.velocity),
            ("velocity_cap", self.velocity_cap),
            ("alive", self.alive),
            ("velocity_match", self.velocity_match),
            ("velocity_target", self.velocity_target),
            ("knee_bend", self.knee_bend),
            ("straight_leg", self.straight_leg),
            ("fall", self.fall),
            ("release_rebound", self.release_rebound),
        ];
        for (name, x) in terms {
            if !x.is_finite() {
                anyhow::bail!("runner.shaping.{name} must be a finite number, got {x}");
            }
        }
        if self.release_rebound < 0.0 {
            anyhow::bail!(
                "runner.shaping.release_rebound must be >= 0 (a penalty per rebound), got {}",
                self.release_rebound
            );
        }
        if self.velocity_match < 0.0 {
            anyhow::bail!(
                "runner.shaping.velocity_match must be >= 0 (a penalty weight), got {}",
                self.velocity_match
            );
        }
        Ok(())
    }

    /// True when every term is off.
    pub fn is_off(&self) -> bool {
        self.velocity == 0.0
            && self.alive == 0.0
            && self.velocity_match == 0.0
            && self.knee_bend == 0.0
            && self.straight_leg == 0.0
            && self.fall == 0.0
            && self.release_rebound == 0.0
    }

    /// The shaping of one control step of `dt` seconds: pelvis forward speed `vx`, knee angles
    /// (negative = flexed, the model's convention), whether the step ended in a fall, and the
    /// step's release rebounds.
    pub fn bonus(&self, dt: f64, vx: f64, knees: [f64; 2], fell: bool, rebounds: u64) -> f64 {
        if self.is_off() {
            return 0.0;
        }
        let bend: f64 = knees.iter().map(|k| (-k).clamp(0.0, 0.5)).sum();
        let straight = knees.iter().filter(|&&k| k > -0.1).count() as f64;
        let off_target = if self.velocity_match_above {
            vx - self.velocity_target
        } else {
            (vx - self.velocity_target).min(0.0)
        };
        let rate = self.velocity * vx.min(self.velocity_cap) + self.alive - self.velocity_match * off_target * off_target
            + self.knee_bend * bend
            - self.straight_leg * straight;
        rate * dt - if fell { self.fall } else { 0.0 } - self.release_rebound * rebounds as f64
    }
}

/// Values of a feature frame before normalisation (world metres, seconds, radians): what
/// [`frame`] normalises, public so that another simulator's state (the 2017 env's, through
/// `musclepat.opensim`) gives an agent the observation it was trained on.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FrameInput {
    /// tilt, x, y, tilt speed, vx, vy.
    pub pelvis: [f64; 6],
    /// Joint angles `[side][hip, knee, ankle]`, side 0 = right.
    pub q: [[f64; 3]; 2],
    /// Joint speeds.
    pub qd: [[f64; 3]; 2],
    /// Centre of mass x, y, vx, vy.
    pub com: [f64; 4],
    /// Head body origin.
    pub head: [f64; 2],
    /// Torso body origin.
    pub torso: [f64; 2],
    /// Per side: toes body origin.
    pub toes: [[f64; 2]; 2],
    /// Per side: talus body origin (the foot's).
    pub talus: [[f64; 2]; 2],
    /// Per side: toes velocity.
    pub toes_vel: [[f64; 2]; 2],
    /// Per side: talus velocity.
    pub talus_vel: [[f64; 2]; 2],
    /// Psoas strength per side.
    pub psoas: [f64; 2],
    /// Next obstacle ahead `(x, y, r)`.
    pub next: Option<[f64; 3]>,
    /// The last obstacle passed.
    pub prev: Option<[f64; 3]>,
}

/// Length of one feature frame.
pub const FRAME_SIZE: usize = 49;

const SIDES: [&str; 2] = ["r", "l"];
const JOINTS: [&str; 3] = ["hip_flexion", "knee_angle", "ankle_angle"];

/// Names of one feature frame's entries, in order.
pub fn frame_names() -> Vec<String> {
    let mut n: Vec<String> = ["pelvis_tilt", "pelvis_y", "pelvis_tilt_speed", "pelvis_vx", "pelvis_vy"]
        .map(String::from)
        .to_vec();
    for s in SIDES {
        n.extend(JOINTS.iter().map(|j| format!("{j}_{s}")));
    }
    for s in SIDES {
        n.extend(JOINTS.iter().map(|j| format!("{j}_{s}_speed")));
    }
    n.extend(["com_dx", "com_dy", "com_vx", "com_vy", "head_dx", "head_dy", "torso_dx", "torso_dy"].map(String::from));
    for s in SIDES {
        for p in ["toes", "talus"] {
            n.extend([
                format!("{p}_{s}_dx"),
                format!("{p}_{s}_y"),
                format!("{p}_{s}_vx"),
                format!("{p}_{s}_vy"),
            ]);
        }
    }
    n.extend(["strength_iliopsoas_r", "strength_iliopsoas_l"].map(String::from));
    for o in ["next", "prev"] {
        n.extend(["dx", "y", "r"].map(|c| format!("{o}_obstacle_{c}")));
    }
    n
}

/// Names of a whole observation with `history` stacked frames (`_t-K` marks a frame K control
/// steps back).
pub fn observation_names(cfg: &ObservationConfig) -> Vec<String> {
    let base = frame_names();
    let mut names = base.clone();
    for h in 1..=cfg.history {
        let lag = h * cfg.history_lag.max(1);
        names.extend(base.iter().map(|n| format!("{n}_t-{lag}")));
    }
    names
}

/// Mirror permutation of one frame: each `_r` entry swaps with its `_l` twin.
pub fn frame_mirror() -> Vec<usize> {
    let names = frame_names();
    names
        .iter()
        .enumerate()
        .map(|(i, n)| {
            let twin = if n.contains("_r_") || n.ends_with("_r") {
                n.replacen("_r", "_l", 1)
            } else if n.contains("_l_") || n.ends_with("_l") {
                n.replacen("_l", "_r", 1)
            } else {
                return i;
            };
            names.iter().position(|m| *m == twin).unwrap_or(i)
        })
        .collect()
}

/// One normalised frame ([`FRAME_SIZE`] values, the table in the module docs).
pub fn frame(x: &FrameInput) -> Vec<f32> {
    let [tilt, px, py, wz, vx, vy] = x.pelvis;
    let mut o: Vec<f64> = Vec::with_capacity(FRAME_SIZE);
    o.extend([tilt / 0.3, (py - 0.9) / 0.1, wz / 3.0, vx / 2.0, vy / 2.0]);
    for s in 0..2 {
        o.extend(x.q[s]);
    }
    for s in 0..2 {
        o.extend(x.qd[s].map(|v| v / 10.0));
    }
    o.extend([(x.com[0] - px) / 0.2, (x.com[1] - py) / 0.2, x.com[2] / 2.0, x.com[3] / 2.0]);
    o.extend([
        (x.head[0] - px) / 0.5,
        (x.head[1] - py) / 0.5,
        (x.torso[0] - px) / 0.5,
        (x.torso[1] - py) / 0.5,
    ]);
    for s in 0..2 {
        for (p, v) in [(x.toes[s], x.toes_vel[s]), (x.talus[s], x.talus_vel[s])] {
            o.extend([(p[0] - px) / 0.5, p[1] / 0.2, v[0] / 2.0, v[1] / 2.0]);
        }
    }
    o.extend(x.psoas.map(|s| (s - 1.0) / 0.1));
    let obstacle = |ob: Option<[f64; 3]>, none: f64, lo: f64, hi: f64| match ob {
        Some([ox, oy, r]) => [(ox - px).clamp(lo, hi) / 1.5, oy / 0.1, r / 0.1],
        None => [none / 1.5, 0.0, 0.0],
    };
    o.extend(obstacle(x.next, 3.0, 0.0, 3.0));
    o.extend(obstacle(x.prev, -3.0, -3.0, 0.0));
    debug_assert_eq!(o.len(), FRAME_SIZE);
    o.into_iter().map(|v| v.clamp(-10.0, 10.0) as f32).collect()
}

/// The next obstacle ahead of the pelvis at `px` (the first whose far edge `x + r` is not
/// behind it, as the 2017 env's) and the last one passed, each `[x, y, observed r]`.
pub fn obstacles_around(obstacles: &[super::Obstacle], px: f64, cfg: &ObservationConfig) -> (Option<[f64; 3]>, Option<[f64; 3]>) {
    let seen = |o: &super::Obstacle| [o.x, o.y, cfg.observed_radius(o.r)];
    let next = obstacles.iter().find(|ob| ob.x + ob.r >= px).map(seen);
    let prev = obstacles.iter().rev().find(|ob| ob.x + ob.r < px).map(seen);
    (next, prev)
}

/// A ring of past frames giving the stacked observation.
#[derive(Debug, Clone, Default)]
pub struct History {
    frames: std::collections::VecDeque<Vec<f32>>,
}

impl History {
    /// Push the newest frame (after a reset: `clear` first) and return the stacked observation.
    pub fn observe(&mut self, cfg: &ObservationConfig, frame: Vec<f32>) -> Vec<f32> {
        let lag = cfg.history_lag.max(1);
        let keep = cfg.history * lag + 1;
        self.frames.push_front(frame);
        self.frames.truncate(keep);
        let mut o = self.frames[0].clone();
        for h in 1..=cfg.history {
            let f = &self.frames[(h * lag).min(self.frames.len() - 1)];
            o.extend_from_slice(f);
        }
        o
    }
    /// Forget the episode.
    pub fn clear(&mut self) {
        self.frames.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_mirror_pair_up() {
        let n = frame_names();
        assert_eq!(n.len(), FRAME_SIZE);
        let m = frame_mirror();
        for (i, &j) in m.iter().enumerate() {
            assert_eq!(m[j], i, "{} <-> {}", n[i], n[j]);
            let swaps_side = n[i].contains("_r") || n[i].contains("_l");
            if swaps_side && !n[i].contains("obstacle") {
                assert_ne!(i, j, "{} has no twin", n[i]);
            }
        }
        assert_eq!(n[m[n.iter().position(|x| x == "toes_r_vy").unwrap()]], "toes_l_vy");
    }

    #[test]
    fn history_stacks_lagged_frames() {
        let cfg = ObservationConfig {
            features: true,
            history: 2,
            history_lag: 2,
            ..Default::default()
        };
        let mut h = History::default();
        let o = h.observe(&cfg, vec![0.0]);
        assert_eq!(o, vec![0.0, 0.0, 0.0]);
        for t in 1..=5 {
            let o = h.observe(&cfg, vec![t as f32]);
            let back = |k: i32| (t - k).max(0) as f32;
            assert_eq!(o, vec![t as f32, back(2), back(4)]);
        }
    }

    #[test]
    fn shaping_terms() {
        let s = Shaping {
            velocity: 1.0,
            velocity_cap: 2.0,
            alive: 0.5,
            velocity_match: 0.25,
            velocity_target: 3.0,
            velocity_match_above: true,
            knee_bend: 1.0,
            straight_leg: 2.0,
            fall: 3.0,
            release_rebound: 0.5,
        };
        // 5 m/s is capped at 2 and 2 m/s off the target (-0.25 * 4); knees -1 (capped 0.5)
        // and 0 (straight: -2).
        let b = s.bonus(0.1, 5.0, [-1.0, 0.0], false, 0);
        assert!((b - 0.1 * (2.0 + 0.5 - 1.0 + 0.5 - 2.0)).abs() < 1e-12);
        assert!((s.bonus(0.1, 5.0, [-1.0, 0.0], true, 0) - (b - 3.0)).abs() < 1e-12);
        assert!((s.bonus(0.1, 5.0, [-1.0, 0.0], false, 2) - (b - 1.0)).abs() < 1e-12);
        let reward_chatter = Shaping {
            release_rebound: -1.0,
            ..Shaping::default()
        };
        assert!(format!("{:#}", reward_chatter.check().unwrap_err()).contains("release_rebound must be >= 0"));
        assert_eq!(Shaping::default().bonus(0.1, 5.0, [0.0, 0.0], true, 0), 0.0);
        // At the target the match costs nothing; standing costs velocity_match * target^2.
        let m = Shaping {
            alive: 1.0,
            velocity_match: 0.25,
            ..Shaping::default()
        };
        assert!((m.bonus(0.1, 2.0, [0.0, 0.0], false, 0) - 0.1).abs() < 1e-12);
        assert!(m.bonus(0.1, 0.0, [0.0, 0.0], false, 0).abs() < 1e-12);
        // Two-sided, 4 m/s costs as 0 does; as a floor it costs nothing, and faster uncapped
        // velocity earns more.
        assert!((m.bonus(0.1, 4.0, [0.0, 0.0], false, 0) - m.bonus(0.1, 0.0, [0.0, 0.0], false, 0)).abs() < 1e-12);
        let floor = Shaping {
            velocity: 1.0,
            velocity_cap: 100.0,
            velocity_match_above: false,
            ..m.clone()
        };
        assert!((floor.bonus(0.1, 4.0, [0.0, 0.0], false, 0) - 0.1 * (4.0 + 1.0)).abs() < 1e-12);
        assert!((floor.bonus(0.1, 1.0, [0.0, 0.0], false, 0) - 0.1 * (1.0 + 1.0 - 0.25)).abs() < 1e-12);
        assert!(floor.bonus(0.1, 6.0, [0.0, 0.0], false, 0) > floor.bonus(0.1, 4.0, [0.0, 0.0], false, 0));
        let bad = Shaping {
            velocity_match: -1.0,
            ..m.clone()
        }
        .check()
        .unwrap_err()
        .to_string();
        assert!(bad.contains("runner.shaping.velocity_match"), "{bad}");
        let bad = Shaping { alive: f64::NAN, ..m }.check().unwrap_err().to_string();
        assert!(bad.contains("runner.shaping.alive"), "{bad}");
    }
}
