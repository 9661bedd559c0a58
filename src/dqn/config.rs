//! The DQN configs: the learner's hyper-parameters (`[dqn]`) and a run's (`DqnTrainConfig`),
//! their defaults, checks and files.

use crate::env::RunnerConfig;
use crate::harvest::Expansion;
use crate::nn::Activation;
use anyhow::Result;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Column names of a DQN run's `train.csv`.
pub const CSV_HEADER: &str = "step,episode,return,length,terminated,truncated,distance,sps,qf_loss,epsilon";

/// DQN hyper-parameters (defaults: SB3's DQN defaults, with a [64, 64] critic like DDPG's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DqnConfig {
    /// Critic hidden widths (match the DDPG critic to initialise from it). Range: each width 1-4096.
    pub hidden: Vec<usize>,
    /// Hidden nonlinearity.
    pub activation: Activation,
    /// Layer norm before each hidden nonlinearity.
    pub layer_norm: bool,
    /// Adam learning rate. Range: > 0.
    pub lr: f64,
    /// Discount per agent step. Range: [0, 1].
    pub gamma: f64,
    /// Minibatch size. Range: >= 1.
    pub batch_size: usize,
    /// Replay capacity (transitions). Range: batch_size to 10^8.
    pub buffer_size: usize,
    /// Uniform-random actions before learning starts (agent steps).
    pub learning_starts: u64,
    /// Train every this many agent steps ... Range: >= 1.
    pub train_freq: u64,
    /// ... with this many gradient steps. Range: >= 1.
    pub gradient_steps: usize,
    /// Update the target every this many agent steps. Range: >= 1.
    pub target_update_interval: u64,
    /// Target update rate: 1 copies (classic DQN), below 1 Polyak-averages. Range: (0, 1].
    pub tau: f64,
    /// Epsilon decays linearly over this fraction of `total_steps` ... Range: [0, 1].
    pub exploration_fraction: f64,
    /// ... from this ... Range: [0, 1].
    pub exploration_initial_eps: f64,
    /// ... to this. Range: [0, 1].
    pub exploration_final_eps: f64,
    /// Double DQN: the online critic picks the next action, the target values it.
    pub double_dqn: bool,
    /// Huber loss (quadratic within `huber_delta`, linear beyond) instead of squared error.
    pub huber: bool,
    /// Where Huber's loss turns linear, in scaled reward units (default 1, SB3's). Beyond it
    /// a TD error's gradient is its sign alone. Range: > 0.
    #[serde(skip_serializing_if = "crate::util::is_unit")]
    pub huber_delta: f64,
    /// DecQN ([`decqn`]): one Q-value per muscle and per bang-bang choice, `Q(s, a) =
    /// mean_i Q_i(s, a_i)`, over every pattern, or with a `library` over its patterns only
    /// (the per-muscle network as a DQN over the library). Default false.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub decoupled: bool,
    /// A growing library (DecQN over a library): a pattern outside the library that the
    /// per-muscle greedy choice prefers to every library pattern at this many training
    /// decisions joins it; `library_growth.csv` records when. 0 (default): the library is
    /// fixed.
    #[serde(skip_serializing_if = "crate::util::is_zero")]
    pub grow_after: u64,
    /// n-step returns (1 = one-step TD). Range: 1-1000.
    pub n_step: usize,
    /// Clip the global gradient norm to this (0: off). Range: >= 0.
    pub max_grad_norm: f64,
    /// Multiply rewards by this before storing them. Range: > 0.
    pub reward_scale: f64,
    /// Repeat each action this many env steps. Range: 1-1000.
    pub action_repeat: usize,
    /// Anneal the critic's learning rate linearly from `lr` to this over `total_steps` (a
    /// rate that ends low keeps the final policy where training left it); the per-muscle
    /// advantage network keeps `lr` (the measured pattern-agent runs); None: constant. Range: >= 0.
    pub lr_final: Option<f64>,
    /// With a demonstrator (`demo`), it acts for this many agent steps first
    /// (epsilon-greedy around its choice), filling the replay with its transitions.
    pub demo_steps: u64,
    /// JSRL's jump start (Uchendu et al. 2023), with a demonstrator (`demo`): it acts greedily
    /// for the first `jump_start` decisions of every episode, the DQN for the rest; the guide
    /// horizon shrinks linearly to 0 at agent step `jump_start_until` (its curriculum), after
    /// which the DQN acts alone. 0 (the default): off.
    #[serde(skip_serializing_if = "is_zero_u64")]
    pub jump_start: u64,
    /// The agent step at which `jump_start`'s horizon reaches 0 (0 with `jump_start` above 0:
    /// `total_steps`).
    #[serde(skip_serializing_if = "is_zero_u64")]
    pub jump_start_until: u64,
    /// DQfD's large-margin loss (Hester et al. 2018), in reward-scaled Q units: every other
    /// pattern must score at least this much below the demonstrator's choice. Range: >= 0.
    pub margin: f64,
    /// Weight of the large-margin loss against the TD loss, on every batch state the
    /// demonstrator labels (0: off; DQfD's lambda_2 is 1). Range: >= 0.
    pub margin_weight: f64,
    /// With a demonstrator: Bellman targets value its choice at the next state instead of
    /// the greedy one (conservative: no bootstrapping from patterns it never takes).
    pub demo_targets: bool,
    /// Add a per-muscle advantage (action branching, Tavakoli et al. 2018):
    /// `Q(s, p) = C(s, p) + u(s) . (2 p - 1)`, `C` the critic, `u` an actor-shaped network
    /// with a linear head. With `init_critic`, `u` starts from that agent's actor (its
    /// pre-sigmoid outputs times `branch_scale`), so the greedy pattern starts as the one
    /// that best matches the actor's binarized output. Off: the critic alone.
    pub branch_advantage: bool,
    /// Scale of the actor's pre-sigmoid outputs when they start `u` (Q units per logit). Range: finite.
    pub branch_scale: f64,
    /// Centre the per-muscle advantage as dueling networks centre theirs:
    /// `u(s) . (2 p - 1) - |u(s)|_1`, which is 0 at the pattern `u` prefers and negative
    /// elsewhere, so the critic alone values the greedy pattern (without it, the advantage adds
    /// up to `|u(s)|_1` to every Q value, a state-dependent offset that terminal targets
    /// never see). Default false.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub branch_centered: bool,
    /// Patterns the update scores exactly per state for its maxima (Double DQN's next
    /// action, the margin loss's): the best of a first-order model of the critic plus the
    /// exact advantage. 0 (default): every pattern. The acting policy always scores every
    /// pattern.
    pub shortlist: usize,
    /// How the margin loss finds its maximiser `max_a [Q(s, a) + margin (a != a_E)]`. 0
    /// (default): as the update's other maxima (`shortlist`: exact scores of the model's best,
    /// then the best of them). k > 0: the model's k best patterns other than the label go into
    /// the training pass itself, which computes `Q` there anyway, and the loss is the hinge
    /// `max(0, max_c Q(s, c) + margin - Q(s, a_E))` over them: no separate exact scoring of the
    /// batch states. Needs `shortlist > 0` (the model); off the fused path (layer norm, other
    /// activations) the maximiser is every pattern's, as with 0.
    #[serde(skip_serializing_if = "crate::util::is_zero")]
    pub margin_shortlist: usize,
    /// Threads one update runs on: 2 computes the Bellman targets (the next states' maxima
    /// and target values) beside the batch states' passes (the advantage, the margin's
    /// maximisers, the critic's training pass), then the critic's and the advantage's
    /// backward passes side by side; more adds nothing. The same results, bit for bit, at
    /// any count. 0 (default): the cores left to this agent (the machine's cores over the
    /// agents training at once, see [`crate::util::per_core`]), at most 2. Dense path only
    /// (ReLU, no layer norm); candle's stays on one thread.
    #[serde(skip_serializing_if = "crate::util::is_zero")]
    pub update_threads: usize,
    /// Draw exploratory actions (uniform before `learning_starts`, epsilon's afterwards) in
    /// proportion to each library pattern's harvest count instead of uniformly, so that
    /// exploration executes the patterns the library's agents executed as often as they did
    /// (a pattern with no count, e.g. a mirror, weighs as one). Needs a library (training
    /// refuses it without one); not DecQN.
    /// Default false.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub explore_by_count: bool,
    /// Temporally-extended epsilon-greedy (Dabney et al. 2021, "ez-greedy"): an exploratory
    /// action is held for `n ~ zeta(explore_hold)` decisions (`P(n) ~ n^-mu`, at most
    /// [`EXPLORE_HOLD_MAX`], ending with the episode) instead of one; not DecQN. 0 (default):
    /// off. Range: 0 or > 1 (Dabney's mu = 2).
    #[serde(skip_serializing_if = "crate::util::is_zero_f64")]
    pub explore_hold: f64,
    /// With a demonstrator (`demo`) and `branch_advantage`: before the first decision, fit the
    /// per-muscle advantage `u` to the demonstrator for this many Adam steps (minibatches of
    /// `batch_size`, mean squared error between `u(s)` and `branch_scale . (2 p_E - 1)`, `p_E`
    /// its pattern at `s`), on its own greedy episodes, so the greedy pattern starts as its
    /// choice (kickstarting's distillation, done once). 0 (default): off.
    #[serde(skip_serializing_if = "crate::util::is_zero")]
    pub advantage_fit: u64,
    /// The demonstrator's episodes `advantage_fit` fits on (seeds of their own, disjoint from
    /// training, validation and evaluation). Default 20. Range: >= 1.
    #[serde(skip_serializing_if = "is_default_fit_episodes")]
    pub advantage_fit_episodes: usize,
    /// The fit's Adam learning rate. Default 1e-3. Range: > 0.
    #[serde(skip_serializing_if = "is_default_fit_lr")]
    pub advantage_fit_lr: f64,
}

