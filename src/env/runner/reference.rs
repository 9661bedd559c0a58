//! Comparing the runner with rollouts of the original 2017 `RunEnv` (OpenSim): each open-loop
//! rollout file of a folder is replayed here from the same reset, and the two are set side by
//! side (`musclepat env compare DIR`, docs/runner.md's fidelity section).
//!
//! A rollout file (JSON) holds `name`, `difficulty`, `seed`, `actions` (`[N][18]` excitations in
//! the 2017 muscle order), `obs0` (the reset observation, the 2017 41 values) and `steps[k].obs`
//! (after step `k + 1`); the original kept stepping after a fall, and so does the replay.
//! A rollout whose every step excites one muscle at one level and the rest at another is a
//! *single-muscle* rollout; its baseline is the rollout of the folder whose every excitation
//! is that other level. A muscle's own effect is its rollout minus its baseline's, at the same
//! step, so the start's transient (the same in both) cancels.

use super::{N_MUSCLES, OBS_SIZE, RunEnv, RunnerConfig, muscle_names};
use crate::env::Env;
use crate::util::read_to_string;
use anyhow::{Context, Result, bail};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Observation indices of pelvis x and y, and of the six joint angles (hip, knee, ankle; right
/// then left) in the 2017 observation.
const PELVIS_X: usize = 1;
const PELVIS_Y: usize = 2;
const JOINTS: [usize; 6] = [6, 7, 8, 9, 10, 11];
/// Names of the six joint angles, in [`JOINTS`]' order.
pub const JOINT_NAMES: [&str; 6] = ["hip_r", "knee_r", "ankle_r", "hip_l", "knee_l", "ankle_l"];
/// The control steps the comparison reads besides the last: after 50 ms and after 100 ms.
pub const CHECK_STEPS: [usize; 2] = [5, 10];
/// The steps of each rollout's snapshots besides those and the last: the reset, 1 s.
const SNAPSHOT_STEPS: [usize; 4] = [0, 5, 10, 100];

/// One reference rollout, as read from its file.
#[derive(Debug, Clone)]
pub struct ReferenceRollout {
    /// The file's `name` (its stem when absent).
    pub name: String,
    /// The file it came from.
    pub path: PathBuf,
    /// Runner difficulty of its reset.
    pub difficulty: u32,
    /// Reset seed.
    pub seed: u64,
    /// The excitations of each step.
    pub actions: Vec<Vec<f32>>,
    /// The reset observation, then one per step.
    pub observations: Vec<Vec<f64>>,
}

impl ReferenceRollout {
    /// Read a rollout file, naming the file and the field on error.
    pub fn load(path: &Path) -> Result<Self> {
        let text = read_to_string(path)?;
        let v: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
        let field = |k: &str| v.get(k).with_context(|| format!("{}: no field `{k}`", path.display()));
        let numbers = |x: &serde_json::Value, what: &str, len: usize| -> Result<Vec<f64>> {
            let a = x
                .as_array()
                .with_context(|| format!("{}: `{what}` is not an array", path.display()))?;
            if a.len() != len {
                bail!("{}: `{what}` has {} numbers, expected {len}", path.display(), a.len());
            }
            a.iter()
                .map(|n| {
                    n.as_f64()
                        .with_context(|| format!("{}: `{what}` holds a non-number", path.display()))
                })
                .collect()
        };
        let name = match v.get("name").and_then(|n| n.as_str()) {
            Some(n) => n.to_string(),
            None => path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default(),
        };
        let difficulty = field("difficulty")?
            .as_u64()
            .with_context(|| format!("{}: `difficulty` is not a whole number", path.display()))? as u32;
        let seed = match field("seed")? {
            serde_json::Value::Null => 0,
            s => s
                .as_u64()
                .with_context(|| format!("{}: `seed` is not a whole number", path.display()))?,
        };
        let rows = field("actions")?
            .as_array()
            .with_context(|| format!("{}: `actions` is not an array", path.display()))?;
        let actions = rows
            .iter()
            .enumerate()
            .map(|(i, r)| {
                Ok(numbers(r, &format!("actions[{i}]"), N_MUSCLES)?
                    .into_iter()
                    .map(|x| x as f32)
                    .collect())
            })
            .collect::<Result<Vec<Vec<f32>>>>()?;
        let mut observations = vec![numbers(field("obs0")?, "obs0", OBS_SIZE)?];
        let steps = field("steps")?
            .as_array()
            .with_context(|| format!("{}: `steps` is not an array", path.display()))?;
        for (i, s) in steps.iter().enumerate() {
            let o = s
                .get("obs")
                .with_context(|| format!("{}: steps[{i}] has no `obs`", path.display()))?;
            observations.push(numbers(o, &format!("steps[{i}].obs"), OBS_SIZE)?);
        }
        if steps.len() > actions.len() {
            bail!("{}: {} steps for {} action rows", path.display(), steps.len(), actions.len());
        }
        if steps.is_empty() {
            bail!("{}: `steps` is empty", path.display());
        }
        Ok(Self {
            name,
            path: path.to_path_buf(),
            difficulty,
            seed,
            actions,
            observations,
        })
    }

    /// Every rollout file (`*.json`) of `dir`, by name.
    pub fn load_dir(dir: &Path) -> Result<Vec<Self>> {
        let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
            .with_context(|| format!("reading {}", dir.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "json"))
            .collect();
        paths.sort();
        if paths.is_empty() {
            bail!("{}: no rollout files (*.json)", dir.display());
        }
        paths.iter().map(|p| Self::load(p)).collect()
    }

    /// `(muscle, level, background)` when every step excites one muscle at `level` and every
    /// other at `background`.
    pub fn single_muscle(&self) -> Option<(usize, f32, f32)> {
        let first = self.actions.first()?;
        if self.actions.iter().any(|a| a != first) {
            return None;
        }
        let background = if first[0] == first[1] { first[0] } else { first[2] };
        let odd: Vec<usize> = (0..N_MUSCLES).filter(|&i| first[i] != background).collect();
        (odd.len() == 1).then(|| (odd[0], first[odd[0]], background))
    }

    /// The level when every excitation of every step is the same.
    fn constant(&self) -> Option<f32> {
        let x = *self.actions.first()?.first()?;
        self.actions.iter().flatten().all(|&a| a == x).then_some(x)
    }

    /// The first step after which the pelvis is below the fall height.
    pub fn fall_step(&self) -> Option<usize> {
        fall_step(&self.observations)
    }
}

use super::divergence::{Divergence, fall_step};

/// The replay of a reference rollout on the runner: its observations, the reset's then one
/// per step, going on after a fall as the original did; a blow-up (the runner's physics
/// guard) ends it, its step given, the rest NaN.
pub fn replay(cfg: &RunnerConfig, r: &ReferenceRollout) -> Result<(Vec<Vec<f64>>, Option<usize>)> {
    let mut env = RunEnv::new(RunnerConfig {
        difficulty: r.difficulty,
        observation: Default::default(),
        ..cfg.clone()
    });
    env.set_stop_at_falls(false);
    let mut out = vec![env.reset(Some(r.seed)).iter().map(|&x| f64::from(x)).collect()];
    for (i, a) in r.actions.iter().take(r.observations.len() - 1).enumerate() {
        let s = env.step(a).with_context(|| format!("{}: step {}", r.path.display(), i + 1))?;
        if s.info.blew_up {
            out.resize(r.observations.len(), vec![f64::NAN; OBS_SIZE]);
            return Ok((out, Some(i + 1)));
        }
        out.push(s.observation.iter().map(|&x| f64::from(x)).collect());
    }
    Ok((out, None))
}

/// Where one rollout stands at one step, here and in the reference.
#[derive(Debug, Clone, Serialize)]
pub struct Snapshot {
    /// Control step (0: the reset).
    pub step: usize,
    /// Pelvis x and y (m), reference then runner.
    pub pelvis_x: [f64; 2],
    /// Pelvis y (m), reference then runner.
    pub pelvis_y: [f64; 2],
    /// The six joint angles (rad, [`JOINT_NAMES`]), reference then runner.
    pub joints: [[f64; 6]; 2],
}

/// One rollout replayed.
#[derive(Debug, Clone, Serialize)]
pub struct RolloutComparison {
    /// Rollout name.
    pub name: String,
    /// Steps compared.
    pub steps: usize,
    /// First step with the pelvis below 0.65 m: reference, runner.
    pub fall_step: [Option<usize>; 2],
    /// The step at which the runner blew up, if it did (later values are NaN).
    pub blew_up_at: Option<usize>,
    /// The reset, 50 ms, 100 ms, 1 s and the last step.
    pub snapshots: Vec<Snapshot>,
    /// How far the replay parts from the reference (the marks of [`super::divergence`]).
    pub divergence: Divergence,
}

/// A single-muscle rollout's own effect (rollout minus baseline) on the six joint angles.
#[derive(Debug, Clone, Serialize)]
pub struct MuscleEffect {
    /// Rollout name.
    pub name: String,
    /// The muscle excited.
    pub muscle: String,
    /// Its baseline rollout.
    pub baseline: String,
    /// Control step of each row of `effects`.
    pub steps: Vec<usize>,
    /// Per step: the six angles' effects (rad), reference then runner.
    pub effects: Vec<[[f64; 6]; 2]>,
}

impl MuscleEffect {
    /// Angles whose effect has the same sign here as in the reference after `step`, and those
    /// counted (all six, or with `min` those whose reference effect is at least `min` rad);
    /// none when the rollout is shorter.
    pub fn agreeing(&self, step: usize, min: f64) -> (usize, usize) {
        let Some(k) = self.steps.iter().position(|&s| s == step) else {
            return (0, 0);
        };
        let [r, o] = self.effects[k];
        let counted: Vec<usize> = (0..6).filter(|&j| r[j].abs() >= min).collect();
        let same = counted.iter().filter(|&&j| r[j].signum() == o[j].signum()).count();
        (same, counted.len())
    }
}

/// Everything a folder of rollouts shows.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    /// Per rollout.
    pub rollouts: Vec<RolloutComparison>,
    /// Per single-muscle rollout with a baseline in the folder.
    pub effects: Vec<MuscleEffect>,
}

