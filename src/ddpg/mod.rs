//! DDPG (Lillicrap et al. 2015) with the 2017 seed teams' stabilisers, each a config switch.
//!
//! The algorithm reads top to bottom in `train.rs` (how it acts, stores and learns inside the
//! shared loop, [`crate::run::offpolicy`]), as SB3's DDPG is "TD3 without the tricks": TD3's
//! three are switches here. Every hyper-parameter is one documented field of [`DdpgConfig`] or
//! [`TrainConfig`].

pub mod agent;
pub mod noise;
pub mod nstep;
pub mod train;
pub mod trained;

pub use agent::Agent;
pub use noise::{NoiseConfig, NoiseKind, ParamNoiseProbe};
pub use train::TrainSummary;
pub use train::{EvalActor, evaluate, evaluate_best, evaluate_best_in, evaluate_in, train, train_many};

use crate::env::RunnerConfig;
use crate::nn::Activation;
use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Which output head the actor uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ActorHead {
    /// Sigmoid for [0, 1] action boxes (muscles), tanh scaled to the bounds otherwise.
    Auto,
    /// Logistic sigmoid scaled to the bounds.
    Sigmoid,
    /// tanh scaled to the bounds.
    Tanh,
}

/// DDPG hyper-parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DdpgConfig {
    /// Actor hidden widths. Range: each width 1-4096.
    pub actor_hidden: Vec<usize>,
    /// Critic hidden widths (the action joins the critic's input). Range: each width 1-4096.
    pub critic_hidden: Vec<usize>,
    /// Hidden nonlinearity of both networks.
    pub activation: Activation,
    /// Layer norm before each hidden nonlinearity.
    pub layer_norm: bool,
    /// Actor output head.
    pub actor_head: ActorHead,
    /// Actor learning rate (Adam). Range: > 0.
    pub actor_lr: f64,
    /// Critic learning rate (Adam). Range: > 0.
    pub critic_lr: f64,
    /// Critic L2 weight decay. Range: >= 0.
    pub critic_weight_decay: f64,
    /// Weight of the actor's pre-activation penalty: the actor loss adds `actor_preact_l2 *
    /// mean(z^2)` over the output layer's pre-activations `z` (before the sigmoid or tanh).
    /// It keeps excitations off the saturated ends, where the head's gradient vanishes and
    /// the policy stops changing. Default 0 (off, DDPG's loss). Range: >= 0.
    pub actor_preact_l2: f64,
    /// Discount per agent step. Range: [0, 1].
    pub gamma: f64,
    /// Rewards summed into each stored transition (n-step returns; default 1, DDPG's one-step
    /// target): a transition holds `sum_k gamma^k r_(t+k)` over `n_step` decisions and
    /// bootstraps `gamma^n_step` from the observation after them. At a termination the last
    /// transitions hold the rest of the episode; at a time limit the last `n_step - 1`
    /// decisions are not stored (no full window to bootstrap from). Range: 1-1000.
    pub n_step: usize,
    /// Soft target update rate. Range: (0, 1].
    pub tau: f64,
    /// Minibatch size. Range: >= 1.
    pub batch_size: usize,
    /// Replay capacity (transitions). Range: batch_size to 10^8.
    pub buffer_size: usize,
    /// Uniform-random actions before learning starts (agent steps).
    pub learning_starts: u64,
    /// Learn every this many agent steps (SB3's `train_freq`; default 1, at least 1): 2 halves
    /// the updates per decision. Range: >= 1.
    pub train_freq: usize,
    /// Gradient updates each time it learns (SB3's `gradient_steps`; default 1). Range: >= 1.
    pub updates_per_step: usize,
    /// Actor and target updates every this many critic updates (TD3-style delay; 1 = DDPG). Range: >= 1.
    pub policy_delay: usize,
    /// TD3's clipped double-Q: a second critic (with its own target and optimizer) and a
    /// Bellman target from the smaller of the two target critics, against the single critic's
    /// overestimation; the actor, exploration and the library's Q values use the first.
    pub twin_critics: bool,
    /// TD3's target-policy smoothing: Gaussian noise of this standard deviation, in units of
    /// half of each action's range (TD3's `policy_noise` on a [-1, 1] box: 0.2), on the target
    /// actor's action; 0 = off (DDPG). Range: >= 0.
    pub target_noise: f64,
    /// Clip of the smoothing noise, in the same units (TD3's `noise_clip`: 0.5). Range: >= 0.
    pub target_noise_clip: f64,
    /// Exploration.
    pub noise: NoiseConfig,
    /// Repeat each action this many env steps (frame skip). Range: 1-1000.
    pub action_repeat: usize,
    /// Multiply rewards by this before storing them. Range: > 0.
    pub reward_scale: f64,
    /// Also train each batch on its left/right mirror image (envs with mirror maps): twice
    /// the rows per update.
    pub reflection: bool,
    /// Also store each transition's left/right mirror image in the replay (envs with mirror
    /// maps): reflection's extra data at one batch's cost, as a sampled batch mixes both.
    pub mirror_replay: bool,
    /// Prioritized replay's exponent (Schaul et al. 2016; IMCL's 2017 agent): a transition is
    /// drawn in proportion to `(|TD error| + 1e-6)^per_alpha` (new ones at the largest priority
    /// yet) and its critic loss weighted by `(N P(i))^-beta` over the batch's largest, `beta`
    /// rising linearly from `per_beta` to 1 over `per_beta_steps` decisions. 0 (default):
    /// uniform replay. Range: 0-1. Saved only when on. The dense update weighs the rows in
    /// its own order, not candle's bit for bit.
    #[serde(skip_serializing_if = "is_zero")]
    pub per_alpha: f64,
    /// Prioritized replay's importance-sampling exponent at step 0 (default 0.4, Schaul et
    /// al.'s). Range: 0-1. Saved only when not the default.
    #[serde(skip_serializing_if = "is_default_per_beta")]
    pub per_beta: f64,
    /// Decisions over which prioritized replay's `beta` rises from `per_beta` to 1 (default
    /// 1,000,000; its own schedule, so a run extended on resume keeps its bits). Range: >= 1.
    /// Saved only when not the default.
    #[serde(skip_serializing_if = "is_default_per_beta_steps")]
    pub per_beta_steps: u64,
    /// Bootstrapped heads (THU-JGeek's double bootstrapped DDPG, after Osband et al.'s
    /// bootstrapped DQN): `heads` actor-critic pairs, each with its own random initial
    /// weights, targets and optimizers (no shared body). Every update trains each head on the
    /// same minibatch, each row's critic loss kept with probability `head_mask_prob` (the
    /// bootstrap mask, fixed per replay slot and head); the executed action is the heads'
    /// proposal with the largest sum of the heads' Q (`argmax_k sum_i Q_i(s, mu_k(s))`), plus
    /// the exploration noise; a parameter-noise episode perturbs one head drawn per episode.
    /// Tools that read one critic (the ladder's critic rung, the Q-range figure, exploration
    /// over a library, a DQN's `init_critic`) read head 0's. 1 (default): DDPG. Range: 1-16.
    /// Saved only when above 1. Each head's update costs one DDPG update.
    #[serde(skip_serializing_if = "is_one")]
    pub heads: usize,
    /// With `heads > 1`: the chance that a replay row counts in a head's critic loss
    /// (default 0.5, Osband et al.'s; 1 trains every head on every row). Range: (0, 1].
    /// Saved only when not the default.
    #[serde(skip_serializing_if = "is_default_head_mask_prob")]
    pub head_mask_prob: f64,
    /// Execute binary actions (muscle patterns): each action entry becomes its bound nearer
    /// to the actor's noisy output (0 or 1 on the runner: the harvester's threshold 0.5), the
    /// replay stores what was executed, the critic's targets use the binarized target actor,
    /// and the actor learns through the threshold as if it were the identity
    /// (straight-through estimator). Evaluation, harvest and figures then run the pattern
    /// policy. Off: DDPG's continuous actions.
    pub binary_actions: bool,
    /// Every update through candle's autograd, even where the dense path computes the same
    /// bits faster (ReLU networks without layer norm); benchmarks time the two side by side.
    /// Saved only when on.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub candle_autograd: bool,
    /// With `layer_norm`: layer norm and the nonlinearity from candle's tensor primitives,
    /// the slow reference of the fused op (benchmarks time the two). Saved only when on.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub layer_norm_primitives: bool,
}

