//! PPO (Schulman et al. 2017), as CleanRL's `ppo.py` and `ppo_continuous_action.py` do it, with
//! the policy head of the 2017 Learning-to-Run winner (NNAISENSE): each muscle on or off, drawn
//! from a Bernoulli, so its greedy policy is a pattern policy by construction.
//!
//! * this file: the configs ([`PpoConfig`], [`PpoTrainConfig`]), every hyper-parameter one
//!   documented field;
//! * [`policy`]: the heads (categorical, Bernoulli, diagonal Gaussian, Beta) and their
//!   log-probabilities and entropies;
//! * [`agent`]: actor and critic networks, the running observation normalisation, acting,
//!   saving and loading;
//! * [`mod@train`]: the on-policy loop, top to bottom: N envs in lockstep
//!   ([`crate::env::vector`]), GAE(lambda), the clipped surrogate with optional value clipping
//!   and an entropy bonus, minibatch epochs, learning-rate annealing and global gradient
//!   clipping; checkpoints with exact resume, validation and `best/` as every learner's.

pub mod agent;
pub mod evaluate;
mod loss;
pub mod policy;
mod rollout;
mod state;
pub mod train;
pub mod trained;

pub use agent::PpoAgent;
pub use evaluate::{evaluate_in, load_agent};
pub use policy::PolicyHead;
pub use train::{PpoSummary, train, train_many, train_until};

use crate::env::RunnerConfig;
use crate::nn::Activation;
use anyhow::Result;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Column names of a PPO run's `train.csv` (one row per finished training episode).
pub const CSV_HEADER: &str = "step,episode,return,length,terminated,truncated,distance,sps";
/// Column names of its `updates.csv` (one row per update), CleanRL's PPO scalars.
pub const UPDATES_HEADER: &str =
    "step,update,learning_rate,value_loss,policy_loss,entropy,old_approx_kl,approx_kl,clipfrac,explained_variance";

/// PPO hyper-parameters (defaults: CleanRL's `ppo_continuous_action.py`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PpoConfig {
    /// Envs stepped in lockstep (CleanRL `num_envs`). Range: 1-1024.
    pub num_envs: usize,
    /// Steps of each env per rollout (`num_steps`). Range: >= 1.
    pub num_steps: usize,
    /// Adam learning rate. Range: > 0.
    pub learning_rate: f64,
    /// Anneal the learning rate linearly to 0 over the run (`anneal_lr`).
    pub anneal_lr: bool,
    /// Discount. Range: [0, 1].
    pub gamma: f64,
    /// GAE lambda. Range: [0, 1].
    pub gae_lambda: f64,
    /// Minibatches per epoch (the batch `num_envs * num_steps` split evenly). Range: >= 1.
    pub num_minibatches: usize,
    /// Epochs over each rollout (`update_epochs`). Range: >= 1.
    pub update_epochs: usize,
    /// Normalise the advantages within each minibatch (`norm_adv`).
    pub norm_adv: bool,
    /// Surrogate clipping coefficient. Range: > 0.
    pub clip_coef: f64,
    /// Anneal the clipping coefficient linearly to 0 with the learning rate (SB3's
    /// `clip_range = "lin_0.2"`).
    pub anneal_clip: bool,
    /// Clip the value loss around the rollout's values as the surrogate is (`clip_vloss`).
    pub clip_vloss: bool,
    /// Entropy bonus coefficient. Range: >= 0.
    pub ent_coef: f64,
    /// Value loss coefficient. Range: >= 0.
    pub vf_coef: f64,
    /// Global gradient-norm clipping over both networks. Range: > 0.
    pub max_grad_norm: f64,
    /// Stop an update's epochs early once the approximate KL passes this (None: never).
    /// Range: > 0.
    pub target_kl: Option<f64>,
    /// Hidden widths of the actor and of the critic (separate networks, as CleanRL's).
    /// Range: each width 1-4096.
    pub hidden: Vec<usize>,
    /// Hidden nonlinearity.
    pub activation: Activation,
    /// The policy head: `auto` (categorical for discrete actions, Gaussian for boxes),
    /// `categorical`, `bernoulli` (each action entry at its low or high bound), `gaussian`
    /// (diagonal, state-independent log standard deviation) or `beta` (on the box).
    pub head: PolicyHead,
    /// The Gaussian head's starting log standard deviation (CleanRL: 0).
    pub log_std_init: f64,
    /// Normalise observations by a running mean and variance, saved with the agent and frozen
    /// for evaluation (SB3's `VecNormalize`, CleanRL's `NormalizeObservation`), clipped to
    /// `+-clip_obs`.
    pub norm_obs: bool,
    /// Clip of normalised observations. Range: > 0.
    pub clip_obs: f64,
    /// Scale rewards by the running standard deviation of the discounted return
    /// (CleanRL's `NormalizeReward`), clipped to `+-clip_reward`.
    pub norm_reward: bool,
    /// Clip of normalised rewards. Range: > 0.
    pub clip_reward: f64,
    /// Also learn from each sample's left/right mirror image (the env's mirror maps; the
    /// winner's mirror-symmetric data): the mirrored state, the mirrored action, the same
    /// advantage and return, importance-weighted by the ratio of the policy's probability of
    /// the mirrored action to the original's behaviour probability (clipped as any ratio).
    /// The approx_kl and clipfrac logged include the mirrored half. Default false.
    pub mirror: bool,
    /// Threads stepping the envs, the learner's included (0: the cores this job may use).
    /// Range: 0-64.
    pub threads: usize,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            num_envs: 1,
            num_steps: 2048,
            learning_rate: 3e-4,
            anneal_lr: true,
            gamma: 0.99,
            gae_lambda: 0.95,
            num_minibatches: 32,
            update_epochs: 10,
            norm_adv: true,
            clip_coef: 0.2,
            anneal_clip: false,
            clip_vloss: true,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            target_kl: None,
            hidden: vec![64, 64],
            activation: Activation::Tanh,
            head: PolicyHead::Auto,
            log_std_init: 0.0,
            norm_obs: false,
            clip_obs: 10.0,
            norm_reward: false,
            clip_reward: 10.0,
            mirror: false,
            threads: 0,
        }
    }
}

