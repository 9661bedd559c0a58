//! What a trained agent is to every consumer: the env it was trained on, its greedy decision,
//! and its sampled policy and critic where it has them.
//!
//! Each learner implements [`TrainedAgent`] in its own room (`ddpg/trained.rs`,
//! `dqn/trained.rs`, `ppo/trained.rs`); `crate::agent::open_agent` is the one door that opens
//! a folder as one. A stage below that door (the harvester, a DQN's demonstrator) is handed the
//! door as a [`Door`], so it never imports a learner.

use super::EvalEnv;
use crate::env::wrappers::ActionRepeat;
use crate::env::{RunnerConfig, make};
use crate::nn::Mlp;
use crate::util::Rng;
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};

/// The env an agent was trained on; one [`AgentEnv::build`] for every learner.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentEnv {
    /// Env name (`runner`, `pendulum`, `cartpole`).
    pub env: String,
    /// Runner settings (used when `env = "runner"`).
    pub runner: RunnerConfig,
    /// Env steps each decision is held.
    pub action_repeat: usize,
    /// The training seed (a harvest records it).
    pub seed: u64,
}

impl AgentEnv {
    /// A fresh env as the agent's, its action repeat included.
    pub fn build(&self) -> Result<ActionRepeat> {
        Ok(ActionRepeat::new(make(&self.env, &self.runner)?, self.action_repeat))
    }

    /// This env under an evaluation's (or a harvest's) changes.
    pub fn changed(&self, changes: &EvalEnv) -> Result<Self> {
        Ok(Self {
            runner: changes.apply(&self.runner)?,
            action_repeat: changes.repeat(self.action_repeat)?,
            ..self.clone()
        })
    }
}

/// One greedy decision.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// What the policy outputs: a continuous actor's raw outputs (whose saturation `eval` and
    /// the harvester record), otherwise the action itself.
    pub outputs: Vec<f32>,
    /// The action the env is given.
    pub action: Vec<f32>,
    /// Its index in the agent's own action set ([`TrainedAgent::action_set`]), where it
    /// chooses from one.
    pub index: Option<usize>,
}

/// How a folder is opened.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Open {
    /// The validation-kept weights (`best/`) instead of the final ones.
    pub best: bool,
    /// DDPG: act with the Polyak-averaged target actor (an error for every other learner).
    pub target_actor: bool,
}

impl Open {
    /// The final weights, or with `best` the kept ones.
    pub fn weights(best: bool) -> Self {
        Self { best, ..Self::default() }
    }

    /// An error unless this is a plain opening: for a learner without a target actor.
    pub fn refuse_target_actor(&self, dir: &Path, learner: &str) -> Result<()> {
        if self.target_actor {
            bail!(
                "{}: --target-actor is for DDPG agents; a {learner} agent has no target actor",
                dir.display()
            );
        }
        Ok(())
    }
}

/// A critic `Q(s, a)`.
pub trait Critic {
    /// `Q(obs, a)` of each action as the critic takes it (a pattern's excitations); `None`:
    /// the agent's own action set, in order (an error for a critic without one).
    fn q_values(&self, obs: &[f32], actions: Option<&[Vec<f32>]>) -> Result<Vec<f32>>;

    /// `Q(obs, a)` of the action a decision gave the env.
    fn q_of(&self, obs: &[f32], decision: &Decision) -> Result<f32>;

    /// The network whose input is `[s, a]` and output `Q`, where the critic is one (the fast
    /// path over a whole library, a DQN's first critic).
    fn network(&self) -> Option<&Mlp> {
        None
    }
}

/// A stochastic policy's draws.
pub trait Sampler {
    /// One sampled action, as in training.
    fn act_sampled(&self, obs: &[f32], rng: &mut Rng) -> Result<Vec<f32>>;
}

/// A trained agent, whatever learner made it: what `eval`, `harvest`, `ladder`, `ace`, the
/// figures, a DQN's demonstrator and Python need, and no more.
pub trait TrainedAgent {
    /// The learner, as its `config.toml` names it (`ddpg`, `dqn`, `ppo`).
    fn learner(&self) -> &'static str;