/// [`DdpgConfig::per_beta`]'s default.
const DEFAULT_PER_BETA: f64 = 0.4;

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

fn is_default_per_beta(x: &f64) -> bool {
    *x == DEFAULT_PER_BETA
}

/// [`DdpgConfig::per_beta_steps`]'s default.
const DEFAULT_PER_BETA_STEPS: u64 = 1_000_000;

fn is_default_per_beta_steps(x: &u64) -> bool {
    *x == DEFAULT_PER_BETA_STEPS
}

fn is_one(x: &usize) -> bool {
    *x == 1
}

/// [`DdpgConfig::head_mask_prob`]'s default.
const DEFAULT_HEAD_MASK_PROB: f64 = 0.5;

fn is_default_head_mask_prob(x: &f64) -> bool {
    *x == DEFAULT_HEAD_MASK_PROB
}

impl Default for DdpgConfig {
    fn default() -> Self {
        Self {
            actor_hidden: vec![64, 64],
            critic_hidden: vec![64, 64],
            activation: Activation::Relu,
            layer_norm: false,
            actor_head: ActorHead::Auto,
            actor_lr: 1e-3,
            critic_lr: 1e-3,
            critic_weight_decay: 0.0,
            actor_preact_l2: 0.0,
            gamma: 0.99,
            n_step: 1,
            tau: 0.005,
            batch_size: 64,
            buffer_size: 1_000_000,
            learning_starts: 1000,
            train_freq: 1,
            updates_per_step: 1,
            policy_delay: 1,
            twin_critics: false,
            target_noise: 0.0,
            target_noise_clip: 0.5,
            noise: NoiseConfig::default(),
            action_repeat: 1,
            reward_scale: 1.0,
            reflection: false,
            mirror_replay: false,
            per_alpha: 0.0,
            per_beta: DEFAULT_PER_BETA,
            per_beta_steps: DEFAULT_PER_BETA_STEPS,
            heads: 1,
            head_mask_prob: DEFAULT_HEAD_MASK_PROB,
            binary_actions: false,
            candle_autograd: false,
            layer_norm_primitives: false,
        }
    }
}

