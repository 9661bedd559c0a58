//! The DQN stage: agents that act only with library patterns, chosen by a critic
//! `argmax_p Q(s, p)`.
//!
//! * [`agent`]: online/target critics, Double-DQN target, Huber loss, n-step returns.
//! * `config.rs`: the configs ([`DqnConfig`], [`DqnTrainConfig`]); `evaluate.rs`: evaluating a
//!   trained agent ([`evaluate_in`], [`evaluate_ensemble`]); this file: building an agent over
//!   its action set and loading one.
//! * [`mod@train`]: how DQN acts, stores n-step returns and learns inside the shared
//!   off-policy loop ([`crate::run::offpolicy`]), the one DDPG runs in too.
//! * [`decqn`]: DecQN, decoupled per-muscle Q-values over every pattern or a (growing) library (`dqn.decoupled`).
//! * ACE, inference-time selection among actors' proposals and library patterns, is
//!   [`crate::ace`]; `Q(s, p)` over a whole action set is [`crate::actions`].
//!
//! Critic-guided exploration of a DDPG agent (scenario A) is [`crate::explore`].

pub mod agent;
mod config;
pub mod decqn;
pub mod demo;
mod evaluate;
mod shared;
pub mod train;
pub mod trained;

pub use agent::DqnAgent;
pub use config::{CSV_HEADER, DqnConfig, DqnTrainConfig, EXPLORE_HOLD_MAX, is_decoupled, jump_start_at};
pub use demo::Demonstrator;
pub use evaluate::{evaluate, evaluate_best, evaluate_best_in, evaluate_in};
pub use train::{train, train_many, train_until};

use crate::actions::{ActionSet, library_actions};
use crate::env::wrappers::ActionRepeat;
use crate::env::{ActionSpace, Env, make};
use crate::harvest::PatternLibrary;
use crate::run::agent::TrainedAgent;
use crate::run::{ckpt_dir, recover_agent_folder};
use crate::util::rng;
use anyhow::{Context, Result, bail};
use serde::Serialize;
use std::path::Path;

/// The action set of a config for an env: a library's patterns for a continuous env (their
/// width must equal the env's action size), the env's own actions (one-hot) for a discrete one.
pub fn action_set(cfg: &DqnTrainConfig, env: &dyn Env) -> Result<ActionSet> {
    match (env.action_space(), &cfg.library) {
        (ActionSpace::Discrete(n), None) => Ok(ActionSet::one_hot(n)),
        (ActionSpace::Discrete(_), Some(l)) => bail!("{}: env {} has discrete actions of its own; drop the library", l.display(), cfg.env),
        (ActionSpace::Box { low, .. }, Some(l)) => {
            let lib = PatternLibrary::load(l)?;
            library_actions(&lib, low.len(), cfg.top, cfg.expansion).with_context(|| format!("{}", l.display()))
        }
        (ActionSpace::Box { .. }, None) => bail!("env {} has continuous actions: DQN needs a pattern library (--library)", cfg.env),
    }
}

/// Summary of a DQN run.
#[derive(Debug, Clone, Serialize)]
pub struct DqnSummary {
    /// Agent steps done.
    pub steps: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Mean return of the last 10 training episodes.
    pub recent_return: f64,
    /// Agent steps per second over this invocation.
    pub sps: f64,
    /// Actions in the set.
    pub actions: usize,
}

/// The env of a DQN config, with its action repeat.
pub fn build_env(cfg: &DqnTrainConfig) -> Result<ActionRepeat> {
    Ok(ActionRepeat::new(make(&cfg.env, &cfg.runner)?, cfg.dqn.action_repeat))
}

/// Build the agent and env of a config (fresh weights; [`init_critic`] starts it from another
/// agent's critic).
pub fn agent_for(cfg: &DqnTrainConfig) -> Result<(DqnAgent, ActionRepeat, ActionSet)> {
    let env = build_env(cfg)?;
    let set = action_set(cfg, &env)?;
    let mut init = rng(cfg.seed, 0);
    let agent = DqnAgent::new(env.observation_size(), &set.critic_inputs, &cfg.dqn, &mut init)?;
    Ok((agent, env, set))
}

/// Start `agent` from the critic of `source` (`init_critic`, opened through the door: any
/// agent with a `Q(s, a)` network, a DDPG agent say): its physics and network shape must be
/// the DQN's, else the error names its file. With `dqn.branch_advantage` the per-muscle
/// advantage starts from its actor (`actor.*` of its `model.safetensors`).
pub fn init_critic(agent: &mut DqnAgent, source: &dyn TrainedAgent, cfg: &DqnTrainConfig) -> Result<()> {
    let dir = source.folder();
    let file = dir.join("config.toml");
    if cfg.env == "runner" {
        cfg.runner.check_same_physics(&source.env().runner, &file)?;
    }
    let net = source
        .require_critic("init_critic")?
        .network()
        .with_context(|| format!("init_critic {}: its critic is no Q(s, a) network", dir.display()))?;
    let c = net.config();
    if c.hidden != cfg.dqn.hidden || c.layer_norm != cfg.dqn.layer_norm || c.activation != cfg.dqn.activation {
        bail!(
            "{}: its critic is {:?} ({:?}, layer_norm {}), the DQN's {:?} ({:?}, layer_norm {})",
            dir.display(),
            c.hidden,
            c.activation,
            c.layer_norm,
            cfg.dqn.hidden,
            cfg.dqn.activation,
            cfg.dqn.layer_norm
        );
    }
    agent.init_critic_from(net)?;
    if cfg.dqn.branch_advantage {
        let ddpg = crate::ddpg::TrainConfig::load_saved(&file)?;
        if ddpg.ddpg.actor_hidden != cfg.dqn.hidden {
            bail!(
                "{}: its actor is {:?}, the DQN's advantage network {:?}",
                dir.display(),
                ddpg.ddpg.actor_hidden,
                cfg.dqn.hidden
            );
        }
        agent.init_branch_from_actor(&ckpt_dir(dir).join("model.safetensors"), cfg.dqn.branch_scale)?;
    }
    Ok(())
}

/// Load a trained DQN agent from its folder.
pub fn load_agent(dir: &Path) -> Result<(DqnAgent, DqnTrainConfig, ActionSet)> {
    let cfg = DqnTrainConfig::load_saved(&dir.join("config.toml"))?;
    if cfg.dqn.decoupled {
        bail!(
            "{}: a DecQN agent (dqn.decoupled) has no action set; use dqn::decqn::load_agent",
            dir.display()
        );
    }
    let (mut agent, _, set) = agent_for(&cfg)?;
    recover_agent_folder(dir, false)?;
    agent.load(&ckpt_dir(dir).join("model.safetensors"), false)?;
    Ok((agent, cfg, set))
}