impl PpoConfig {
    /// Every setting in its range (an error names the field as `ppo.FIELD`).
    pub fn validate(&self) -> Result<()> {
        use crate::util::{ensure_at_least, ensure_in, ensure_min, ensure_positive, ensure_setting, ensure_widths};
        ensure_setting("ppo.num_envs", self.num_envs, "from 1 to 1024", (1..=1024).contains(&self.num_envs))?;
        ensure_min("ppo.num_steps", self.num_steps as u64, 1)?;
        ensure_positive("ppo.learning_rate", self.learning_rate)?;
        ensure_in("ppo.gamma", self.gamma, 0.0, 1.0)?;
        ensure_in("ppo.gae_lambda", self.gae_lambda, 0.0, 1.0)?;
        ensure_min("ppo.num_minibatches", self.num_minibatches as u64, 1)?;
        ensure_setting(
            "ppo.num_minibatches",
            self.num_minibatches,
            &format!("at most the batch, num_envs * num_steps = {}", self.num_envs * self.num_steps),
            self.num_minibatches <= self.num_envs * self.num_steps,
        )?;
        ensure_min("ppo.update_epochs", self.update_epochs as u64, 1)?;
        ensure_positive("ppo.clip_coef", self.clip_coef)?;
        ensure_at_least("ppo.ent_coef", self.ent_coef, 0.0)?;
        ensure_at_least("ppo.vf_coef", self.vf_coef, 0.0)?;
        ensure_positive("ppo.max_grad_norm", self.max_grad_norm)?;
        if let Some(k) = self.target_kl {
            ensure_positive("ppo.target_kl", k)?;
        }
        ensure_widths("ppo.hidden", &self.hidden)?;
        ensure_in("ppo.log_std_init", self.log_std_init, -20.0, 2.0)?;
        ensure_positive("ppo.clip_obs", self.clip_obs)?;
        ensure_positive("ppo.clip_reward", self.clip_reward)?;
        ensure_setting("ppo.threads", self.threads, "at most 64", self.threads <= 64)?;
        Ok(())
    }

    /// Samples per rollout (`num_envs * num_steps`).
    pub fn batch_size(&self) -> usize {
        self.num_envs * self.num_steps
    }
}