const FIT_EPISODES: usize = 20;
const FIT_LR: f64 = 1e-3;

fn is_default_fit_episodes(n: &usize) -> bool {
    *n == FIT_EPISODES
}

fn is_default_fit_lr(lr: &f64) -> bool {
    *lr == FIT_LR
}

/// The longest hold of an exploratory action under `dqn.explore_hold`, in decisions.
pub const EXPLORE_HOLD_MAX: usize = 100;

impl Default for DqnConfig {
    fn default() -> Self {
        Self {
            hidden: vec![64, 64],
            activation: Activation::Relu,
            layer_norm: false,
            lr: 1e-4,
            gamma: 0.99,
            batch_size: 32,
            buffer_size: 1_000_000,
            learning_starts: 100,
            train_freq: 4,
            gradient_steps: 1,
            target_update_interval: 10_000,
            tau: 1.0,
            exploration_fraction: 0.1,
            exploration_initial_eps: 1.0,
            exploration_final_eps: 0.05,
            double_dqn: true,
            huber: true,
            n_step: 1,
            max_grad_norm: 10.0,
            reward_scale: 1.0,
            action_repeat: 1,
            lr_final: None,
            demo_steps: 0,
            jump_start: 0,
            jump_start_until: 0,
            margin: 0.8,
            margin_weight: 1.0,
            demo_targets: false,
            branch_advantage: false,
            branch_scale: 1.0,
            branch_centered: false,
            shortlist: 0,
            margin_shortlist: 0,
            update_threads: 0,
            huber_delta: 1.0,
            decoupled: false,
            grow_after: 0,
            explore_by_count: false,
            explore_hold: 0.0,
            advantage_fit: 0,
            advantage_fit_episodes: FIT_EPISODES,
            advantage_fit_lr: FIT_LR,
        }
    }
}

