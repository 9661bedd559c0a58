//! A DDPG agent folder as a [`TrainedAgent`]: its deterministic actor (binarized where it
//! trained with binary actions) and its critic.

use super::Agent;
use super::train::load_agent;
use crate::run::agent::{AgentEnv, Critic, Decision, Open, TrainedAgent, saved_config, weights_folder};
use anyhow::{Context, Result};
use candle_core::{Device, Tensor};
use std::path::{Path, PathBuf};

/// A trained DDPG agent as every consumer sees it.
pub struct TrainedDdpg {
    agent: Agent,
    env: AgentEnv,
    dir: PathBuf,
}

/// Open the DDPG agent in `dir` (its final weights, `best/`'s, or its target actor).
pub fn open(dir: &Path, how: &Open) -> Result<Box<dyn TrainedAgent>> {
    let folder = weights_folder(dir, how.best)?;
    saved_config(&folder, super::TrainConfig::validate)?;
    let (mut agent, cfg) = load_agent(&folder).with_context(|| format!("opening the DDPG agent {}", folder.display()))?;
    if how.target_actor {
        agent.act_with_target_actor()?;
    }
    let env = AgentEnv {
        env: cfg.env.clone(),
        runner: cfg.runner.clone(),
        action_repeat: cfg.ddpg.action_repeat,
        seed: cfg.seed,
    };
    Ok(Box::new(TrainedDdpg {
        agent,
        env,
        dir: dir.to_path_buf(),
    }))
}

impl TrainedAgent for TrainedDdpg {
    fn learner(&self) -> &'static str {
        "ddpg"
    }

    fn folder(&self) -> &Path {
        &self.dir
    }

    fn env(&self) -> &AgentEnv {
        &self.env
    }

    fn decide(&self, obs: &[f32]) -> Result<Decision> {
        let raw = self.agent.act_continuous(obs)?;
        // A binary agent's env gets its outputs binarized: the same pattern at threshold 0.5.
        let action = if self.agent.binary_actions() {
            self.agent.binarize(&raw)
        } else {
            raw.clone()
        };
        Ok(Decision {
            outputs: raw,
            action,
            index: None,
        })
    }

    fn outputs_batch(&self, obs: &[f32], n: usize) -> Result<Vec<f32>> {
        let x = Tensor::from_slice(obs, (n, obs.len() / n.max(1)), &Device::Cpu)?;
        Ok(self.agent.actor.forward_detached(&x)?.flatten_all()?.to_vec1()?)
    }

    fn continuous_outputs(&self) -> bool {
        true
    }

    fn critic(&self) -> Option<&dyn Critic> {
        Some(self)
    }
}

impl Critic for TrainedDdpg {
    fn q_values(&self, obs: &[f32], actions: Option<&[Vec<f32>]>) -> Result<Vec<f32>> {
        let Some(actions) = actions else {
            anyhow::bail!(
                "{}: a DDPG critic has no action set of its own; give it a library",
                self.dir.display()
            );
        };
        actions.iter().map(|a| self.agent.q(obs, a)).collect()
    }

    fn q_of(&self, obs: &[f32], decision: &Decision) -> Result<f32> {
        self.agent.q(obs, &decision.action)
    }

    fn network(&self) -> Option<&crate::nn::Mlp> {
        Some(&self.agent.critic)
    }
}
