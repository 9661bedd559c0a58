//! Run folders: an agent folder holds `config.toml`, `train.csv`, `checkpoint/` (weights,
//! replay, `state.json`, written as one unit) and, with validation, `validation.csv` and
//! `best/` (itself an agent folder); a run folder holds agent folders (`seed_<s>`).

use crate::util::recover_folder;
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};

/// The checkpoint folder of an agent folder.
pub fn ckpt_dir(dir: &Path) -> PathBuf {
    dir.join("checkpoint")
}

/// Finish any folder write a crash interrupted in an agent folder (its checkpoint and, with
/// `best`, its `best/`), so every reader sees whole folders ([`recover_folder`]).
pub fn recover_agent_folder(dir: &Path, best: bool) -> Result<()> {
    recover_folder(&ckpt_dir(dir))?;
    if best {
        recover_folder(&dir.join("best"))?;
    }
    Ok(())
}

/// The validation-kept weights of agent folder `dir` as an agent folder of their own
/// (`best/`, with its `config.toml` and checkpoint), for any command that takes an agent.
pub fn kept_agent(dir: &Path) -> Option<PathBuf> {
    let best = dir.join("best");
    let weights = best_weights(dir)?;
    (weights.starts_with(ckpt_dir(&best)) && best.join("config.toml").exists()).then_some(best)
}

/// The validation-kept weights of agent folder `dir`: `best/` is an agent folder of its own
/// (`best/checkpoint/model.safetensors`); DQN runs saved before that kept `best/model.safetensors`.
pub fn best_weights(dir: &Path) -> Option<PathBuf> {
    let best = dir.join("best");
    [ckpt_dir(&best).join("model.safetensors"), best.join("model.safetensors")]
        .into_iter()
        .find(|p| p.exists())
}

/// Agent folders under a run: the folder itself if it holds `config.toml`, else its children.
pub fn agent_dirs(run: &Path) -> Result<Vec<PathBuf>> {
    if run.join("config.toml").exists() {
        return Ok(vec![run.to_path_buf()]);
    }
    if !run.is_dir() {
        bail!("{}: no such run folder", run.display());
    }
    let mut v: Vec<PathBuf> = std::fs::read_dir(run)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("config.toml").exists())
        .collect();
    v.sort();
    if v.is_empty() {
        bail!("{}: holds no agent (no config.toml in it or its subfolders)", run.display());
    }
    Ok(v)
}

/// A resume of agent folder `dir` may extend its run (`total_steps` raised) but not end it
/// before its checkpoint's `step`: an error naming the config file otherwise.
pub fn ensure_total_covers_checkpoint(dir: &Path, total_steps: u64, step: u64) -> Result<()> {
    if total_steps < step {
        bail!(
            "{}: total_steps = {total_steps} is below the checkpoint's step {step} (a resume may extend a run, not undo it)",
            dir.join("config.toml").display()
        );
    }
    Ok(())
}

/// `path` with every `{seed}` replaced by `seed` (one source agent per seed).
pub fn seed_path(path: &Path, seed: u64) -> PathBuf {
    PathBuf::from(path.display().to_string().replace("{seed}", &seed.to_string()))
}

/// Whether agent folder `dir`'s `config.toml` has a top-level `[table]` (which learner wrote
/// it: `ppo`, `dqn`).
pub fn config_has_table(dir: &Path, table: &str) -> Result<bool> {
    let path = dir.join("config.toml");
    let text = crate::util::read_to_string(&path)?;
    let v: toml::Table = toml::from_str(&text).with_context(|| format!("{}: not TOML", path.display()))?;
    Ok(v.contains_key(table))
}

/// Read a config that a run saved (a run folder's `config.toml`, a pipeline's
/// `pipeline.toml`). Every `runner` table in it passes through
/// [`crate::env::runner::fill_legacy_physics`] first, so a run saved before a physics setting
/// existed keeps evaluating and resuming on the physics it ran on.
pub fn load_saved_config<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    fn fill(table: &mut toml::Table) {
        for (key, value) in table.iter_mut() {
            if let toml::Value::Table(t) = value {
                if key == "runner" {
                    crate::env::runner::fill_legacy_physics(t);
                } else {
                    fill(t);
                }
            }
        }
    }
    let text = crate::util::read_to_string(path)?;
    let mut table: toml::Table = toml::from_str(&text).with_context(|| format!("{}: invalid config", path.display()))?;
    fill(&mut table);
    toml::Value::Table(table)
        .try_into()
        .with_context(|| format!("{}: invalid config", path.display()))
}