/// One PPO run (one agent, one seed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PpoTrainConfig {
    /// The learner, `"ppo"`: how `open_agent` recognises the folder (a config saved
    /// without it is recognised by its tables).
    pub learner: String,
    /// Env name (`cartpole`, `pendulum`, `runner`).
    pub env: String,
    /// Runner settings (used when `env = "runner"`).
    pub runner: RunnerConfig,
    /// Seed of this agent: network init, sampling, minibatch order and the envs' episodes.
    pub seed: u64,
    /// Env steps to train (decisions over all envs; rounded up to whole rollouts). Range: >= 1.
    pub total_steps: u64,
    /// Decide every this many env steps (the runner: 1 = every 10 ms). Range: 1-100.
    pub action_repeat: usize,
    /// Checkpoint after the first update once this many env steps have passed since the last.
    /// Range: >= 1.
    pub checkpoint_every: u64,
    /// Every this many env steps (after the update that passes it), evaluate the greedy policy
    /// on validation seeds and keep the best weights in `best/` (0: off).
    pub eval_every: u64,
    /// Validation episodes per evaluation. Range: >= 1 when eval_every > 0.
    pub eval_episodes: usize,
    /// Validation's start-state noise in place of `runner.reset_noise_scale` (as DDPG's).
    pub eval_reset_noise_scale: Option<f64>,
    /// With `eval_reset_noise_scale`, also validate from the training env's own starts and
    /// rank weights by the lower mean (as DDPG's).
    pub eval_unperturbed_episodes: usize,
    /// Write a TensorBoard event file beside `train.csv` (CleanRL's tags). Default true.
    #[serde(skip_serializing_if = "crate::util::is_true")]
    pub tensorboard: bool,
    /// PPO settings.
    pub ppo: PpoConfig,
    /// Start from this PPO agent folder's networks (and log-std) and observation
    /// normalisation (`checkpoint/model.safetensors`, e.g. a run's `best/`) instead of fresh
    /// ones: a later training stage, as the 2017 winner trained in stages. The optimizer and
    /// the return normalisation start fresh; the source must have the same networks and the
    /// runner the same physics. With several seeds, `{seed}` in the path stands for each seed.
    /// None (default): a fresh agent. Saved only when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub init_from: Option<std::path::PathBuf>,
}

impl Default for PpoTrainConfig {
    fn default() -> Self {
        Self {
            learner: "ppo".into(),
            env: "cartpole".into(),
            runner: RunnerConfig::default(),
            seed: 0,
            total_steps: 100_000,
            action_repeat: 1,
            checkpoint_every: 50_000,
            eval_every: 0,
            eval_episodes: 10,
            eval_reset_noise_scale: None,
            eval_unperturbed_episodes: 0,
            tensorboard: true,
            ppo: PpoConfig::default(),
            init_from: None,
        }
    }
}

impl PpoTrainConfig {
    /// Every setting in its range, and the combinations that depend on each other.
    pub fn validate(&self) -> Result<()> {
        crate::run::agent::check_learner(&self.learner, "ppo")?;
        crate::env::check_name(&self.env)?;
        crate::run::check_schedule(
            self.total_steps,
            self.checkpoint_every,
            self.eval_every,
            self.eval_episodes,
            self.eval_reset_noise_scale,
            self.eval_unperturbed_episodes,
        )?;
        crate::util::ensure_setting(
            "action_repeat",
            self.action_repeat,
            "from 1 to 100",
            (1..=100).contains(&self.action_repeat),
        )?;
        if self.env == "runner" {
            self.runner.check()?;
        }
        self.ppo.validate()
    }

    /// Read a TOML config, naming the file on error.
    pub fn load(path: &Path) -> Result<Self> {
        crate::util::load_config(path, "PPO config", Self::validate)
    }

    /// Read the config a run folder saved, with the physics of its version.
    pub fn load_saved(path: &Path) -> Result<Self> {
        crate::run::load_saved_config(path)
    }

    /// Apply `--set key=value` overrides.
    pub fn with_overrides(&self, sets: &[String]) -> Result<Self> {
        crate::util::apply_overrides_checked(self, sets, Self::validate)
    }
}
