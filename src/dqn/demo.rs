//! Any trained agent's pattern policy as a DQN's demonstrator (DQfD, Hester et al. 2018): at
//! each state, the library pattern nearest (Hamming) to the agent's binarized greedy outputs (a
//! DDPG actor's raw outputs, a PPO sprinter's bits).

use crate::harvest::{Pattern, PatternLibrary, binarize, nearest};
use crate::run::agent::TrainedAgent;
use anyhow::{Context, Result, bail};

/// The demonstrator: a trained agent and the DQN's action set.
pub struct Demonstrator {
    agent: Box<dyn TrainedAgent>,
    patterns: Vec<Pattern>,
    threshold: f32,
}

impl Demonstrator {
    /// `agent` (opened through the door) choosing among `lib`'s action set (`top`,
    /// `expansion`: the DQN's), for a DQN whose env is `runner`; an agent trained on other
    /// observations is an error naming both. One trained at another action repeat
    /// demonstrates at the DQN's (a policy maps observations to actions at any decision
    /// interval).
    pub fn new(agent: Box<dyn TrainedAgent>, lib: &PatternLibrary, set: &[Pattern], dqn: &super::DqnTrainConfig) -> Result<Self> {
        let dir = agent.folder().to_path_buf();
        let on = agent.env();
        if on.env != dqn.env || on.runner.observation != dqn.runner.observation {
            bail!(
                "demo {}: its env or observation differs from the DQN's (env {} / {})",
                dir.join("config.toml").display(),
                on.env,
                dqn.env,
            );
        }
        if on.env == "runner" {
            dqn.runner.check_same_physics(&on.runner, &dir.join("config.toml"))?;
        }
        Ok(Self {
            agent,
            patterns: set.to_vec(),
            threshold: lib.threshold(),
        })
    }

    fn pick(&self, out: &[f32]) -> Result<usize> {
        let bin = binarize(out, self.threshold)?;
        Ok(nearest(&self.patterns, bin).context("empty action set")?.0)
    }

    /// The demonstrator's action index for one observation.
    pub fn choose(&self, obs: &[f32]) -> Result<usize> {
        self.pick(&self.agent.decide(obs)?.outputs)
    }

    /// Its action index for each of `n` observations (row-major `[n, obs]`).
    pub fn choose_batch(&self, obs: &[f32], n: usize) -> Result<Vec<usize>> {
        let out = self.agent.outputs_batch(obs, n)?;
        let ad = out.len() / n.max(1);
        (0..n).map(|i| self.pick(&out[i * ad..(i + 1) * ad])).collect()
    }
}
