//! Evaluating trained DQN agents: final or kept weights (any learner, the actions it used, and
//! ensembles: [`crate::evaluate`]).

use super::{build_env, decqn, is_decoupled, load_agent};
use crate::run::{EvalEnv, EvalStats, best_weights, evaluate_policy};
use anyhow::{Result, bail};
use std::path::Path;

/// Evaluate a trained DQN agent (greedy, final weights) with the common protocol.
pub fn evaluate(dir: &Path, episodes: usize) -> Result<EvalStats> {
    evaluate_in(dir, episodes, &EvalEnv::default())
}

/// [`evaluate`] on the agent's env changed by `changes` (e.g. perturbed starts).
pub fn evaluate_in(dir: &Path, episodes: usize, changes: &EvalEnv) -> Result<EvalStats> {
    if is_decoupled(dir)? {
        return decqn::evaluate(dir, episodes, changes, false);
    }
    let (agent, mut cfg, set) = load_agent(dir)?;
    cfg.runner = changes.apply(&cfg.runner)?;
    cfg.dqn.action_repeat = changes.repeat(cfg.dqn.action_repeat)?;
    let mut env = build_env(&cfg)?;
    evaluate_policy(&mut env, episodes, |o| Ok(set.env_actions[agent.act(o)?].clone()))
}

/// Evaluate the best weights kept by validation (`best/`), on the evaluation seeds (which
/// validation never saw).
pub fn evaluate_best(dir: &Path, episodes: usize) -> Result<EvalStats> {
    evaluate_best_in(dir, episodes, &EvalEnv::default())
}

/// [`evaluate_best`] on the agent's env changed by `changes`.
pub fn evaluate_best_in(dir: &Path, episodes: usize, changes: &EvalEnv) -> Result<EvalStats> {
    if is_decoupled(dir)? {
        return decqn::evaluate(dir, episodes, changes, true);
    }
    let Some(best) = best_weights(dir) else {
        bail!("{}: no best weights (train with eval_every > 0)", dir.display());
    };
    let (mut agent, mut cfg, set) = load_agent(dir)?;
    agent.load(&best, false)?;
    cfg.runner = changes.apply(&cfg.runner)?;
    cfg.dqn.action_repeat = changes.repeat(cfg.dqn.action_repeat)?;
    let mut env = build_env(&cfg)?;
    evaluate_policy(&mut env, episodes, |o| Ok(set.env_actions[agent.act(o)?].clone()))
}
