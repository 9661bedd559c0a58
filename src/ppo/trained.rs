//! A PPO agent folder as a [`TrainedAgent`]: its greedy policy (a Bernoulli head's bits, a
//! Gaussian's clipped mean, a Beta's mean) and its sampled one; no `Q(s, a)` critic.

use super::PpoAgent;
use super::evaluate::load_agent;
use crate::run::agent::{AgentEnv, Decision, Open, Sampler, TrainedAgent, saved_config, weights_folder};
use crate::util::Rng;
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

/// A trained PPO agent as every consumer sees it.
pub struct TrainedPpo {
    agent: PpoAgent,
    env: AgentEnv,
    dir: PathBuf,
}

/// Open the PPO agent in `dir` (final weights, or `best/`'s).
pub fn open(dir: &Path, how: &Open) -> Result<Box<dyn TrainedAgent>> {
    how.refuse_target_actor(dir, "PPO")?;
    saved_config(&weights_folder(dir, how.best)?, super::PpoTrainConfig::validate)?;
    let (agent, cfg) = load_agent(dir, how.best).with_context(|| format!("opening the PPO agent {}", dir.display()))?;
    let env = AgentEnv {
        env: cfg.env.clone(),
        runner: cfg.runner.clone(),
        action_repeat: cfg.action_repeat,
        seed: cfg.seed,
    };
    Ok(Box::new(TrainedPpo {
        agent,
        env,
        dir: dir.to_path_buf(),
    }))
}

impl TrainedAgent for TrainedPpo {
    fn learner(&self) -> &'static str {
        "ppo"
    }

    fn folder(&self) -> &Path {
        &self.dir
    }

    fn env(&self) -> &AgentEnv {
        &self.env
    }

    fn decide(&self, obs: &[f32]) -> Result<Decision> {
        let a = self.agent.act(obs)?;
        Ok(Decision {
            outputs: a.clone(),
            action: a,
            index: None,
        })
    }

    fn sampler(&self) -> Option<&dyn Sampler> {
        Some(self)
    }
}

impl Sampler for TrainedPpo {
    fn act_sampled(&self, obs: &[f32], rng: &mut Rng) -> Result<Vec<f32>> {
        self.agent.act_sampled(obs, rng)
    }
}