/// One training run (one agent, one seed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// The learner, `"ddpg"`: how `open_agent` recognises the folder (a config saved
    /// without it is recognised by its tables).
    pub learner: String,
    /// Env name (`pendulum`, `cartpole`, `runner`).
    pub env: String,
    /// Runner settings (used when `env = "runner"`).
    pub runner: RunnerConfig,
    /// Seed of this agent: network init, noise, sampling and env episodes.
    pub seed: u64,
    /// Agent steps to train. Range: >= 1.
    pub total_steps: u64,
    /// Checkpoint at the first episode end after every this many agent steps. Range: >= 1.
    pub checkpoint_every: u64,
    /// Every this many agent steps (at the next episode end), evaluate the deterministic actor
    /// on validation seeds and keep the best weights in `best/`, itself an agent folder (SB3's
    /// EvalCallback; DDPG on the runner can collapse after its peak); 0: off.
    pub eval_every: u64,
    /// Validation episodes per evaluation. Range: >= 1 when eval_every > 0.
    pub eval_episodes: usize,
    /// Validation's start-state noise in place of `runner.reset_noise_scale` (radians, see
    /// [`RunnerConfig::reset_noise_scale`]); None: the training env's. At difficulty 0, with
    /// noise and several episodes, the kept weights are those whose gait survives perturbed
    /// starts rather than the best single deterministic episode. Range: >= 0.
    pub eval_reset_noise_scale: Option<f64>,
    /// With `eval_reset_noise_scale`, validation also runs this many episodes from the
    /// training env's own starts and ranks weights by the lower of the two mean scores, so
    /// that the kept gait runs from the 2017 start and survives perturbed ones (0: off).
    pub eval_unperturbed_episodes: usize,
    /// Write a TensorBoard event file (`events.out.tfevents.musclepat`) beside `train.csv`:
    /// the same scalars under CleanRL's tags, and validation under `eval/`. Default true.
    #[serde(skip_serializing_if = "crate::util::is_true")]
    pub tensorboard: bool,
    /// Population-style restarts of an attempt that has not learned by a deadline (off by
    /// default): fresh weights from the seed and the attempt number, an empty replay and the
    /// noise schedule from its start; `best/` keeps the best weights of all attempts and
    /// `restarts.csv` lists the attempts given up.
    pub restart: crate::run::RestartConfig,
    /// Training episodes that stand still end as terminations (off by default; validation and
    /// evaluation run whole episodes).
    pub stall: crate::run::StallConfig,
    /// DDPG settings.
    pub ddpg: DdpgConfig,
    /// Critic-guided exploration over a pattern library (scenario A; off without a library).
    pub explore: ExploreConfig,
    /// Start from this agent folder's networks and optimizer moments
    /// (`checkpoint/model.safetensors`, e.g. a run's `best/`) instead of fresh weights, and act
    /// with that policy from the first step (no uniform-random warm-up); updates start once
    /// the replay holds `ddpg.learning_starts` transitions. With several seeds, `{seed}` in
    /// the path stands for each seed. None: a fresh agent.
    pub init_from: Option<std::path::PathBuf>,
}

