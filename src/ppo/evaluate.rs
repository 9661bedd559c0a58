//! Loading and evaluating trained PPO agents.

use super::PpoTrainConfig;
use super::agent::PpoAgent;
use super::train::build_env;
use crate::env::Env;
use crate::run::{EvalEnv, EvalStats, ckpt_dir, evaluate_policy, kept_agent};
use crate::util::rng;
use anyhow::{Context, Result};
use std::path::Path;

/// Load a trained PPO agent (final weights, or `best/`'s with `best`) and its config.
pub fn load_agent(dir: &Path, best: bool) -> Result<(PpoAgent, PpoTrainConfig)> {
    let dir = if best {
        kept_agent(dir).with_context(|| format!("{}: no best/ agent (train with eval_every > 0)", dir.display()))?
    } else {
        dir.to_path_buf()
    };
    crate::run::recover_agent_folder(&dir, false)?;
    let cfg = PpoTrainConfig::load_saved(&dir.join("config.toml"))?;
    let env = build_env(&cfg)?;
    let mut agent = PpoAgent::new(env.observation_size(), &env.action_space(), &cfg.ppo, &mut rng(cfg.seed, 0))?;
    agent.load(&ckpt_dir(&dir).join("model.safetensors"), false)?;
    Ok((agent, cfg))
}

/// Evaluate the PPO agent in `dir` (greedy policy; final weights, or with `best` the kept
/// ones) on the evaluation seeds, its env changed by `changes`.
pub fn evaluate_in(dir: &Path, episodes: usize, changes: &EvalEnv, best: bool) -> Result<EvalStats> {
    let (agent, cfg) = load_agent(dir, best)?;
    let cfg = PpoTrainConfig {
        runner: changes.apply(&cfg.runner)?,
        action_repeat: changes.repeat(cfg.action_repeat)?,
        ..cfg
    };
    let mut env = build_env(&cfg)?;
    evaluate_policy(&mut env, episodes, |o| agent.act(o))
}
