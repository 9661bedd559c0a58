//! The shipped presets (`presets/*.toml`), compiled into the library so that an installed
//! binary finds them from any folder. `MUSCLEPAT_PRESETS=DIR` reads `DIR/<name>.toml` instead
//! (a user's own presets, or edited copies).
use crate::ddpg::TrainConfig;
use crate::dqn::DqnTrainConfig;
use anyhow::{Context, Result, bail};
use std::path::PathBuf;

/// Name and TOML text of every shipped preset.
pub const SHIPPED: [(&str, &str); 20] = [
    ("pendulum", include_str!("../presets/pendulum.toml")),
    ("quick", include_str!("../presets/quick.toml")),
    ("quick-binary", include_str!("../presets/quick-binary.toml")),
    ("paper", include_str!("../presets/paper.toml")),
    ("sprint", include_str!("../presets/sprint.toml")),
    ("dqn-cartpole", include_str!("../presets/dqn-cartpole.toml")),
    ("dqn-quick", include_str!("../presets/dqn-quick.toml")),
    ("dqn-paper", include_str!("../presets/dqn-paper.toml")),
    ("dqn-quick-20ms", include_str!("../presets/dqn-quick-20ms.toml")),
    ("dqn-paper-20ms", include_str!("../presets/dqn-paper-20ms.toml")),
    ("dqn-scratch", include_str!("../presets/dqn-scratch.toml")),
    ("dqn-scratch-paper", include_str!("../presets/dqn-scratch-paper.toml")),
    ("dqn-decqn", include_str!("../presets/dqn-decqn.toml")),
    ("ppo-cartpole", include_str!("../presets/ppo-cartpole.toml")),
    ("ppo-pendulum", include_str!("../presets/ppo-pendulum.toml")),
    ("ppo-runner", include_str!("../presets/ppo-runner.toml")),
    ("ppo-race", include_str!("../presets/ppo-race.toml")),
    ("ppo-sprint", include_str!("../presets/ppo-sprint.toml")),
    ("pipeline-quick", include_str!("../presets/pipeline-quick.toml")),
    ("pipeline-paper", include_str!("../presets/pipeline-paper.toml")),
];

/// The preset's TOML text and where it came from (for error messages).
pub fn text(name: &str) -> Result<(String, String)> {
    // An empty value is unset, as shells leave it after `MUSCLEPAT_PRESETS= cmd`.
    if let Some(dir) = std::env::var_os("MUSCLEPAT_PRESETS").filter(|d| !d.is_empty()) {
        let path = PathBuf::from(dir).join(format!("{name}.toml"));
        let text = crate::util::read_to_string(&path).with_context(|| format!("preset {name:?} (MUSCLEPAT_PRESETS)"))?;
        return Ok((text, path.display().to_string()));
    }
    match SHIPPED.iter().find(|(n, _)| *n == name) {
        Some((_, t)) => Ok((t.to_string(), format!("shipped preset {name}"))),
        None => {
            let names: Vec<&str> = SHIPPED.iter().map(|(n, _)| *n).collect();
            bail!("unknown preset {name:?} (shipped: {})", names.join(", "))
        }
    }
}

/// A DDPG training preset.
pub fn train(name: &str) -> Result<TrainConfig> {
    let (text, source) = text(name)?;
    toml::from_str(&text).with_context(|| format!("{source}: invalid training config"))
}

/// A PPO preset.
pub fn ppo(name: &str) -> Result<crate::ppo::PpoTrainConfig> {
    let (text, source) = text(name)?;
    toml::from_str(&text).with_context(|| format!("{source}: invalid PPO config"))
}

/// A DQN preset.
pub fn dqn(name: &str) -> Result<DqnTrainConfig> {
    let (text, source) = text(name)?;
    toml::from_str(&text).with_context(|| format!("{source}: invalid DQN config"))
}
