//! Discrete SAC over a pattern library (Christodoulou 2019, as CleanRL's `sac_atari.py`): a
//! categorical actor over the library's patterns (or a discrete env's actions), twin critics
//! that value every pattern at once, hard-copied targets, and an entropy temperature tuned
//! toward `target_entropy_scale * log |A|`. The learner the one door was proved with: its
//! room is this folder; outside it, a line in `src/lib.rs` and `src/agent.rs`, its CLI file
//! and the CLI enum.
//!
//! ```
//! use musclepat::sac::{self, SacTrainConfig};
//!
//! let dir = tempfile::tempdir()?;
//! let mut cfg = SacTrainConfig { total_steps: 600, checkpoint_every: 300, ..Default::default() };
//! cfg.sac.learning_starts = 200;
//! let s = sac::train(&cfg, dir.path(), false, false)?;
//! assert_eq!((s.steps, s.actions), (600, 2));
//! let agent = musclepat::agent::open_agent(dir.path(), false)?;
//! assert!(agent.learner() == "sac" && agent.sampler().is_some() && agent.critic().is_some());
//! # Ok::<(), anyhow::Error>(())
//! ```

mod agent;
mod train;
pub mod trained;

pub use agent::SacAgent;
pub use train::{SacSummary, build_env, train, train_many, train_until};

use crate::env::RunnerConfig;
use crate::harvest::Expansion;
use anyhow::Result;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// `train.csv` columns: the loop's, then SAC's.
pub const CSV_HEADER: &str = "step,episode,return,length,terminated,truncated,distance,sps,qf_loss,actor_loss,alpha";

/// SAC's hyper-parameters (`[sac]`; defaults CleanRL's `sac_atari.py` but the networks, an
/// MLP for the runner's observation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SacConfig {
    /// Hidden widths of the actor and of each critic. Default [256, 256].
    pub hidden: Vec<usize>,
    /// Critics' Adam learning rate. Default 3e-4. Range: > 0.
    pub q_lr: f64,
    /// Actor's (and the temperature's) Adam learning rate. Default 3e-4. Range: > 0.
    pub policy_lr: f64,
    /// Discount. Default 0.99. Range: [0, 1].
    pub gamma: f64,
    /// Target update weight: 1 copies the critics (CleanRL's). Default 1. Range: (0, 1].
    pub tau: f64,
    /// Agent steps between target updates. Default 8000. Range: >= 1.
    pub target_network_frequency: u64,
    /// Minibatch size. Default 64. Range: >= 1.
    pub batch_size: usize,
    /// Replay capacity (transitions). Default 100000. Range: >= 1.
    pub buffer_size: usize,
    /// Uniformly random actions before this step; updates start there. Default 20000.
    pub learning_starts: u64,
    /// Agent steps between updates. Default 4. Range: >= 1.
    pub update_frequency: u64,
    /// Tune the temperature toward the target entropy (else `alpha` fixed). Default true.
    pub autotune: bool,
    /// The temperature, fixed (and the tuned one's start: log alpha from it). Default 0.2
    /// fixed, 1.0 tuned start as CleanRL's. Range: > 0.
    pub alpha: f64,
    /// Target entropy as a share of the uniform policy's, `log |A|`. Default 0.89.
    /// Range: [0, 1].
    pub target_entropy_scale: f64,
    /// Reward multiplier for learning (the log keeps the true reward). Default 1. Range: > 0.
    pub reward_scale: f64,
    /// Env steps each decision is held (4: the runner's 40 ms). Default 1. Range: >= 1.
    pub action_repeat: usize,
}

impl Default for SacConfig {
    fn default() -> Self {
        Self {
            hidden: vec![256, 256],
            q_lr: 3e-4,
            policy_lr: 3e-4,
            gamma: 0.99,
            tau: 1.0,
            target_network_frequency: 8000,
            batch_size: 64,
            buffer_size: 100_000,
            learning_starts: 20_000,
            update_frequency: 4,
            autotune: true,
            alpha: 0.2,
            target_entropy_scale: 0.89,
            reward_scale: 1.0,
            action_repeat: 1,
        }
    }
}

