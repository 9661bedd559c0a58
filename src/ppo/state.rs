//! What a PPO run holds between its steps: the run itself (agent, envs, counters, open logs),
//! the state a resume restores, and the samples a rollout hands the update.

use super::PpoTrainConfig;
use super::agent::PpoAgent;
use crate::env::vector::Lockstep;
use crate::env::wrappers::ActionRepeat;
use crate::env::{ActionSpace, MirrorMap};
use crate::run::tensorboard::EventLog;
use crate::util::Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

/// The mean of `v` (0 for none).
pub(super) fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Reward scaling by the running spread of each env's discounted return (CleanRL's
/// `NormalizeReward`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(super) struct RewardNorm {
    pub(super) mean: f64,
    pub(super) var: f64,
    pub(super) count: f64,
    pub(super) returns: Vec<f64>,
}

impl RewardNorm {
    pub(super) fn scale(&mut self, rewards: &[f64], dones: &[bool], gamma: f64, clip: f64) -> Vec<f64> {
        for (r, &x) in self.returns.iter_mut().zip(rewards) {
            *r = *r * gamma + x;
        }
        let n = rewards.len() as f64;
        let m = self.returns.iter().sum::<f64>() / n;
        let v = self.returns.iter().map(|r| (r - m).powi(2)).sum::<f64>() / n;
        let delta = m - self.mean;
        let total = self.count + n;
        self.mean += delta * n / total;
        self.var = (self.var * self.count + v * n + delta * delta * self.count * n / total) / total;
        self.count = total;
        let out = rewards.iter().map(|r| (r / (self.var + 1e-8).sqrt()).clamp(-clip, clip)).collect();
        for (r, &d) in self.returns.iter_mut().zip(dones) {
            if d {
                *r = 0.0;
            }
        }
        out
    }
}

/// One env's place: its episode's seed index, the actions it has taken in it (replayed on
/// resume), and the episode's return and length so far.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub(super) struct EnvState {
    pub(super) episode: u64,
    pub(super) actions: Vec<Vec<f32>>,
    pub(super) ret: f64,
    pub(super) len: u64,
}

/// Everything besides weights that a bit-for-bit resume needs (`checkpoint/state.json`).
#[derive(Serialize, Deserialize)]
pub(super) struct State {
    pub(super) step: u64,
    pub(super) update: u64,
    pub(super) episode: u64,
    pub(super) rng: Rng,
    pub(super) csv_rows: u64,
    pub(super) update_rows: u64,
    pub(super) last_eval: u64,
    pub(super) best_score: Option<f64>,
    pub(super) envs: Vec<EnvState>,
    pub(super) reward_norm: Option<RewardNorm>,
    /// The observations the next step reads were already folded into the normalisation.
    pub(super) next_done: Vec<bool>,
}

/// A run in progress: the agent, its envs in lockstep, the counters and the open logs.
pub(super) struct Run<'a> {
    pub(super) cfg: &'a PpoTrainConfig,
    pub(super) dir: &'a Path,
    pub(super) agent: PpoAgent,
    pub(super) vec: Lockstep<ActionRepeat>,
    pub(super) st: State,
    pub(super) space: ActionSpace,
    pub(super) mirror: Option<MirrorMap>,
    pub(super) obs_dim: usize,
    /// The policy's action width.
    pub(super) aw: usize,
    pub(super) threads: usize,
    pub(super) csv: std::fs::File,
    pub(super) upd: std::fs::File,
    pub(super) events: EventLog,
    /// Returns of the last 10 training episodes.
    pub(super) recent: Vec<f64>,
    pub(super) t0: Instant,
    pub(super) step0: u64,
}

/// One rollout, time-major (sample `t * num_envs + i` is env `i` at step `t`).
pub(super) struct Rollout {
    /// Normalised observations, as the networks read them.
    pub(super) obs: Vec<f32>,
    /// The raw observations (for their mirror images).
    pub(super) raw: Vec<f32>,
    pub(super) act: Vec<f32>,
    pub(super) logp: Vec<f32>,
    pub(super) val: Vec<f32>,
    pub(super) rew: Vec<f32>,
    pub(super) done: Vec<f32>,
}

/// The update's samples: a rollout with its advantages and returns (and, with `mirror`, their
/// mirror images after them).
pub(super) struct Samples {
    pub(super) obs: Vec<f32>,
    pub(super) act: Vec<f32>,
    pub(super) logp: Vec<f32>,
    pub(super) val: Vec<f32>,
    pub(super) adv: Vec<f32>,
    pub(super) ret: Vec<f32>,
    pub(super) explained_variance: f64,
}
