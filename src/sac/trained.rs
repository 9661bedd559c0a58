//! A SAC agent folder as a [`TrainedAgent`]: its greedy action (the most probable), its
//! sampled one, and `min(Q1, Q2)` over its action set as its critic.

use super::SacTrainConfig;
use super::agent::SacAgent;
use super::train::{action_set, build_env};
use crate::run::agent::{AgentEnv, Critic, Decision, Open, Sampler, TrainedAgent, saved_config, weights_folder};
use crate::util::{Rng, rng};
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};

/// A trained SAC agent as every consumer sees it.
pub struct TrainedSac {
    agent: SacAgent,
    env_actions: Vec<Vec<f32>>,
    env: AgentEnv,
    dir: PathBuf,
}

/// Open the SAC agent in `dir` (final weights, or `best/`'s).
pub fn open(dir: &Path, how: &Open) -> Result<Box<dyn TrainedAgent>> {
    how.refuse_target_actor(dir, "SAC")?;
    let folder = weights_folder(dir, how.best)?;
    let context = || format!("opening the SAC agent {}", folder.display());
    let cfg: SacTrainConfig = saved_config(&folder, SacTrainConfig::validate).with_context(context)?;
    let env = build_env(&cfg)?;
    let set = action_set(&cfg, &env).with_context(context)?;
    let mut agent = SacAgent::new(
        crate::env::Env::observation_size(&env),
        set.env_actions.len(),
        &cfg.sac,
        &mut rng(cfg.seed, 0),
    )?;
    crate::run::recover_agent_folder(&folder, false)?;
    agent
        .load(&crate::run::ckpt_dir(&folder).join("model.safetensors"), false)
        .with_context(context)?;
    Ok(Box::new(TrainedSac {
        agent,
        env_actions: set.env_actions,
        env: AgentEnv {
            env: cfg.env.clone(),
            runner: cfg.runner.clone(),
            action_repeat: cfg.sac.action_repeat,
            seed: cfg.seed,
        },
        dir: dir.to_path_buf(),
    }))
}

impl TrainedAgent for TrainedSac {
    fn learner(&self) -> &'static str {
        "sac"
    }

    fn folder(&self) -> &Path {
        &self.dir
    }

    fn env(&self) -> &AgentEnv {
        &self.env
    }

    fn decide(&self, obs: &[f32]) -> Result<Decision> {
        let i = self.agent.act(obs)?;
        let a = self.env_actions[i].clone();
        Ok(Decision {
            outputs: a.clone(),
            action: a,
            index: Some(i),
        })
    }

    fn action_set(&self) -> Option<&[Vec<f32>]> {
        Some(&self.env_actions)
    }

    fn sampler(&self) -> Option<&dyn Sampler> {
        Some(self)
    }

    fn critic(&self) -> Option<&dyn Critic> {
        Some(self)
    }
}

impl Sampler for TrainedSac {
    fn act_sampled(&self, obs: &[f32], rng: &mut Rng) -> Result<Vec<f32>> {
        Ok(self.env_actions[self.agent.act_sampled(obs, rng)?].clone())
    }
}

impl Critic for TrainedSac {
    fn q_values(&self, obs: &[f32], actions: Option<&[Vec<f32>]>) -> Result<Vec<f32>> {
        match actions {
            None => self.agent.q_min(obs),
            Some(a) if a == self.env_actions.as_slice() => self.agent.q_min(obs),
            Some(_) => bail!(
                "{}: a SAC critic values its own action set only (one output per pattern)",
                self.dir.display()
            ),
        }
    }

    fn q_of(&self, obs: &[f32], decision: &Decision) -> Result<f32> {
        let i = decision.index.context("a SAC decision names its action")?;
        Ok(self.agent.q_min(obs)?[i])
    }
}