/// Critic-guided exploration (the paper's scenario A): with probability `prob` (annealed
/// linearly to `prob_final` over `anneal_steps` from `from_step`) execute the library pattern
/// the critic values most, `argmax_p Q(s, p)`, instead of the actor's noisy action.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExploreConfig {
    /// Pattern library (none: plain DDPG exploration).
    pub library: Option<std::path::PathBuf>,
    /// Only its `top` most frequent patterns. Range: >= 1.
    pub top: Option<usize>,
    /// Library widening.
    pub expansion: crate::run::Expansion,
    /// Probability of a library action when exploration starts ... Range: [0, 1].
    pub prob: f64,
    /// ... annealed linearly to this ... Range: [0, 1].
    pub prob_final: f64,
    /// ... over this many agent steps.
    pub anneal_steps: u64,
    /// Agent step at which library exploration starts (the resumed run's step).
    pub from_step: u64,
}

impl Default for ExploreConfig {
    fn default() -> Self {
        Self {
            library: None,
            top: None,
            expansion: crate::run::Expansion::None,
            prob: 0.5,
            prob_final: 0.1,
            anneal_steps: 100_000,
            from_step: 0,
        }
    }
}

impl ExploreConfig {
    /// Library-action probability at agent step `step`.
    pub fn prob_at(&self, step: u64) -> f64 {
        if step < self.from_step {
            return 0.0;
        }
        let f = ((step - self.from_step) as f64 / self.anneal_steps.max(1) as f64).min(1.0);
        self.prob + f * (self.prob_final - self.prob)
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            learner: "ddpg".into(),
            env: "pendulum".into(),
            runner: RunnerConfig::default(),
            seed: 0,
            total_steps: 20_000,
            checkpoint_every: 5_000,
            eval_every: 0,
            eval_episodes: 5,
            eval_reset_noise_scale: None,
            eval_unperturbed_episodes: 0,
            tensorboard: true,
            restart: crate::run::RestartConfig::default(),
            stall: crate::run::StallConfig::default(),
            ddpg: DdpgConfig::default(),
            explore: ExploreConfig::default(),
            init_from: None,
        }
    }
}

impl TrainConfig {
    /// Read a TOML config, naming the file on error.
    pub fn load(path: &Path) -> Result<Self> {
        crate::util::load_config(path, "training config", Self::validate)
    }

    /// Read the config a run folder saved, with the physics of its version
    /// ([`crate::run::load_saved_config`]).
    pub fn load_saved(path: &Path) -> Result<Self> {
        crate::run::load_saved_config(path)
    }

    /// Apply `key.path=value` overrides (see [`crate::util::apply_overrides`]).
    pub fn with_overrides(&self, sets: &[String]) -> Result<Self> {
        crate::util::apply_overrides_checked(self, sets, Self::validate)
    }
}