/// One DQN run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DqnTrainConfig {
    /// The learner, `"dqn"`: how `open_agent` recognises the folder (a config saved
    /// without it is recognised by its tables).
    pub learner: String,
    /// Env name.
    pub env: String,
    /// Runner settings.
    pub runner: RunnerConfig,
    /// Seed: init, exploration, sampling and env episodes.
    pub seed: u64,
    /// Agent steps to train. Range: >= 1.
    pub total_steps: u64,
    /// Checkpoint at the first episode end after every this many agent steps. Range: >= 1.
    pub checkpoint_every: u64,
    /// Pattern library whose patterns are the actions (needed for continuous envs; a
    /// discrete env's actions are its own, as one-hot critic inputs).
    pub library: Option<PathBuf>,
    /// Only the `top` most frequent patterns. Range: >= 1.
    pub top: Option<usize>,
    /// Widen the library (mirrors, per-leg product).
    pub expansion: Expansion,
    /// Initialise the critic from this DDPG agent folder (its `checkpoint/model.safetensors`).
    pub init_critic: Option<PathBuf>,
    /// A DDPG agent folder whose pattern policy demonstrates (DQfD): the library pattern
    /// nearest to its binarized action acts for the first `dqn.demo_steps` steps and labels
    /// every batch state for the large-margin loss. Its env settings must be the DQN's.
    pub demo: Option<PathBuf>,
    /// Every this many agent steps (at the next episode end), evaluate the greedy policy on
    /// validation seeds and keep the best weights in `best/` (SB3's EvalCallback); 0: off.
    pub eval_every: u64,
    /// Validation episodes per evaluation. Range: >= 1 when eval_every > 0.
    pub eval_episodes: usize,
    /// Validation starts perturbed by this scale (radians; see
    /// [`RunnerConfig::reset_noise_scale`]); None: the training env's. At difficulty 0, where
    /// every unperturbed episode is one trajectory, it keeps weights whose gait survives more
    /// than that trajectory, and the evaluation's perturbed episodes are not validation's. Range: >= 0.
    pub eval_reset_noise_scale: Option<f64>,
    /// With `eval_reset_noise_scale`, validation also runs this many episodes from the
    /// training env's own starts and ranks weights by the lower of the two mean scores (0: off).
    pub eval_unperturbed_episodes: usize,
    /// Write a TensorBoard event file (`events.out.tfevents.musclepat`) beside `train.csv`:
    /// the same scalars under CleanRL's tags, and validation under `eval/`. Default true.
    #[serde(skip_serializing_if = "crate::util::is_true")]
    pub tensorboard: bool,
    /// Judged restarts, as DDPG's `[restart]` (off by default): an attempt whose training
    /// distance (or validation) is too low by its deadline starts over with fresh weights
    /// and an empty replay, its exploration from the beginning; `restarts.csv` lists the
    /// attempts given up. DecQN only.
    #[serde(skip_serializing_if = "crate::run::RestartConfig::is_off")]
    pub restart: crate::run::RestartConfig,
    /// Hyper-parameters.
    pub dqn: DqnConfig,
}

