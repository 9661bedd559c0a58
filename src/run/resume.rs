//! The resume core both training loops share (the off-policy loop and PPO's): whether a
//! folder resumes, which config fields a resume may change, the logs cut back to the
//! checkpoint, and the TensorBoard file rebuilt or removed.

use super::folder::{ckpt_dir, recover_agent_folder};
use super::tensorboard::{EVENT_FILE, EventLog};
use crate::util::{read_to_string, write_atomic};
use anyhow::{Context, Result, bail};
use serde::Serialize;
use std::path::Path;

/// Config fields a resume may change: those that do not change what a run computes (what it
/// logs, the threads an update uses), and `total_steps`, which extends (or ends sooner) a run
/// from its checkpoint on; a top-level name or a `table.name` path.
pub const FREE_FIELDS: [&str; 4] = ["tensorboard", "total_steps", "dqn.update_threads", "ppo.threads"];

/// Whether `dir` holds a checkpoint to resume from (finishing an interrupted folder write first).
pub fn resumable(dir: &Path, resume: bool) -> Result<bool> {
    recover_agent_folder(dir, true)?;
    Ok(resume && ckpt_dir(dir).join("state.json").exists())
}

/// A resumed run's config against the one its folder saved: the same but for
/// [`FREE_FIELDS`], else an error naming the file; a changed free field is written to
/// `config.toml`, so the folder says what the run now does.
pub fn check_config<C: Serialize + PartialEq>(dir: &Path, saved: &C, now: &C) -> Result<()> {
    if saved == now {
        return Ok(());
    }
    if !differs_only_in_free_fields(saved, now)? {
        bail!(
            "{}: config differs from the run being resumed (use the saved config, or a new --out)",
            dir.join("config.toml").display()
        );
    }
    write_atomic(&dir.join("config.toml"), toml::to_string_pretty(now)?.as_bytes())
}

/// Whether two configs are the same but for [`FREE_FIELDS`].
fn differs_only_in_free_fields<C: Serialize>(a: &C, b: &C) -> Result<bool> {
    let strip = |c: &C| -> Result<toml::Value> {
        let mut v = toml::Value::try_from(c)?;
        for f in FREE_FIELDS {
            let (table, name) = f.split_once('.').map_or((None, f), |(t, n)| (Some(t), n));
            let t = match table {
                Some(t) => v.get_mut(t).and_then(toml::Value::as_table_mut),
                None => v.as_table_mut(),
            };
            if let Some(t) = t {
                t.remove(name);
            }
        }
        Ok(v)
    };
    Ok(strip(a)? == strip(b)?)
}

/// Cut a CSV log back to its header and first `rows` rows (rows written after the checkpoint
/// will be written again); the kept text.
pub fn trim_log(path: &Path, rows: u64) -> Result<String> {
    let text = read_to_string(path)?;
    let kept = text.lines().take(1 + rows as usize).collect::<Vec<_>>().join("\n") + "\n";
    write_atomic(path, kept.as_bytes())?;
    Ok(kept)
}

/// The run's TensorBoard log: rebuilt from `train_csv` (the kept `train.csv` text) at `step`,
/// or, off, none, and no earlier run's file left beside its `train.csv`.
pub fn event_log(dir: &Path, on: bool, train_csv: &str, step: u64) -> Result<EventLog> {
    if on {
        return EventLog::create(dir, train_csv, step);
    }
    let stale = dir.join(EVENT_FILE);
    if stale.exists() {
        std::fs::remove_file(&stale).with_context(|| format!("removing {}", stale.display()))?;
    }
    Ok(EventLog::off())
}

#[cfg(test)]
mod tests {
    use super::differs_only_in_free_fields;

    #[derive(serde::Serialize)]
    struct Inner {
        lr: f64,
        update_threads: usize,
    }

    #[derive(serde::Serialize)]
    struct Config {
        tensorboard: bool,
        seed: u64,
        dqn: Inner,
    }

    fn config(tensorboard: bool, seed: u64, lr: f64, update_threads: usize) -> Config {
        Config {
            tensorboard,
            seed,
            dqn: Inner { lr, update_threads },
        }
    }

    #[test]
    fn a_resume_may_change_the_logging_and_the_threads_only() {
        let saved = config(true, 0, 1e-3, 0);
        assert!(differs_only_in_free_fields(&saved, &config(false, 0, 1e-3, 1)).unwrap());
        assert!(!differs_only_in_free_fields(&saved, &config(true, 1, 1e-3, 0)).unwrap());
        assert!(!differs_only_in_free_fields(&saved, &config(true, 0, 3e-4, 2)).unwrap());
    }
}
