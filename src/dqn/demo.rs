//! Any trained agent's pattern policy as a DQN's demonstrator (DQfD, Hester et al. 2018): at
//! each state, the library pattern nearest (Hamming) to the agent's binarized greedy outputs (a
//! DDPG actor's raw outputs, a PPO sprinter's bits).

use super::{DqnAgent, DqnTrainConfig};
use crate::actions::ActionSet;
use crate::env::Env;
use crate::harvest::{Pattern, PatternLibrary, binarize, nearest};
use crate::run::agent::TrainedAgent;
use crate::util::rng;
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

/// Seeds of the demonstrator's episodes that `dqn.advantage_fit` fits on: below validation's
/// (2^39) and evaluation's (2^40), above any training episode's of a small seed.
pub const FIT_SEED_BASE: u64 = 1 << 38;

/// What [`fit_advantage`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct AdvantageFit {
    /// Demonstrator decisions fitted on.
    pub states: usize,
    /// The last minibatch's mean squared error.
    pub loss: f32,
    /// Share of those states where the fitted DQN's greedy pattern is the demonstrator's.
    pub agreement: f64,
}

/// `dqn.advantage_fit`: the demonstrator's greedy episodes in the DQN's env
/// (`advantage_fit_episodes`, from [`FIT_SEED_BASE`]), then `u` fitted to
/// `branch_scale . (2 p_E - 1)` at every state, `p_E` its pattern there.
pub fn fit_advantage(agent: &mut DqnAgent, demo: &Demonstrator, set: &ActionSet, cfg: &DqnTrainConfig) -> Result<AdvantageFit> {
    let d = &cfg.dqn;
    let mut env = super::build_env(cfg)?;
    let (mut obs_all, mut labels) = (Vec::new(), Vec::new());
    for e in 0..d.advantage_fit_episodes as u64 {
        let mut obs = env.reset(Some(FIT_SEED_BASE + e));
        loop {
            let a = demo.choose(&obs)?;
            obs_all.extend_from_slice(&obs);
            labels.push(a);
            let step = env.step(&set.env_actions[a])?;
            if step.terminated || step.truncated {
                break;
            }
            obs = step.observation;
        }
    }
    let scale = d.branch_scale as f32;
    let targets: Vec<f32> = labels
        .iter()
        .flat_map(|&a| set.critic_inputs[a].iter().map(move |&x| scale * (2.0 * x - 1.0)))
        .collect();
    let mut draw = rng(cfg.seed, 11);
    let loss = agent.fit_advantage(&obs_all, &targets, d.advantage_fit, d.advantage_fit_lr, &mut draw)?;
    let greedy = agent.greedy_exact(&obs_all, labels.len())?;
    let same = greedy.iter().zip(&labels).filter(|(g, l)| g == l).count();
    Ok(AdvantageFit {
        states: labels.len(),
        loss,
        agreement: same as f64 / labels.len().max(1) as f64,
    })
}
