//! How far a replay of a recorded agent's excitations parts from the 2017 env's rollout of the
//! same excitations: the issue-62 marks, per rollout (`musclepat env compare`'s divergence
//! table).
//!
//! The marks (the goal for the physics that transfers): joint-angle RMS over the first 0.3 s
//! at most [`GOAL_RMS`], pelvis x at 1 s within [`GOAL_PELVIS_X`] of OpenSim's, and the first
//! fall within [`GOAL_FALL_STEPS`] of OpenSim's (both falling, or neither, within the rollout).

use serde::Serialize;

/// Observation indices (the 2017 41 values): pelvis x, y, vx and the six joint angles.
const PELVIS_X: usize = 1;
const PELVIS_Y: usize = 2;
const PELVIS_VX: usize = 4;
const JOINTS: [usize; 6] = [6, 7, 8, 9, 10, 11];
/// Control steps in 0.3 s and 1 s.
pub const RMS_STEPS: usize = 30;
/// The step of the 1 s marks.
pub const ONE_SECOND: usize = 100;
/// A joint that differs by more than this (rad) has parted.
pub const PARTED: f64 = 0.1;
/// Goal: joint-angle RMS over the first 0.3 s (rad).
pub const GOAL_RMS: f64 = 0.03;
/// Goal: pelvis x at 1 s within this share of OpenSim's.
pub const GOAL_PELVIS_X: f64 = 0.05;
/// Goal: first falls within this many steps.
pub const GOAL_FALL_STEPS: usize = 10;

/// One rollout's divergence (OpenSim first in each pair).
#[derive(Debug, Clone, Serialize)]
pub struct Divergence {
    /// RMS over the six joint angles and the first [`RMS_STEPS`] steps (rad; fewer steps when
    /// the rollout is shorter).
    pub joint_rms_0_3s: f64,
    /// The first step at which any joint angle differs by more than [`PARTED`] rad.
    pub first_parted_step: Option<usize>,
    /// Pelvis x at 1 s (m), when the rollout reaches it.
    pub pelvis_x_1s: Option<[f64; 2]>,
    /// Pelvis forward speed at 1 s (m/s).
    pub pelvis_vx_1s: Option<[f64; 2]>,
    /// First step with the pelvis below 0.65 m, within the rollout.
    pub fall_step: [Option<usize>; 2],
    /// Steps compared.
    pub steps: usize,
}

/// The first step after which the pelvis is below the fall height.
pub fn fall_step(observations: &[Vec<f64>]) -> Option<usize> {
    observations
        .iter()
        .skip(1)
        .position(|o| o[PELVIS_Y] < super::FALL_HEIGHT)
        .map(|k| k + 1)
}

impl Divergence {
    /// Compare `ours` with `reference` (each the reset's observation, then one per step).
    pub fn of(reference: &[Vec<f64>], ours: &[Vec<f64>]) -> Self {
        let steps = reference.len().min(ours.len()).saturating_sub(1);
        let upto = steps.min(RMS_STEPS);
        let (mut sq, mut n) = (0.0, 0usize);
        for k in 1..=upto {
            for j in JOINTS {
                sq += (reference[k][j] - ours[k][j]).powi(2);
                n += 1;
            }
        }
        let parted = (1..=steps).find(|&k| {
            JOINTS.iter().any(|&j| {
                let d = (reference[k][j] - ours[k][j]).abs();
                d > PARTED || d.is_nan()
            })
        });
        let at = |i: usize| (steps >= ONE_SECOND).then(|| [reference[ONE_SECOND][i], ours[ONE_SECOND][i]]);
        Self {
            joint_rms_0_3s: if n > 0 { (sq / n as f64).sqrt() } else { f64::NAN },
            first_parted_step: parted,
            pelvis_x_1s: at(PELVIS_X),
            pelvis_vx_1s: at(PELVIS_VX),
            fall_step: [fall_step(&reference[..=steps]), fall_step(&ours[..=steps])],
            steps,
        }
    }

    /// Whether the RMS mark holds.
    pub fn rms_holds(&self) -> bool {
        self.joint_rms_0_3s <= GOAL_RMS
    }

    /// Whether pelvis x at 1 s is within the mark (a rollout shorter than 1 s: not judged,
    /// true).
    pub fn pelvis_holds(&self) -> bool {
        self.pelvis_x_1s
            .is_none_or(|[r, o]| (o - r).abs() <= GOAL_PELVIS_X * r.abs().max(0.1))
    }

    /// Whether the falls agree within the mark: both within [`GOAL_FALL_STEPS`], or neither
    /// falling within the rollout.
    pub fn fall_holds(&self) -> bool {
        match self.fall_step {
            [Some(r), Some(o)] => r.abs_diff(o) <= GOAL_FALL_STEPS,
            [None, None] => true,
            // One falls and the other not within the rollout (`record` runs 11 steps past
            // OpenSim's fall): agreeing only if the rollout ends too soon to tell.
            [Some(r), None] | [None, Some(r)] => self.steps.saturating_sub(r) <= GOAL_FALL_STEPS,
        }
    }

    /// Every mark.
    pub fn holds(&self) -> bool {
        self.rms_holds() && self.pelvis_holds() && self.fall_holds()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obs(q: f64, x: f64, y: f64) -> Vec<f64> {
        let mut o = vec![0.0; 41];
        o[PELVIS_X] = x;
        o[PELVIS_Y] = y;
        o[7] = q;
        o
    }

    #[test]
    fn marks_count_what_they_name() {
        // 120 steps; ours parts in one knee by 0.02 rad a step from step 1, falls 4 steps later.
        let r: Vec<Vec<f64>> = (0..=120)
            .map(|k| obs(0.0, 0.01 * k as f64, if k >= 110 { 0.6 } else { 0.9 }))
            .collect();
        let o: Vec<Vec<f64>> = (0..=120)
            .map(|k| obs(0.02 * k as f64, 0.0104 * k as f64, if k >= 114 { 0.6 } else { 0.9 }))
            .collect();
        let d = Divergence::of(&r, &o);
        assert_eq!(d.steps, 120);
        assert_eq!(d.first_parted_step, Some(6));
        // Knee error 0.02 k on one of six joints over k = 1..30.
        let want = ((1..=30).map(|k| (0.02 * k as f64).powi(2)).sum::<f64>() / 180.0).sqrt();
        assert!((d.joint_rms_0_3s - want).abs() < 1e-12);
        assert_eq!(d.fall_step, [Some(110), Some(114)]);
        assert!(d.fall_holds() && d.pelvis_holds() && !d.rms_holds());
        let [px, ox] = d.pelvis_x_1s.unwrap();
        assert!((px - 1.0).abs() < 1e-12 && (ox - 1.04).abs() < 1e-12);
        // One falls, the other runs on to the end: 20 steps short of agreeing.
        let far: Vec<Vec<f64>> = (0..=120)
            .map(|k| obs(0.0, 0.01 * k as f64, if k >= 100 { 0.6 } else { 0.9 }))
            .collect();
        let d = Divergence::of(&far, &r[..=120].iter().map(|o| obs(0.0, o[1], 0.9)).collect::<Vec<_>>());
        assert_eq!(d.fall_step, [Some(100), None]);
        assert!(!d.fall_holds());
    }
}