    /// The variant within the learner where it has several (`decqn` for a DQN with
    /// `dqn.decoupled`); by default the learner.
    fn variant(&self) -> &'static str {
        self.learner()
    }

    /// The folder it was opened from.
    fn folder(&self) -> &Path;

    /// The env it was trained on.
    fn env(&self) -> &AgentEnv;

    /// Its greedy decision for one observation.
    fn decide(&self, obs: &[f32]) -> Result<Decision>;

    /// Its greedy action for one observation.
    fn act(&self, obs: &[f32]) -> Result<Vec<f32>> {
        Ok(self.decide(obs)?.action)
    }

    /// [`Decision::outputs`] for each of `n` observations (row-major `[n, obs]`), row-major.
    fn outputs_batch(&self, obs: &[f32], n: usize) -> Result<Vec<f32>> {
        let width = obs.len() / n.max(1);
        let mut out = Vec::new();
        for row in obs.chunks(width.max(1)).take(n) {
            out.extend(self.decide(row)?.outputs);
        }
        Ok(out)
    }

    /// Whether [`Decision::outputs`] are a continuous actor's raw outputs (their saturation is
    /// worth recording), not the action itself.
    fn continuous_outputs(&self) -> bool {
        false
    }

    /// The env actions it chooses among, where it chooses from a set.
    fn action_set(&self) -> Option<&[Vec<f32>]> {
        None
    }

    /// Its sampled policy, where it has one.
    fn sampler(&self) -> Option<&dyn Sampler> {
        None
    }

    /// Its critic `Q(s, a)`, where it has one.
    fn critic(&self) -> Option<&dyn Critic> {
        None
    }
}

impl dyn TrainedAgent + '_ {
    /// Its critic, or an error that names the agent and says it has none (for a command that
    /// needs one).
    pub fn require_critic(&self, what: &str) -> Result<&dyn Critic> {
        self.critic().with_context(|| {
            format!(
                "{}: a {} agent has no critic Q(s, a); {what} needs one (a DDPG or DQN agent)",
                self.folder().display(),
                self.variant()
            )
        })
    }

    /// Its sampled policy, or an error that names the agent.
    pub fn require_sampler(&self, what: &str) -> Result<&dyn Sampler> {
        self.sampler().with_context(|| {
            format!(
                "{}: a {} agent has no sampled policy; {what} needs one",
                self.folder().display(),
                self.variant()
            )
        })
    }
}

/// The one way in: opens an agent folder (`crate::agent::open_agent_with`), handed to the
/// stages below it.
pub type Door = fn(&Path, &Open) -> Result<Box<dyn TrainedAgent>>;

/// The folder whose weights an opening reads: `dir`, or with `best` its `best/` agent folder
/// (the error says how to get one).
pub fn weights_folder(dir: &Path, best: bool) -> Result<PathBuf> {
    if !best {
        return Ok(dir.to_path_buf());
    }
    super::kept_agent(dir).with_context(|| format!("{}: no best weights (train with eval_every > 0)", dir.display()))
}

/// The config an agent folder saved (`config.toml`, with the physics of its version), every
/// setting checked by `validate`; an error names the file.
pub fn saved_config<T: serde::de::DeserializeOwned>(dir: &Path, validate: impl Fn(&T) -> Result<()>) -> Result<T> {
    let path = dir.join("config.toml");
    let cfg: T = super::load_saved_config(&path)?;
    validate(&cfg).with_context(|| format!("{}", path.display()))?;
    Ok(cfg)
}

/// Check a config's `learner` key against the learner reading it.
pub fn check_learner(found: &str, expected: &str) -> Result<()> {
    if found != expected {
        crate::util::ensure_setting(
            "learner",
            format!("{found:?}"),
            &format!("\"{expected}\" in a {expected} config"),
            false,
        )?;
    }
    Ok(())
}