impl Default for DqnTrainConfig {
    fn default() -> Self {
        Self {
            learner: "dqn".into(),
            env: "cartpole".into(),
            runner: RunnerConfig::default(),
            seed: 0,
            total_steps: 50_000,
            checkpoint_every: 10_000,
            library: None,
            top: None,
            expansion: Expansion::None,
            init_critic: None,
            demo: None,
            eval_every: 0,
            eval_episodes: 5,
            eval_reset_noise_scale: None,
            eval_unperturbed_episodes: 0,
            tensorboard: true,
            restart: Default::default(),
            dqn: DqnConfig::default(),
        }
    }
}

impl DqnTrainConfig {
    /// Read a TOML config, naming the file on error.
    pub fn load(path: &Path) -> Result<Self> {
        crate::util::load_config(path, "DQN config", Self::validate)
    }
    /// Read the config a run folder saved, with the physics of its version
    /// ([`crate::run::load_saved_config`]).
    pub fn load_saved(path: &Path) -> Result<Self> {
        crate::run::load_saved_config(path)
    }
    /// Apply `--set key=value` overrides.
    pub fn with_overrides(&self, sets: &[String]) -> Result<Self> {
        crate::util::apply_overrides_checked(self, sets, Self::validate)
    }
}

/// Whether a DQN run folder is a DecQN one (`dqn.decoupled`).
pub fn is_decoupled(dir: &Path) -> Result<bool> {
    Ok(DqnTrainConfig::load_saved(&dir.join("config.toml"))?.dqn.decoupled)
}

impl DqnConfig {
    /// Every setting in its range (an error names the field as `dqn.FIELD`, its value and the
    /// range; docs/robustness.md lists them).
    pub fn validate(&self) -> Result<()> {
        use crate::util::{ensure_at_least, ensure_in, ensure_min, ensure_positive, ensure_setting, ensure_widths};
        ensure_widths("dqn.hidden", &self.hidden)?;
        ensure_positive("dqn.lr", self.lr)?;
        if let Some(l) = self.lr_final {
            ensure_at_least("dqn.lr_final", l, 0.0)?;
        }
        ensure_in("dqn.gamma", self.gamma, 0.0, 1.0)?;
        ensure_min("dqn.batch_size", self.batch_size as u64, 1)?;
        ensure_positive("dqn.huber_delta", self.huber_delta)?;
        ensure_setting(
            "dqn.buffer_size",
            self.buffer_size,
            &format!("at least dqn.batch_size ({}) and at most 100000000", self.batch_size),
            self.buffer_size >= self.batch_size && self.buffer_size <= 100_000_000,
        )?;
        ensure_min("dqn.train_freq", self.train_freq, 1)?;
        ensure_min("dqn.gradient_steps", self.gradient_steps as u64, 1)?;
        ensure_min("dqn.target_update_interval", self.target_update_interval, 1)?;
        ensure_setting("dqn.tau", self.tau, "in (0, 1]", self.tau > 0.0 && self.tau <= 1.0)?;
        ensure_in("dqn.exploration_fraction", self.exploration_fraction, 0.0, 1.0)?;
        ensure_in("dqn.exploration_initial_eps", self.exploration_initial_eps, 0.0, 1.0)?;
        ensure_in("dqn.exploration_final_eps", self.exploration_final_eps, 0.0, 1.0)?;
        ensure_setting("dqn.n_step", self.n_step, "from 1 to 1000", (1..=1000).contains(&self.n_step))?;
        ensure_at_least("dqn.max_grad_norm", self.max_grad_norm, 0.0)?;
        ensure_positive("dqn.reward_scale", self.reward_scale)?;
        ensure_setting(
            "dqn.action_repeat",
            self.action_repeat,
            "from 1 to 1000",
            (1..=1000).contains(&self.action_repeat),
        )?;
        ensure_at_least("dqn.margin", self.margin, 0.0)?;
        ensure_at_least("dqn.margin_weight", self.margin_weight, 0.0)?;
        ensure_setting("dqn.branch_scale", self.branch_scale, "finite", self.branch_scale.is_finite())?;
        ensure_setting(
            "dqn.margin_shortlist",
            self.margin_shortlist,
            "0, or from 1 with dqn.shortlist above 0 (its first-order model ranks the candidates)",
            self.margin_shortlist == 0 || self.shortlist > 0,
        )?;
        ensure_setting(
            "dqn.update_threads",
            self.update_threads,
            "from 0 (the cores left to the agent, at most 2) to 64",
            self.update_threads <= 64,
        )?;
        ensure_setting(
            "dqn.explore_hold",
            self.explore_hold,
            "0 (off) or a finite exponent above 1",
            self.explore_hold == 0.0 || (self.explore_hold > 1.0 && self.explore_hold.is_finite()),
        )?;
        ensure_min("dqn.advantage_fit_episodes", self.advantage_fit_episodes as u64, 1)?;
        ensure_positive("dqn.advantage_fit_lr", self.advantage_fit_lr)?;
        Ok(())
    }
}

