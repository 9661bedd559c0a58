//! The off-policy training loop, written once (as Stable-Baselines3 writes its
//! `OffPolicyAlgorithm`): the run folder and its resume, the episode loop, `train.csv`,
//! progress, validation with `best/`, and checkpoints. A [`Learner`] (DDPG, DQN) supplies what
//! differs: how it acts, what it stores, how it learns, what it saves.

use super::{
    Attempt, RestartConfig, StallConfig, VALIDATION_SEED_BASE, Verdict, ckpt_dir, episode_seed, evaluate_policy_from, progress_bar,
    progress_visible, record_validation, validation_row,
};
use crate::env::{Env, Step};
use crate::util::{Rng, read_to_string, rng, write_atomic, write_folder_atomic};
use anyhow::{Context, Result, bail};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;
use std::time::Instant;

/// `train.csv` columns every learner writes first; its own follow ([`Learner::COLUMNS`]).
/// `return` is the env's true reward, whatever the learner learns from.
pub const CSV_COLUMNS: &str = "step,episode,return,length,terminated,truncated,distance,sps";

/// A CSV log (`train.csv`) without its wall-clock `sps` column, for comparing two runs that
/// must be the same (resume, reproducibility); text without that column comes back unchanged.
pub fn without_sps_column(text: &str) -> String {
    let mut lines = text.lines();
    let Some(header) = lines.next() else { return String::new() };
    let Some(col) = header.split(',').position(|h| h == "sps") else {
        return text.to_string();
    };
    std::iter::once(header)
        .chain(lines)
        .map(|l| {
            l.split(',')
                .enumerate()
                .filter(|(i, _)| *i != col)
                .map(|(_, f)| f)
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// What one off-policy learner does inside [`train`]. Each call receives the run's RNG, so
/// the draws happen in one stream, in the order the calls come.
pub trait Learner {
    /// The learner's part of `state.json` (beside the loop's counters and RNG).
    type State: Serialize + DeserializeOwned;
    /// Its `train.csv` columns after [`CSV_COLUMNS`] (comma first).
    const COLUMNS: &'static str;
    /// An episode starts (after the env's reset).
    fn begin_episode(&mut self, step: u64, rng: &mut Rng) -> Result<()>;
    /// The env action for `obs` at agent step `step` (exploration included).
    fn act(&mut self, obs: &[f32], step: u64, rng: &mut Rng) -> Result<Vec<f32>>;
    /// The env answered `s` to `action` taken in `obs`; `step` counts it; `done` ends the episode.
    fn observe(&mut self, obs: &[f32], action: &[f32], s: &Step, step: u64, done: bool) -> Result<()>;
    /// Learn after agent step `step`.
    fn learn(&mut self, step: u64, rng: &mut Rng) -> Result<()>;
    /// The deterministic policy that validation evaluates.
    fn policy(&mut self, obs: &[f32]) -> Result<Vec<f32>>;
    /// Its `train.csv` values of the episode that just ended (comma first).
    fn log_values(&self) -> String;
    /// The progress bar's message after the recent return.
    fn progress_message(&self) -> String;
    /// Extra fields of the log line printed every 20 episodes.
    fn log_line(&self) -> String {
        String::new()
    }
    /// Write the weights and the replay into checkpoint folder `tmp`.
    fn save_checkpoint(&self, tmp: &Path) -> Result<()>;
    /// Read them back from checkpoint folder `ck` (resume).
    fn load_checkpoint(&mut self, ck: &Path) -> Result<()>;
    /// Write the kept weights into `best` (validation beat the best score so far).
    fn save_best(&self, best: &Path) -> Result<()>;
    /// The learner's part of `state.json`, at a checkpoint.
    fn state(&self) -> Self::State;
    /// Take it back on resume.
    fn restore(&mut self, state: Self::State);
    /// Start over as attempt `attempt` at agent step `step` (see [`RestartConfig`]): fresh
    /// weights, an empty replay, exploration from the beginning.
    fn restart(&mut self, attempt: u64, _step: u64) -> Result<()> {
        bail!("restart.check_after is set, but this learner cannot start over (attempt {attempt})")
    }
}

/// A maker of fresh envs (validation's).
pub type MakeEnv<'a> = dyn Fn() -> Result<Box<dyn Env>> + 'a;

/// What the loop needs of a training config.
pub struct LoopConfig<'a, C: Serialize> {
    /// The whole config, saved as `config.toml` and compared on resume.
    pub config: &'a C,
    /// The saved config of the run being resumed.
    pub load_saved: &'a dyn Fn(&Path) -> Result<C>,
    /// Seed of the run's episodes and RNG.
    pub seed: u64,
    /// Agent steps in all.
    pub total_steps: u64,
    /// A checkpoint at the first episode end after every this many steps.
    pub checkpoint_every: u64,
    /// Validation every this many steps (0: off), with `eval_episodes` episodes.
    pub eval_every: u64,
    /// Validation episodes.
    pub eval_episodes: usize,
    /// A fresh env for validation.
    pub make_env: &'a MakeEnv<'a>,
    /// A second validation env and its episodes (None: off): the policy from the training
    /// env's own starts, whose score also bounds the weights' score (the lower one ranks them).
    pub unperturbed: Option<(&'a MakeEnv<'a>, usize)>,
    /// Stop at the first checkpoint at or after this step (a time slice of a longer run).
    pub stop_after: Option<u64>,
    /// Files a new run writes beside `config.toml` (name, bytes).
    pub files: Vec<(&'static str, Vec<u8>)>,
    /// When an attempt that has not learned starts over (off unless the config sets it).
    pub restart: RestartConfig,
    /// When a training episode that stands still ends (off unless the config sets it).
    pub stall: StallConfig,
    /// Write a TensorBoard event file beside `train.csv` ([`super::tensorboard`]).
    pub tensorboard: bool,
}

/// The [`LoopConfig`] of a training config with the usual fields (`seed`, `total_steps`,
/// `checkpoint_every`, `eval_every`, `eval_episodes`) and a `load_saved` of its type.
#[macro_export]
macro_rules! loop_config {
    ($cfg:expr, $ty:ty, $make_env:expr, $stop_after:expr, $files:expr) => {
        $crate::run::offpolicy::LoopConfig {
            config: $cfg,
            load_saved: &<$ty>::load_saved,
            seed: $cfg.seed,
            total_steps: $cfg.total_steps,
            checkpoint_every: $cfg.checkpoint_every,
            eval_every: $cfg.eval_every,
            eval_episodes: $cfg.eval_episodes,
            make_env: $make_env,
            unperturbed: None,
            stop_after: $stop_after,
            files: $files,
            restart: Default::default(),
            stall: Default::default(),
            tensorboard: $cfg.tensorboard,
        }
    };
}

/// Everything besides weights and replay that a bit-for-bit resume needs.
#[derive(Serialize, Deserialize)]
struct State<S> {
    step: u64,
    episode: u64,
    rng: Rng,
    csv_rows: u64,
    /// Validation rounds done and the best score so far.
    #[serde(default)]
    last_eval: u64,
    #[serde(default)]
    best_score: Option<f64>,
    /// The current attempt (restarts; absent while they are off).
    #[serde(default, skip_serializing_if = "Attempt::is_initial")]
    attempt: Attempt,
    #[serde(flatten)]
    learner: S,
}

/// How a training invocation ended.
#[derive(Debug, Clone, Copy)]
pub struct LoopSummary {
    /// Agent steps done.
    pub steps: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Mean return of the last 10 training episodes.
    pub recent_return: f64,
    /// Agent steps per second over this invocation.
    pub sps: f64,
}

/// The agent step of the checkpoint in agent folder `dir`.
pub fn checkpoint_step(dir: &Path) -> Result<u64> {
    #[derive(Deserialize)]
    struct Counter {
        step: u64,
    }
    let path = ckpt_dir(dir).join("state.json");
    let c: Counter =
        serde_json::from_str(&read_to_string(&path)?).with_context(|| format!("{}: invalid training state", path.display()))?;
    Ok(c.step)
}

/// Train `learner` on `env` into `dir`; with `resume`, continue bit-for-bit from its last
/// checkpoint.
pub fn train<L: Learner, C: Serialize + PartialEq>(
    learner: &mut L,
    env: &mut dyn Env,
    c: &LoopConfig<'_, C>,
    dir: &Path,
    resume: bool,
    progress: bool,
) -> Result<LoopSummary> {
    let csv_path = dir.join("train.csv");
    let ck = ckpt_dir(dir);
    let (mut step, mut episode, mut rng, mut csv_rows, mut last_eval, mut best_score) = (0, 0, rng(c.seed, 3), 0, 0, None);
    let mut attempt = Attempt::default();
    let header = format!("{CSV_COLUMNS}{}", L::COLUMNS);
    // `train.csv` as this invocation starts it: the rows up to the checkpoint, or the header.
    let log = if super::resumable(dir, resume)? {
        let saved = (c.load_saved)(&dir.join("config.toml"))?;
        super::resume::check_config(dir, &saved, c.config)?;
        learner.load_checkpoint(&ck)?;
        let text = read_to_string(&ck.join("state.json"))?;
        let st: State<L::State> =
            serde_json::from_str(&text).with_context(|| format!("{}: invalid training state", ck.join("state.json").display()))?;
        (step, episode, rng, csv_rows, last_eval, best_score) = (st.step, st.episode, st.rng, st.csv_rows, st.last_eval, st.best_score);
        crate::run::ensure_total_covers_checkpoint(dir, c.total_steps, step)?;
        attempt = st.attempt;
        learner.restore(st.learner);
        truncate_restarts(dir, attempt.index)?;
        super::resume::trim_log(&csv_path, csv_rows)?
    } else {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        write_atomic(&dir.join("config.toml"), toml::to_string_pretty(c.config)?.as_bytes())?;
        for (name, bytes) in &c.files {
            write_atomic(&dir.join(name), bytes)?;
        }
        let fresh = format!("{header}\n");
        write_atomic(&csv_path, fresh.as_bytes())?;
        truncate_restarts(dir, 0)?;
        fresh
    };
    let mut events = super::resume::event_log(dir, c.tensorboard, &log, step)?;
    let mut csv = std::fs::OpenOptions::new()
        .append(true)
        .open(&csv_path)
        .with_context(|| format!("opening {}", csv_path.display()))?;
    let bar = progress_bar(c.total_steps, step, progress);
    let t0 = Instant::now();
    let step0 = step;
    let mut last_ckpt = step;
    let schedule = super::Schedule {
        eval_every: c.eval_every,
        checkpoint_every: c.checkpoint_every,
    };
    let mut recent: Vec<f64> = Vec::new();

    while step < c.total_steps {
        let mut obs = env.reset(Some(episode_seed(c.seed, episode)));
        learner.begin_episode(step, &mut rng)?;
        let (mut ep_ret, mut ep_len, mut stall_mark) = (0.0f64, 0u64, 0.0f64);
        let s = loop {
            // 1. act; 2. step, and store (only true terminations stop the bootstrap); 3. learn.
            let action = learner.act(&obs, step, &mut rng)?;
            let mut s = env.step(&action)?;
            ep_ret += s.reward;
            ep_len += 1;
            step += 1;
            if !(s.terminated || s.truncated) && c.stall.stalls(ep_len, s.info.distance, &mut stall_mark) {
                s.terminated = true;
            }
            let done = s.terminated || s.truncated || step >= c.total_steps;
            learner.observe(&obs, &action, &s, step, done)?;
            obs = s.observation.clone();
            learner.learn(step, &mut rng)?;
            if done {
                break s;
            }
        };
        episode += 1;
        let sps = (step - step0) as f64 / t0.elapsed().as_secs_f64().max(1e-9);
        let row = format!(
            "{step},{episode},{ep_ret:.6},{ep_len},{},{},{},{sps:.1}{}",
            u8::from(s.terminated),
            u8::from(!s.terminated),
            s.info.distance.map(|d| format!("{d:.4}")).unwrap_or_default(),
            learner.log_values()
        );
        writeln!(csv, "{row}")?;
        events.train_row(&header, &row)?;
        csv_rows += 1;
        recent.push(ep_ret);
        if recent.len() > 10 {
            recent.remove(0);
        }
        let mean_recent = recent.iter().sum::<f64>() / recent.len() as f64;
        bar.set_position(step);
        bar.set_message(format!("return {mean_recent:.1} {}", learner.progress_message()));
        if !progress_visible(progress) && progress && episode.is_multiple_of(20) {
            eprintln!(
                "[{}] step {step} episode {episode} charts/episodic_return {mean_recent:.2}{} SPS {sps:.0}",
                dir.display(),
                learner.log_line()
            );
        }
        let mut verdict = Verdict::Wait;
        if schedule.validation_due(step, &mut last_eval) {
            let mut validate = |make: &MakeEnv, episodes: usize| {
                evaluate_policy_from(make()?.as_mut(), episodes.max(1), VALIDATION_SEED_BASE, |o| learner.policy(o))
            };
            let v = validate(c.make_env, c.eval_episodes)?;
            let u = c.unperturbed.map(|(make, episodes)| validate(make, episodes)).transpose()?;
            let score = record_validation(dir, step, &v, u.as_ref(), &mut best_score, |best| learner.save_best(best))?;
            let (eval_header, eval_row) = validation_row(step, &v, u.as_ref());
            events.eval_row(eval_header, &eval_row)?;
            verdict = c.restart.judge_validation(&mut attempt, step, score);
        }
        // Judged after validation, so that `best/` has seen the attempt's last weights.
        if verdict == Verdict::Wait {
            verdict = c.restart.judge(&mut attempt, step, s.info.distance.unwrap_or(ep_ret));
        }
        if let Verdict::Restart(mean) = verdict {
            record_restart(dir, step, attempt.index, mean)?;
            attempt = Attempt {
                index: attempt.index + 1,
                start: step,
                ..Attempt::default()
            };
            learner.restart(attempt.index, step)?;
            if progress {
                eprintln!("[{}] step {step}: restart, attempt {}", dir.display(), attempt.index);
            }
        }
        if schedule.checkpoint_due(step, last_ckpt, step >= c.total_steps) {
            csv.flush()?;
            let st = State {
                step,
                episode,
                rng: rng.clone(),
                csv_rows,
                last_eval,
                best_score,
                attempt,
                learner: learner.state(),
            };
            write_folder_atomic(&ck, |tmp| {
                learner.save_checkpoint(tmp)?;
                write_atomic(&tmp.join("state.json"), serde_json::to_string(&st)?.as_bytes())
            })?;
            last_ckpt = step;
            if c.stop_after.is_some_and(|s| step >= s) {
                break;
            }
        }
    }
    bar.finish_and_clear();
    Ok(LoopSummary {
        steps: step,
        episodes: episode,
        recent_return: if recent.is_empty() {
            f64::NAN
        } else {
            recent.iter().sum::<f64>() / recent.len() as f64
        },
        sps: (step - step0) as f64 / t0.elapsed().as_secs_f64().max(1e-9),
    })
}

/// Header of `restarts.csv`: one row per attempt that was given up: the step it ended at, its
/// index and the score it was judged on (its training episodes' mean, or its best validation).
pub const RESTARTS_HEADER: &str = "step,attempt,score";

fn record_restart(dir: &Path, step: u64, attempt: u64, mean: Option<f64>) -> Result<()> {
    let path = dir.join("restarts.csv");
    let mut text = if path.exists() {
        read_to_string(&path)?
    } else {
        format!("{RESTARTS_HEADER}\n")
    };
    let mean = mean.map(|m| format!("{m:.4}")).unwrap_or_default();
    text += &format!("{step},{attempt},{mean}\n");
    write_atomic(&path, text.as_bytes())
}

/// A resumed run keeps the restarts up to its checkpoint (`rows`); later ones happen again. A
/// new run in an old folder keeps none.
fn truncate_restarts(dir: &Path, rows: u64) -> Result<()> {
    let path = dir.join("restarts.csv");
    if !path.exists() {
        return Ok(());
    }
    if rows == 0 {
        return std::fs::remove_file(&path).with_context(|| format!("removing {}", path.display()));
    }
    let text = read_to_string(&path)?;
    let kept: Vec<&str> = text.lines().take(1 + rows as usize).collect();
    write_atomic(&path, (kept.join("\n") + "\n").as_bytes())
}

#[cfg(test)]
mod tests {
    use super::State;
    use crate::run::restart::Attempt;
    use rand::Rng as _;

    /// `state.json` gives back the very floats it was written with (the parameter-noise scale,
    /// the best validation score, a restart's running sum): a resume goes on from the same bits.
    /// serde_json's default parser rounds about one in five 17-digit decimals to a neighbour.
    #[test]
    fn the_training_state_keeps_every_float_bit_for_bit() {
        #[derive(serde::Serialize, serde::Deserialize)]
        struct Learner {
            std: f64,
        }
        let mut r = crate::util::rng(5, 0);
        for _ in 0..2000 {
            let v: f64 = r.random_range(0.05..0.2);
            let st = State {
                step: 1,
                episode: 1,
                rng: crate::util::rng(0, 3),
                csv_rows: 0,
                last_eval: 0,
                best_score: Some(v * 97.0),
                attempt: Attempt::default(),
                learner: Learner { std: v },
            };
            let back: State<Learner> = serde_json::from_str(&serde_json::to_string(&st).unwrap()).unwrap();
            assert_eq!(back.learner.std.to_bits(), v.to_bits(), "{v:?}");
            assert_eq!(back.best_score.map(f64::to_bits), st.best_score.map(f64::to_bits));
        }
    }
}
