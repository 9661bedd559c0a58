//! What DQN and DecQN share: the off-policy loop with a DQN config's validation, the
//! exploration and update schedules, and n-step windows.

use super::{DqnTrainConfig, build_env};
use crate::env::Env;
use crate::run::offpolicy::{Learner, LoopSummary};
use crate::run::{EvalEnv, offpolicy};
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::path::Path;

/// Run `learner` (DQN's or DecQN's) in the shared loop with a DQN config's validation: from
/// `eval_reset_noise_scale`'s starts, and from the training env's own with
/// `eval_unperturbed_episodes`. `run` is (resume, progress, stop_after).
pub(super) fn run_loop<L: Learner>(
    learner: &mut L,
    env: &mut dyn Env,
    cfg: &DqnTrainConfig,
    dir: &Path,
    (resume, progress, stop_after): (bool, bool, Option<u64>),
    files: Vec<(&'static str, Vec<u8>)>,
) -> Result<LoopSummary> {
    let validation = DqnTrainConfig {
        runner: EvalEnv::reset_noise(cfg.eval_reset_noise_scale)
            .apply(&cfg.runner)
            .context("eval_reset_noise_scale")?,
        ..cfg.clone()
    };
    let make_env = || -> Result<Box<dyn Env>> { Ok(Box::new(build_env(&validation)?)) };
    let make_unperturbed = || -> Result<Box<dyn Env>> { Ok(Box::new(build_env(cfg)?)) };
    let mut lc = crate::loop_config!(cfg, DqnTrainConfig, &make_env, stop_after, files);
    lc.restart = cfg.restart;
    if cfg.eval_unperturbed_episodes > 0 {
        lc.unperturbed = Some((&make_unperturbed, cfg.eval_unperturbed_episodes));
    }
    offpolicy::train(learner, env, &lc, dir, resume, progress)
}

/// Epsilon at agent step `step`: from `exploration_initial_eps` to `exploration_final_eps`
/// linearly over `exploration_fraction` of the run, then flat.
pub(super) fn epsilon_at(cfg: &DqnTrainConfig, step: u64) -> f64 {
    let d = &cfg.dqn;
    let decay_steps = (d.exploration_fraction * cfg.total_steps as f64).max(1.0);
    let f = (step as f64 / decay_steps).min(1.0);
    d.exploration_initial_eps + f * (d.exploration_final_eps - d.exploration_initial_eps)
}

/// Whether agent step `step` updates (past `learning_starts`, every `train_freq`, a batch
/// stored) and, with `lr_final`, at which learning rate (linear over the run).
pub(super) fn update_at(cfg: &DqnTrainConfig, step: u64, stored: usize) -> Option<Option<f64>> {
    let d = &cfg.dqn;
    (step > d.learning_starts && step.is_multiple_of(d.train_freq) && stored >= d.batch_size).then(|| {
        d.lr_final.map(|lr_final| {
            let f = (step as f64 / cfg.total_steps.max(1) as f64).min(1.0);
            d.lr + f * (lr_final - d.lr)
        })
    })
}

/// The episode's last `n_step` (observation, action, scaled reward), for n-step returns.
pub(super) struct NStepWindow<A>(VecDeque<(Vec<f32>, A, f32)>);

impl<A> NStepWindow<A> {
    pub(super) fn new() -> Self {
        NStepWindow(VecDeque::new())
    }

    /// An episode starts.
    pub(super) fn clear(&mut self) {
        self.0.clear();
    }

    /// Add one step; `emit(obs, action, k, return)` each window start whose `n` rewards are in
    /// (every one left when the episode is `done`), `return` the discounted sum of its `k`.
    pub(super) fn push(
        &mut self,
        step: (Vec<f32>, A, f32),
        n: usize,
        gamma: f32,
        done: bool,
        mut emit: impl FnMut(Vec<f32>, A, usize, f32),
    ) {
        self.0.push_back(step);
        while self.0.len() >= n || (done && !self.0.is_empty()) {
            let k = self.0.len().min(n);
            let ret = self.0.iter().take(k).rev().fold(0.0f32, |acc, (_, _, r)| r + gamma * acc);
            let (o0, a0, _) = self.0.pop_front().expect("non-empty");
            emit(o0, a0, k, ret);
            if !done {
                break;
            }
        }
    }
}

/// What DQN and DecQN keep in `state.json` besides the loop's own: the last update's loss, so
/// a resumed run logs it as the uninterrupted one would (`None` before the first update).
#[derive(Serialize, Deserialize)]
pub(super) struct LossState {
    last_loss: Option<f32>,
}

impl LossState {
    /// The state of a learner whose last loss is `loss` (NaN before the first update).
    pub(super) fn of(loss: f32) -> Self {
        LossState {
            last_loss: loss.is_finite().then_some(loss),
        }
    }

    /// The last loss again (NaN when there was none).
    pub(super) fn loss(&self) -> f32 {
        self.last_loss.unwrap_or(f32::NAN)
    }
}
