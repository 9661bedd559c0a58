//! A DDPG agent's pattern policy as a DQN's demonstrator (DQfD, Hester et al. 2018): at each
//! state, the library pattern nearest (Hamming) to the actor's binarized output.

use crate::ddpg::Agent;
use crate::ddpg::train::load_agent;
use crate::harvest::{Pattern, PatternLibrary, binarize, nearest};
use anyhow::{Context, Result, bail};
use candle_core::{Device, Tensor};
use std::path::Path;

/// The demonstrator: a trained actor and the DQN's action set.
pub struct Demonstrator {
    agent: Agent,
    patterns: Vec<Pattern>,
    threshold: f32,
    obs_dim: usize,
}

impl Demonstrator {
    /// The agent in `dir` choosing among `lib`'s action set (`top`, `expansion`: the DQN's),
    /// for a DQN whose env is `runner`; an agent trained on other observations is an error
    /// naming both files. One trained at another action repeat demonstrates at the DQN's (a
    /// policy maps observations to actions at any decision interval).
    pub fn new(dir: &Path, lib: &PatternLibrary, set: &[Pattern], dqn: &super::DqnTrainConfig) -> Result<Self> {
        let (agent, cfg) = load_agent(dir).with_context(|| format!("demo {}", dir.display()))?;
        if cfg.env != dqn.env || cfg.runner.observation != dqn.runner.observation {
            bail!(
                "demo {}: its env or observation differs from the DQN's (env {} / {})",
                dir.join("config.toml").display(),
                cfg.env,
                dqn.env,
            );
        }
        if cfg.env == "runner" {
            dqn.runner.check_same_physics(&cfg.runner, &dir.join("config.toml"))?;
        }
        let obs_dim = agent.critic.in_dim() - agent.low.len();
        Ok(Self {
            agent,
            patterns: set.to_vec(),
            threshold: lib.threshold(),
            obs_dim,
        })
    }

    fn pick(&self, out: &[f32]) -> Result<usize> {
        let bin = binarize(out, self.threshold)?;
        Ok(nearest(&self.patterns, bin).context("empty action set")?.0)
    }

    /// The demonstrator's action index for one observation.
    pub fn choose(&self, obs: &[f32]) -> Result<usize> {
        self.pick(&self.agent.act_continuous(obs)?)
    }

    /// Its action index for each of `n` observations (row-major `[n, obs]`).
    pub fn choose_batch(&self, obs: &[f32], n: usize) -> Result<Vec<usize>> {
        let x = Tensor::from_slice(obs, (n, self.obs_dim), &Device::Cpu)?;
        let out: Vec<f32> = self.agent.actor.forward_detached(&x)?.flatten_all()?.to_vec1()?;
        let ad = self.agent.low.len();
        (0..n).map(|i| self.pick(&out[i * ad..(i + 1) * ad])).collect()
    }
}
