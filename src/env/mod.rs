//! Environments with a gymnasium-style API.
//!
//! `reset(seed) -> observation`; `step(action) -> Step { observation, reward, terminated,
//! truncated, info }`. `terminated` is a true end of the task (the Bellman target does not
//! bootstrap through it); `truncated` is a time limit or a numerical blow-up (it does).

use anyhow::{Result, bail};

pub mod cartpole;
pub mod pendulum;
pub mod rollout;
pub mod runner;
pub mod vector;
pub mod wrappers;

pub use cartpole::CartPole;
pub use pendulum::Pendulum;
pub use runner::{Conditions, ContactModel, FibreSolver, LeftPsoas, MuscleCoupling, ObstacleRadius, RunEnv, RunnerConfig};

/// What an action is.
#[derive(Debug, Clone, PartialEq)]
pub enum ActionSpace {
    /// A box of continuous actions with per-entry bounds.
    Box {
        /// Lower bounds.
        low: Vec<f32>,
        /// Upper bounds.
        high: Vec<f32>,
    },
    /// `n` discrete actions; the action slice holds the index as its one entry.
    Discrete(usize),
}

impl ActionSpace {
    /// Number of action entries (continuous) or choices (discrete).
    pub fn size(&self) -> usize {
        match self {
            ActionSpace::Box { low, .. } => low.len(),
            ActionSpace::Discrete(n) => *n,
        }
    }
}

/// Extra per-step information.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Info {
    /// The physics blew up (non-finite or runaway state); the step is marked truncated.
    pub blew_up: bool,
    /// Distance travelled so far (pelvis x from its start), for locomotion envs.
    pub distance: Option<f64>,
    /// The episode ended by the fall rule (pelvis below its threshold).
    pub fell: bool,
    /// Reward shaping of this step, apart from `reward` (0 where the env has none): learners
    /// add it to the reward they store; every reported return is the true reward alone.
    pub shaping: f64,
}

/// One environment transition.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// Observation after the step.
    pub observation: Vec<f32>,
    /// Reward of the step.
    pub reward: f64,
    /// True end of the task.
    pub terminated: bool,
    /// Time limit (or blow-up): the episode stops but the state is not terminal.
    pub truncated: bool,
    /// Extra information.
    pub info: Info,
}

/// Left/right mirror maps: `mirrored[i] = sign[i] * x[perm[i]]`.
#[derive(Debug, Clone, PartialEq)]
pub struct MirrorMap {
    /// Observation permutation.
    pub obs_perm: Vec<usize>,
    /// Observation signs (+1 or -1).
    pub obs_sign: Vec<f32>,
    /// Action permutation (signs are +1: excitations are not signed).
    pub act_perm: Vec<usize>,
}

impl MirrorMap {
    /// Mirror an observation.
    pub fn obs(&self, x: &[f32]) -> Vec<f32> {
        self.obs_perm.iter().zip(&self.obs_sign).map(|(&j, &s)| s * x[j]).collect()
    }
    /// Mirror an action.
    pub fn act(&self, a: &[f32]) -> Vec<f32> {
        self.act_perm.iter().map(|&j| a[j]).collect()
    }
}

/// A reinforcement-learning environment.
pub trait Env: Send {
    /// Registered name (`pendulum`, `cartpole`, `runner`).
    fn name(&self) -> &str;
    /// Observation length.
    fn observation_size(&self) -> usize;
    /// The action space.
    fn action_space(&self) -> ActionSpace;
    /// Start an episode; `Some(seed)` makes it reproducible.
    fn reset(&mut self, seed: Option<u64>) -> Vec<f32>;
    /// Advance one step. Errors on malformed actions (wrong length, NaN).
    fn step(&mut self, action: &[f32]) -> Result<Step>;
    /// Names of the observation entries.
    fn observation_names(&self) -> Vec<String>;
    /// Names of the action entries.
    fn action_names(&self) -> Vec<String>;
    /// Maximum episode length in steps.
    fn max_episode_steps(&self) -> usize;
    /// Left/right mirror maps, where the env is symmetric.
    fn mirror(&self) -> Option<MirrorMap> {
        None
    }
}

impl<T: Env + ?Sized> Env for Box<T> {
    fn name(&self) -> &str {
        (**self).name()
    }
    fn observation_size(&self) -> usize {
        (**self).observation_size()
    }
    fn action_space(&self) -> ActionSpace {
        (**self).action_space()
    }
    fn reset(&mut self, seed: Option<u64>) -> Vec<f32> {
        (**self).reset(seed)
    }
    fn step(&mut self, action: &[f32]) -> Result<Step> {
        (**self).step(action)
    }
    fn observation_names(&self) -> Vec<String> {
        (**self).observation_names()
    }
    fn action_names(&self) -> Vec<String> {
        (**self).action_names()
    }
    fn max_episode_steps(&self) -> usize {
        (**self).max_episode_steps()
    }
    fn mirror(&self) -> Option<MirrorMap> {
        (**self).mirror()
    }
}

/// Check a continuous action: right length, finite.
pub fn check_action(action: &[f32], n: usize, env: &str) -> Result<()> {
    if action.len() != n {
        bail!("{env}: action has {} entries, expected {n}", action.len());
    }
    if let Some(i) = action.iter().position(|a| !a.is_finite()) {
        bail!("{env}: action entry {i} is not finite ({})", action[i]);
    }
    Ok(())
}

/// The registered environment names.
pub const ENV_NAMES: [&str; 3] = ["pendulum", "cartpole", "runner"];

/// An error unless `name` is an env [`make`] builds (a config's `env` field).
pub fn check_name(name: &str) -> Result<()> {
    let known = ["pendulum", "Pendulum-v1", "cartpole", "CartPole-v1", "runner", "RunEnv"];
    crate::util::ensure_setting(
        "env",
        format!("{name:?}"),
        &format!("one of {}", ENV_NAMES.join(", ")),
        known.contains(&name),
    )
}

/// Build an environment by name. `difficulty` applies to the runner only.
pub fn make(name: &str, runner: &RunnerConfig) -> Result<Box<dyn Env>> {
    Ok(match name {
        "pendulum" | "Pendulum-v1" => Box::new(Pendulum::new()),
        "cartpole" | "CartPole-v1" => Box::new(CartPole::new()),
        "runner" | "RunEnv" => {
            runner.check()?;
            Box::new(RunEnv::new(runner.clone()))
        }
        other => bail!("unknown env {other:?}; known: {}", ENV_NAMES.join(", ")),
    })
}
