//! DQN and DecQN agent folders as [`TrainedAgent`]s: a DQN's greedy pattern over its action
//! set and its critic over any patterns; DecQN's greedy bits and its per-muscle values.

use super::decqn::{self, Bounds, DecqnAgent};
use super::{DqnAgent, DqnTrainConfig, build_env, load_agent};
use crate::run::agent::{AgentEnv, Critic, Decision, Open, TrainedAgent, saved_config};
use crate::run::best_weights;
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};

/// A trained DQN over an action set.
pub struct TrainedDqn {
    agent: DqnAgent,
    env_actions: Vec<Vec<f32>>,
    critic_inputs: Vec<Vec<f32>>,
    env: AgentEnv,
    dir: PathBuf,
}

/// A trained DecQN agent (every muscle its own on/off choice).
pub struct TrainedDecqn {
    agent: DecqnAgent,
    ends: Bounds,
    env: AgentEnv,
    dir: PathBuf,
}

fn agent_env(cfg: &DqnTrainConfig) -> AgentEnv {
    AgentEnv {
        env: cfg.env.clone(),
        runner: cfg.runner.clone(),
        action_repeat: cfg.dqn.action_repeat,
        seed: cfg.seed,
    }
}

/// Open the DQN or DecQN agent in `dir` (final weights, or the kept ones).
pub fn open(dir: &Path, how: &Open) -> Result<Box<dyn TrainedAgent>> {
    how.refuse_target_actor(dir, "DQN")?;
    let context = || format!("opening the DQN agent {}", dir.display());
    let cfg: DqnTrainConfig = saved_config(dir, DqnTrainConfig::validate).with_context(context)?;
    if cfg.dqn.decoupled {
        let (agent, cfg) = decqn::load_agent(dir, how.best).with_context(context)?;
        let ends = decqn::bounds(&build_env(&cfg)?, &cfg)?;
        return Ok(Box::new(TrainedDecqn {
            agent,
            ends,
            env: agent_env(&cfg),
            dir: dir.to_path_buf(),
        }));
    }
    let (mut agent, cfg, set) = load_agent(dir).with_context(context)?;
    if how.best {
        let Some(b) = best_weights(dir) else {
            bail!("{}: no best weights (train with eval_every > 0)", dir.display());
        };
        agent.load(&b, false)?;
    }
    Ok(Box::new(TrainedDqn {
        agent,
        env_actions: set.env_actions,
        critic_inputs: set.critic_inputs,
        env: agent_env(&cfg),
        dir: dir.to_path_buf(),
    }))
}

impl TrainedAgent for TrainedDqn {
    fn learner(&self) -> &'static str {
        "dqn"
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

    fn critic(&self) -> Option<&dyn Critic> {
        Some(self)
    }
}

impl Critic for TrainedDqn {
    fn q_values(&self, obs: &[f32], actions: Option<&[Vec<f32>]>) -> Result<Vec<f32>> {
        match actions {
            None => self.agent.q_all(obs, 1, false),
            Some(a) if a == self.critic_inputs.as_slice() => self.agent.q_all(obs, 1, false),
            Some(a) => {
                let Some(net) = self.network() else {
                    bail!(
                        "{}: this DQN's Q (critic plus per-muscle advantage) covers its own action set only",
                        self.dir.display()
                    );
                };
                crate::actions::LibraryQ::new(net, obs.len(), a)?.q_rows(net, obs, 1)
            }
        }
    }

    fn q_of(&self, obs: &[f32], decision: &Decision) -> Result<f32> {
        let q = self.agent.q_all(obs, 1, false)?;
        let i = decision.index.context("a DQN's decision names its action")?;
        Ok(q[i])
    }

    fn network(&self) -> Option<&crate::nn::Mlp> {
        (!self.agent.has_advantage()).then_some(&self.agent.q)
    }
}

impl TrainedAgent for TrainedDecqn {
    fn learner(&self) -> &'static str {
        "dqn"
    }

    fn variant(&self) -> &'static str {
        "decqn"
    }

    fn folder(&self) -> &Path {
        &self.dir
    }

    fn env(&self) -> &AgentEnv {
        &self.env
    }

    fn decide(&self, obs: &[f32]) -> Result<Decision> {
        // Bang-bang actions: every output is saturated, the bits are the pattern.
        let bits = self.agent.act(obs)?;
        Ok(Decision {
            action: self.ends.action(&bits),
            outputs: bits,
            index: None,
        })
    }

    fn critic(&self) -> Option<&dyn Critic> {
        Some(self)
    }
}

impl Critic for TrainedDecqn {
    fn q_values(&self, obs: &[f32], actions: Option<&[Vec<f32>]>) -> Result<Vec<f32>> {
        let Some(p) = actions else {
            bail!(
                "{}: a DecQN agent has no action set of its own (every pattern is its to choose); give it a library",
                self.dir.display()
            );
        };
        self.agent.q_patterns(obs, p)
    }

    fn q_of(&self, obs: &[f32], decision: &Decision) -> Result<f32> {
        Ok(self.agent.q_patterns(obs, std::slice::from_ref(&decision.outputs))?[0])
    }
}
