//! The one door for every trained agent: [`open_agent`] opens any agent folder (DDPG, DQN,
//! DecQN, PPO, SAC; final or validation-kept weights) as a [`TrainedAgent`], recognising its
//! learner by its `config.toml`'s `learner` key (a folder saved before the key is recognised
//! by its tables, so every shipped agent opens unchanged). Every consumer (`eval`, `harvest`,
//! `ladder`, `ace`, the figures, a DQN's demonstrator, Python) comes in here; a stage below
//! this module is handed [`DOOR`].
//!
//! ```
//! use musclepat::agent::open_agent;
//!
//! let agent = open_agent("agents/quick/seed_4".as_ref(), false)?;
//! assert_eq!(agent.learner(), "ddpg");
//! let mut env = agent.env().build()?;
//! let obs = musclepat::env::Env::reset(&mut env, Some(0));
//! assert_eq!(agent.act(&obs)?.len(), 18);
//! assert!(agent.critic().is_some() && agent.sampler().is_none());
//! # Ok::<(), anyhow::Error>(())
//! ```

pub use crate::run::agent::{AgentEnv, Critic, Decision, Door, Open, Sampler, TrainedAgent};

use anyhow::{Context, Result, bail};
use std::path::Path;

pub mod learners;

use learners::LEARNERS;

/// The door as a value, for the stages below it (the harvester, a DQN's demonstrator).
pub const DOOR: Door = open_agent_with;

/// Open the agent in `dir`: its final weights, or with `best` the validation-kept ones.
pub fn open_agent(dir: &Path, best: bool) -> Result<Box<dyn TrainedAgent>> {
    open_agent_with(dir, &Open::weights(best))
}

/// [`open_agent`] with every opening option (DDPG's target actor).
pub fn open_agent_with(dir: &Path, how: &Open) -> Result<Box<dyn TrainedAgent>> {
    let learner = learner_of(dir)?;
    let Some((_, open)) = LEARNERS.iter().find(|(name, _)| *name == learner) else {
        let known: Vec<&str> = LEARNERS.iter().map(|(n, _)| *n).collect();
        bail!(
            "{}: learner = {learner:?}: must be one of {}",
            dir.join("config.toml").display(),
            known.join(", ")
        );
    };
    open(dir, how)
}

/// The learners the door knows, by their `learner` key.
pub fn learners() -> Vec<&'static str> {
    LEARNERS.iter().map(|(n, _)| *n).collect()
}

/// The learner of an agent folder: its `config.toml`'s `learner` key, as
/// [`learner_of_config`] reads it.
pub fn learner_of(dir: &Path) -> Result<String> {
    let path = dir.join("config.toml");
    if !path.exists() {
        bail!("{}: not an agent folder (no config.toml)", dir.display());
    }
    learner_of_config(&crate::util::read_to_string(&path)?, &path.display().to_string())
}

/// The learner a config's TOML text trains (a folder's or a preset's): its `learner` key; a
/// config saved before the key existed by the learner's table it holds (`[ppo]`, `[dqn]`
/// ...), else DDPG. `source` names it in an error.
pub fn learner_of_config(text: &str, source: &str) -> Result<String> {
    let table: toml::Table = toml::from_str(text).with_context(|| format!("{source}: not TOML"))?;
    if let Some(v) = table.get("learner") {
        let Some(name) = v.as_str() else {
            bail!("{source}: learner = {v} is not a string");
        };
        return Ok(name.to_string());
    }
    let by_table = LEARNERS.iter().map(|(n, _)| *n).find(|n| *n != "ddpg" && table.contains_key(*n));
    Ok(by_table.unwrap_or("ddpg").to_string())
}