impl DqnTrainConfig {
    /// Every setting in its range, and the combinations that depend on each other.
    pub fn validate(&self) -> Result<()> {
        crate::run::agent::check_learner(&self.learner, "dqn")?;
        crate::env::check_name(&self.env)?;
        use crate::util::ensure_min;
        crate::run::check_schedule(
            self.total_steps,
            self.checkpoint_every,
            self.eval_every,
            self.eval_episodes,
            self.eval_reset_noise_scale,
            self.eval_unperturbed_episodes,
        )?;
        if let Some(t) = self.top {
            ensure_min("top", t as u64, 1)?;
        }
        if self.env == "runner" {
            self.runner.check()?;
        }
        self.restart.validate()?;
        crate::util::ensure_setting(
            "restart.check_after",
            self.restart.check_after,
            "0 unless dqn.decoupled (only DecQN starts over)",
            self.restart.check_after == 0 || self.dqn.decoupled,
        )?;
        crate::util::ensure_setting(
            "dqn.grow_after",
            self.dqn.grow_after,
            "0 unless dqn.decoupled with a library (it grows a DecQN agent's library)",
            self.dqn.grow_after == 0 || (self.dqn.decoupled && self.library.is_some()),
        )?;
        crate::util::ensure_setting(
            "dqn.explore_by_count",
            self.dqn.explore_by_count,
            "false with dqn.decoupled (DecQN explores uniformly)",
            !self.dqn.explore_by_count || !self.dqn.decoupled,
        )?;
        crate::util::ensure_setting(
            "dqn.explore_hold",
            self.dqn.explore_hold,
            "0 with dqn.decoupled (DecQN's exploratory patterns last one decision)",
            self.dqn.explore_hold == 0.0 || !self.dqn.decoupled,
        )?;
        crate::util::ensure_setting(
            "dqn.jump_start",
            self.dqn.jump_start,
            "0 unless a demonstrator guides the episodes (`demo` or `--demo`, and not dqn.decoupled)",
            self.dqn.jump_start == 0 || (self.demo.is_some() && !self.dqn.decoupled),
        )?;
        crate::util::ensure_setting(
            "dqn.advantage_fit",
            self.dqn.advantage_fit,
            "0 unless a demonstrator (`demo` or `--demo`) and dqn.branch_advantage (it fits the advantage to the demonstrator)",
            self.dqn.advantage_fit == 0 || (self.demo.is_some() && self.dqn.branch_advantage && !self.dqn.decoupled),
        )?;
        self.dqn.validate()
    }
}

/// The jump start's guide horizon at agent step `step`: `jump_start` decisions shrinking
/// linearly to 0 at `jump_start_until` (or `total_steps`).
pub fn jump_start_at(cfg: &DqnTrainConfig, step: u64) -> u64 {
    let d = &cfg.dqn;
    let until = if d.jump_start_until > 0 {
        d.jump_start_until
    } else {
        cfg.total_steps
    };
    if step >= until {
        return 0;
    }
    (d.jump_start as f64 * (1.0 - step as f64 / until as f64)).ceil() as u64
}

fn is_zero_u64(x: &u64) -> bool {
    *x == 0
}