/// One SAC run (one agent, one seed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SacTrainConfig {
    /// The learner, `"sac"`: how `open_agent` recognises the folder.
    pub learner: String,
    /// Env name (`cartpole`, or `runner` with a library).
    pub env: String,
    /// Runner settings (used when `env = "runner"`).
    pub runner: RunnerConfig,
    /// Seed of this agent: network init, sampling and env episodes.
    pub seed: u64,
    /// Agent steps (decisions) to train. Range: >= 1.
    pub total_steps: u64,
    /// Checkpoint at the first episode end after every this many agent steps. Range: >= 1.
    pub checkpoint_every: u64,
    /// Validate the greedy policy every this many agent steps, keeping the best in `best/`
    /// (0: off).
    pub eval_every: u64,
    /// Validation episodes. Range: >= 1 when eval_every > 0.
    pub eval_episodes: usize,
    /// Write a TensorBoard event file beside `train.csv`. Default true.
    #[serde(skip_serializing_if = "crate::util::is_true")]
    pub tensorboard: bool,
    /// The pattern library whose patterns are the actions (a box env needs one).
    pub library: Option<PathBuf>,
    /// Only the library's `top` most frequent patterns.
    pub top: Option<usize>,
    /// Library widening (as the DQN's).
    pub expansion: Expansion,
    /// SAC settings.
    pub sac: SacConfig,
}

impl Default for SacTrainConfig {
    fn default() -> Self {
        Self {
            learner: "sac".into(),
            env: "cartpole".into(),
            runner: RunnerConfig::default(),
            seed: 0,
            total_steps: 50_000,
            checkpoint_every: 10_000,
            eval_every: 0,
            eval_episodes: 10,
            tensorboard: true,
            library: None,
            top: None,
            expansion: Expansion::None,
            sac: SacConfig::default(),
        }
    }
}

impl SacTrainConfig {
    /// Read a TOML config, naming the file on error.
    pub fn load(path: &Path) -> Result<Self> {
        crate::util::load_config(path, "SAC config", Self::validate)
    }

    /// Read the config a run folder saved, with the physics of its version.
    pub fn load_saved(path: &Path) -> Result<Self> {
        crate::run::load_saved_config(path)
    }

    /// Apply `--set key=value` overrides.
    pub fn with_overrides(&self, sets: &[String]) -> Result<Self> {
        crate::util::apply_overrides_checked(self, sets, Self::validate)
    }

    /// Every setting in its range (an error names the field).
    pub fn validate(&self) -> Result<()> {
        use crate::util::{ensure_in, ensure_min, ensure_positive, ensure_setting, ensure_widths};
        crate::run::agent::check_learner(&self.learner, "sac")?;
        crate::env::check_name(&self.env)?;
        crate::run::check_schedule(
            self.total_steps,
            self.checkpoint_every,
            self.eval_every,
            self.eval_episodes,
            None,
            0,
        )?;
        let s = &self.sac;
        ensure_widths("sac.hidden", &s.hidden)?;
        ensure_positive("sac.q_lr", s.q_lr)?;
        ensure_positive("sac.policy_lr", s.policy_lr)?;
        ensure_in("sac.gamma", s.gamma, 0.0, 1.0)?;
        ensure_setting("sac.tau", s.tau, "in (0, 1]", s.tau > 0.0 && s.tau <= 1.0)?;
        ensure_min("sac.target_network_frequency", s.target_network_frequency, 1)?;
        ensure_min("sac.batch_size", s.batch_size as u64, 1)?;
        ensure_min("sac.buffer_size", s.buffer_size as u64, 1)?;
        ensure_min("sac.update_frequency", s.update_frequency, 1)?;
        ensure_positive("sac.alpha", s.alpha)?;
        ensure_in("sac.target_entropy_scale", s.target_entropy_scale, 0.0, 1.0)?;
        ensure_positive("sac.reward_scale", s.reward_scale)?;
        ensure_min("sac.action_repeat", s.action_repeat as u64, 1)?;
        if self.env == "runner" {
            self.runner.check()?;
        }
        Ok(())
    }
}