/// Effects below this size (rad) in the reference are listed but not counted by
/// [`Comparison::sign_agreement`]`(.., true)`: OpenSim's adaptive integrator runs at 1e-3.
pub const CLEAR_EFFECT: f64 = 0.01;

impl Comparison {
    /// The share of own-effect signs agreeing after `step` over every single-muscle rollout
    /// (with `clear`, only effects of at least [`CLEAR_EFFECT`] in the reference), and the
    /// count behind it.
    pub fn sign_agreement(&self, step: usize, clear: bool) -> (f64, usize) {
        let min = if clear { CLEAR_EFFECT } else { 0.0 };
        let (same, n) = self
            .effects
            .iter()
            .map(|e| e.agreeing(step, min))
            .fold((0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
        (same as f64 / n.max(1) as f64, n)
    }

    /// One JSON object per measurement (`name`, `value`, `unit`, and the reference's value).
    pub fn measurements(&self) -> Vec<serde_json::Value> {
        use serde_json::json;
        let mut out = Vec::new();
        for r in &self.rollouts {
            out.push(
                json!({"name": format!("compare/{}/fall_step", r.name), "value": r.fall_step[1], "unit": "step",
                "reference": r.fall_step[0], "blew_up_at": r.blew_up_at}),
            );
            let d = &r.divergence;
            let pair = |p: Option<[f64; 2]>, k: usize| p.map(|p| p[k]);
            out.push(
                json!({"name": format!("compare/{}/joint_rms_0_3s", r.name), "value": d.joint_rms_0_3s, "unit": "rad",
                "goal": super::divergence::GOAL_RMS}),
            );
            out.push(
                json!({"name": format!("compare/{}/first_parted_step", r.name), "value": d.first_parted_step, "unit": "step",
                "threshold_rad": super::divergence::PARTED}),
            );
            out.push(
                json!({"name": format!("compare/{}/pelvis_x_1s", r.name), "value": pair(d.pelvis_x_1s, 1), "unit": "m",
                "reference": pair(d.pelvis_x_1s, 0)}),
            );
            out.push(
                json!({"name": format!("compare/{}/pelvis_vx_1s", r.name), "value": pair(d.pelvis_vx_1s, 1), "unit": "m/s",
                "reference": pair(d.pelvis_vx_1s, 0)}),
            );
            out.push(
                json!({"name": format!("compare/{}/marks_hold", r.name), "value": d.holds(), "unit": "bool",
                "rms": d.rms_holds(), "pelvis_x": d.pelvis_holds(), "fall": d.fall_holds()}),
            );
            for s in &r.snapshots {
                let at = format!("compare/{}/step_{}", r.name, s.step);
                out.push(json!({"name": format!("{at}/pelvis_x"), "value": s.pelvis_x[1], "unit": "m", "reference": s.pelvis_x[0]}));
                out.push(json!({"name": format!("{at}/pelvis_y"), "value": s.pelvis_y[1], "unit": "m", "reference": s.pelvis_y[0]}));
                for (j, n) in JOINT_NAMES.iter().enumerate() {
                    out.push(json!({"name": format!("{at}/{n}"), "value": s.joints[1][j], "unit": "rad", "reference": s.joints[0][j]}));
                }
            }
        }
        for step in CHECK_STEPS {
            for clear in [false, true] {
                let (share, n) = self.sign_agreement(step, clear);
                let which = if clear { "clear_effects" } else { "all" };
                out.push(
                    json!({"name": format!("compare/single_muscle_signs/step_{step}/{which}"), "value": share,
                    "unit": "share agreeing", "count": n}),
                );
            }
        }
        out
    }

    /// The tables as text: each rollout's fall step and snapshots, then the signs.
    pub fn table(&self) -> String {
        let mut t = String::new();
        t += "rollout             step  source     pelvis_x pelvis_y   hip_r  knee_r ankle_r   hip_l  knee_l ankle_l\n";
        for r in &self.rollouts {
            let fs = |f: Option<usize>| f.map_or("-".to_string(), |s| s.to_string());
            for s in &r.snapshots {
                for (k, src) in ["OpenSim", "musclepat"].iter().enumerate() {
                    t += &format!(
                        "{:<19} {:>4}  {:<9} {:>9.3} {:>8.3}",
                        r.name, s.step, src, s.pelvis_x[k], s.pelvis_y[k]
                    );
                    for v in s.joints[k] {
                        t += &format!(" {v:>7.3}");
                    }
                    t += "\n";
                }
            }
            t += &format!(
                "{:<19} first fall (pelvis y < 0.65): OpenSim step {}, musclepat step {}{}\n\n",
                r.name,
                fs(r.fall_step[0]),
                fs(r.fall_step[1]),
                r.blew_up_at.map_or(String::new(), |s| format!("; musclepat blew up at step {s}"))
            );
        }
        t += &self.divergence_table();
        if self.effects.is_empty() {
            return t;
        }
        t += "own effect signs (rollout minus baseline; OpenSim / musclepat, + - per angle: hip_r knee_r ankle_r hip_l knee_l ankle_l)\n";
        for e in &self.effects {
            for (k, step) in e.steps.iter().enumerate() {
                let sign = |v: f64| if v >= 0.0 { '+' } else { '-' };
                let [r, o] = e.effects[k];
                let (same, n) = e.agreeing(*step, 0.0);
                let rs: String = r.iter().map(|&v| sign(v)).collect();
                let os: String = o.iter().map(|&v| sign(v)).collect();
                t += &format!("{:<24} step {step:>3}  {rs} / {os}  {same}/{n}\n", e.name);
            }
        }
        for step in CHECK_STEPS {
            let (all, n) = self.sign_agreement(step, false);
            let (clear, m) = self.sign_agreement(step, true);
            t += &format!(
                "signs agreeing at step {step} ({} ms): {:.1}% of {n}; {:.1}% of the {m} of at least {CLEAR_EFFECT} rad\n",
                step * 10,
                100.0 * all,
                100.0 * clear
            );
        }
        t
    }
}

impl Comparison {
    /// The divergence marks, a row per rollout, then how many hold.
    pub fn divergence_table(&self) -> String {
        use super::divergence::{GOAL_FALL_STEPS, GOAL_PELVIS_X, GOAL_RMS};
        let opt = |v: Option<usize>| v.map_or("-".to_string(), |s| s.to_string());
        let pair = |p: Option<[f64; 2]>| p.map_or("-".to_string(), |[r, o]| format!("{r:.2} / {o:.2}"));
        let mut t = format!(
            "divergence (OpenSim / musclepat); marks: RMS <= {GOAL_RMS} rad over 0.3 s, pelvis x at 1 s within {:.0}%, falls within {GOAL_FALL_STEPS} steps\n",
            100.0 * GOAL_PELVIS_X
        );
        t += &format!(
            "{:<44} {:>8} {:>7} {:>15} {:>15} {:>11}  marks\n",
            "rollout", "rms 0.3s", "parted", "pelvis x 1s", "vx 1s", "fall"
        );
        let mut held = 0;
        for r in &self.rollouts {
            let d = &r.divergence;
            held += usize::from(d.holds());
            let mark = |ok: bool| if ok { "ok" } else { "--" };
            t += &format!(
                "{:<44} {:>8.4} {:>7} {:>15} {:>15} {:>11}  {} {} {}\n",
                r.name,
                d.joint_rms_0_3s,
                opt(d.first_parted_step),
                pair(d.pelvis_x_1s),
                pair(d.pelvis_vx_1s),
                format!("{} / {}", opt(d.fall_step[0]), opt(d.fall_step[1])),
                mark(d.rms_holds()),
                mark(d.pelvis_holds()),
                mark(d.fall_holds())
            );
        }
        t += &format!("every mark holds on {held} of {} rollouts\n\n", self.rollouts.len());
        t
    }
}

fn snapshot(step: usize, reference: &[Vec<f64>], ours: &[Vec<f64>]) -> Snapshot {
    let (r, o) = (&reference[step], &ours[step]);
    Snapshot {
        step,
        pelvis_x: [r[PELVIS_X], o[PELVIS_X]],
        pelvis_y: [r[PELVIS_Y], o[PELVIS_Y]],
        joints: [JOINTS.map(|j| r[j]), JOINTS.map(|j| o[j])],
    }
}

/// Replay every rollout of `rollouts` on the runner `cfg` and set them beside the reference.
pub fn compare(cfg: &RunnerConfig, rollouts: &[ReferenceRollout]) -> Result<Comparison> {
    let (replays, blowups): (Vec<Vec<Vec<f64>>>, Vec<Option<usize>>) = rollouts
        .iter()
        .map(|r| replay(cfg, r))
        .collect::<Result<Vec<_>>>()?
        .into_iter()
        .unzip();
    let names = muscle_names();
    let mut out = Comparison {
        rollouts: Vec::new(),
        effects: Vec::new(),
    };
    for ((r, ours), &blew_up_at) in rollouts.iter().zip(&replays).zip(&blowups) {
        let last = r.observations.len() - 1;
        let mut at: Vec<usize> = SNAPSHOT_STEPS.into_iter().filter(|&s| s < last).collect();
        at.push(last);
        out.rollouts.push(RolloutComparison {
            name: r.name.clone(),
            steps: last,
            fall_step: [r.fall_step(), fall_step(ours)],
            blew_up_at,
            snapshots: at.iter().map(|&s| snapshot(s, &r.observations, ours)).collect(),
            divergence: Divergence::of(&r.observations, ours),
        });
        let Some((muscle, _, background)) = r.single_muscle() else {
            continue;
        };
        let base = rollouts
            .iter()
            .position(|b| b.constant() == Some(background) && b.observations.len() >= r.observations.len());
        let Some(b) = base else {
            continue;
        };
        let steps: Vec<usize> = CHECK_STEPS.iter().copied().filter(|&s| s <= last).collect();
        let effect = |obs: &[Vec<f64>], base: &[Vec<f64>], s: usize| JOINTS.map(|j| obs[s][j] - base[s][j]);
        out.effects.push(MuscleEffect {
            name: r.name.clone(),
            muscle: names[muscle].clone(),
            baseline: rollouts[b].name.clone(),
            effects: steps
                .iter()
                .map(|&s| [effect(&r.observations, &rollouts[b].observations, s), effect(ours, &replays[b], s)])
                .collect(),
            steps,
        });
    }
    Ok(out)
}

/// [`compare`] on every rollout file of `dir`.
pub fn compare_dir(cfg: &RunnerConfig, dir: &Path) -> Result<Comparison> {
    compare(cfg, &ReferenceRollout::load_dir(dir)?)
}