impl DdpgConfig {
    /// Every setting in its range (an error names the field as `ddpg.FIELD`, its value and
    /// the range; docs/robustness.md lists them).
    pub fn validate(&self) -> Result<()> {
        use crate::util::{ensure_at_least, ensure_in, ensure_min, ensure_positive, ensure_setting, ensure_widths};
        ensure_widths("ddpg.actor_hidden", &self.actor_hidden)?;
        ensure_widths("ddpg.critic_hidden", &self.critic_hidden)?;
        ensure_positive("ddpg.actor_lr", self.actor_lr)?;
        ensure_positive("ddpg.critic_lr", self.critic_lr)?;
        ensure_at_least("ddpg.critic_weight_decay", self.critic_weight_decay, 0.0)?;
        ensure_at_least("ddpg.actor_preact_l2", self.actor_preact_l2, 0.0)?;
        ensure_in("ddpg.gamma", self.gamma, 0.0, 1.0)?;
        ensure_setting("ddpg.n_step", self.n_step, "from 1 to 1000", (1..=1000).contains(&self.n_step))?;
        ensure_setting("ddpg.tau", self.tau, "in (0, 1]", self.tau > 0.0 && self.tau <= 1.0)?;
        ensure_min("ddpg.batch_size", self.batch_size as u64, 1)?;
        ensure_setting(
            "ddpg.buffer_size",
            self.buffer_size,
            &format!("at least ddpg.batch_size ({}) and at most 100000000", self.batch_size),
            self.buffer_size >= self.batch_size && self.buffer_size <= 100_000_000,
        )?;
        ensure_min("ddpg.train_freq", self.train_freq as u64, 1)?;
        ensure_min("ddpg.updates_per_step", self.updates_per_step as u64, 1)?;
        ensure_min("ddpg.policy_delay", self.policy_delay as u64, 1)?;
        ensure_at_least("ddpg.target_noise", self.target_noise, 0.0)?;
        ensure_at_least("ddpg.target_noise_clip", self.target_noise_clip, 0.0)?;
        ensure_setting(
            "ddpg.action_repeat",
            self.action_repeat,
            "from 1 to 1000",
            (1..=1000).contains(&self.action_repeat),
        )?;
        ensure_positive("ddpg.reward_scale", self.reward_scale)?;
        ensure_in("ddpg.per_alpha", self.per_alpha, 0.0, 1.0)?;
        ensure_in("ddpg.per_beta", self.per_beta, 0.0, 1.0)?;
        ensure_min("ddpg.per_beta_steps", self.per_beta_steps, 1)?;
        ensure_setting("ddpg.heads", self.heads, "from 1 to 16", (1..=16).contains(&self.heads))?;
        ensure_setting(
            "ddpg.head_mask_prob",
            self.head_mask_prob,
            "in (0, 1]",
            self.head_mask_prob > 0.0 && self.head_mask_prob <= 1.0,
        )?;
        if self.heads > 1 && self.per_alpha > 0.0 {
            bail!(
                "ddpg.heads = {} with ddpg.per_alpha = {}: bootstrapped heads and prioritized replay do not combine (each head's TD errors would set one priority); turn one off",
                self.heads,
                self.per_alpha
            );
        }
        self.noise.validate()
    }
}

impl TrainConfig {
    /// Every setting in its range, and the combinations that depend on each other: the
    /// runner's, DDPG's with its noise, exploration's, the restart judge's and the stall's.
    pub fn validate(&self) -> Result<()> {
        crate::run::agent::check_learner(&self.learner, "ddpg")?;
        crate::env::check_name(&self.env)?;
        use crate::util::{ensure_in, ensure_min};
        crate::run::check_schedule(
            self.total_steps,
            self.checkpoint_every,
            self.eval_every,
            self.eval_episodes,
            self.eval_reset_noise_scale,
            self.eval_unperturbed_episodes,
        )?;
        self.runner.check()?;
        self.ddpg.validate()?;
        let e = &self.explore;
        ensure_in("explore.prob", e.prob, 0.0, 1.0)?;
        ensure_in("explore.prob_final", e.prob_final, 0.0, 1.0)?;
        if let Some(t) = e.top {
            ensure_min("explore.top", t as u64, 1)?;
        }
        self.restart.validate()?;
        self.stall.check()
    }
}
