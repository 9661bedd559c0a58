//! Evaluation and validation: deterministic episodes of a policy on seeds disjoint from
//! training, and the validation log with the `best/` weights it keeps.

use crate::env::{Env, RunnerConfig};
use crate::util::{read_to_string, write_atomic, write_folder_atomic};
use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

/// Evaluation of a deterministic policy on fresh seeds.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct EvalStats {
    /// Episodes run.
    pub episodes: usize,
    /// Mean return.
    pub mean_return: f64,
    /// Standard deviation of the return.
    pub std_return: f64,
    /// Best return.
    pub max_return: f64,
    /// Mean distance (locomotion envs).
    pub mean_distance: Option<f64>,
    /// Best distance.
    pub max_distance: Option<f64>,
    /// Interquartile mean of the distance (rliable's IQM: the mean of the middle half).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub iqm_distance: Option<f64>,
    /// 95% percentile bootstrap interval of the mean distance, `[low, high]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ci95_distance: Option<[f64; 2]>,
    /// Interquartile mean of the return.
    #[serde(default)]
    pub iqm_return: f64,
    /// 95% percentile bootstrap interval of the mean return.
    #[serde(default)]
    pub ci95_return: [f64; 2],
    /// Episodes ended by a fall before the time limit.
    pub falls: usize,
    /// Env steps per second during evaluation.
    pub steps_per_s: f64,
    /// Each episode's distance (or, without one, its return), in episode order: what a
    /// comparison of two agents resamples (`eval --against`).
    #[serde(default)]
    pub episode_scores: Vec<f64>,
    /// Fraction of the policy's action entries within 0.05 of their bounds (DDPG actors; the
    /// paper's observation that trained outputs become 0 or 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub saturation: Option<f64>,
}

/// Episodes of an evaluation unless asked otherwise (`eval`, `ladder`, `ace`).
pub const EVAL_EPISODES: usize = 10;

/// Fresh evaluation seeds, disjoint from training episode seeds.
pub const EVAL_SEED_BASE: u64 = 1 << 40;

/// Validation seeds (model selection during training), disjoint from training, evaluation
/// and harvest seeds.
pub const VALIDATION_SEED_BASE: u64 = 1 << 39;

/// What an evaluation changes in the env an agent was trained on (`eval --reset-noise`,
/// `--difficulty`, `--set runner.KEY=VALUE`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EvalEnv {
    /// A 2017 round's conditions (difficulty 2, its obstacles), applied first.
    pub conditions: Option<crate::env::Conditions>,
    /// Start-state noise in place of the agent's own `runner.reset_noise_scale`: the
    /// perturbed-start evaluation, which shows whether a difficulty-0 gait survives more than
    /// the one deterministic trajectory.
    pub reset_noise_scale: Option<f64>,
    /// The runner's difficulty in place of the agent's own.
    pub difficulty: Option<u32>,
    /// Runner settings as `runner.KEY=VALUE` overrides (e.g. `runner.max_obstacles=10`, 2017
    /// round 2's course), applied last.
    pub sets: Vec<String>,
    /// Decide every this many env steps in place of the agent's own `action_repeat` (e.g.
    /// 2: every 20 ms instead of 40). Range: >= 1.
    pub action_repeat: Option<usize>,
}

impl EvalEnv {
    /// The action repeat to evaluate at: this evaluation's, else the agent's `own`.
    pub fn repeat(&self, own: usize) -> Result<usize> {
        crate::util::repeat_or("evaluation action_repeat", self.action_repeat, own)
    }

    /// Perturbed starts of scale `x` only.
    pub fn reset_noise(x: Option<f64>) -> Self {
        Self {
            reset_noise_scale: x,
            ..Default::default()
        }
    }

    /// The agent's runner settings with this evaluation's changes; an override outside
    /// `runner.` or unknown to it is an error naming it.
    pub fn apply(&self, runner: &RunnerConfig) -> Result<RunnerConfig> {
        let mut r = match self.conditions {
            Some(c) => c.apply(runner),
            None => runner.clone(),
        };
        if let Some(x) = self.reset_noise_scale {
            r.reset_noise_scale = x;
        }
        if let Some(d) = self.difficulty {
            r.difficulty = d;
        }
        if let Some(s) = self.sets.iter().find(|s| !s.starts_with("runner.")) {
            bail!("evaluation override {s:?}: only runner.KEY=VALUE settings change an evaluation's env");
        }
        if !self.sets.is_empty() {
            // Applied under a `runner` table, so that an error names the key as given.
            #[derive(serde::Serialize, serde::Deserialize)]
            #[serde(deny_unknown_fields)]
            struct Runner {
                runner: RunnerConfig,
            }
            r = crate::util::apply_overrides(&Runner { runner: r }, &self.sets)?.runner;
        }
        r.check()?;
        Ok(r)
    }

    /// What this evaluation changed, for its JSON record (empty when nothing).
    pub fn record(&self) -> serde_json::Map<String, serde_json::Value> {
        let mut m = serde_json::Map::new();
        if let Some(c) = self.conditions {
            m.insert("conditions".into(), c.name().into());
        }
        if let Some(x) = self.reset_noise_scale {
            m.insert("reset_noise_scale".into(), x.into());
        }
        if let Some(d) = self.difficulty {
            m.insert("difficulty".into(), d.into());
        }
        if !self.sets.is_empty() {
            m.insert("sets".into(), self.sets.clone().into());
        }
        if let Some(n) = self.action_repeat {
            m.insert("action_repeat".into(), n.into());
        }
        m
    }
}

/// The checks every learner's run schedule shares: step counts of at least 1, validation
/// with at least one episode when it is on, a perturbed-start scale >= 0, and unperturbed
/// validation episodes only beside perturbed ones.
pub fn check_schedule(
    total_steps: u64,
    checkpoint_every: u64,
    eval_every: u64,
    eval_episodes: usize,
    eval_reset_noise_scale: Option<f64>,
    eval_unperturbed_episodes: usize,
) -> Result<()> {
    use crate::util::{ensure_at_least, ensure_min, ensure_setting};
    ensure_min("total_steps", total_steps, 1)?;
    ensure_min("checkpoint_every", checkpoint_every, 1)?;
    ensure_setting(
        "eval_episodes",
        eval_episodes,
        &format!("at least 1 with eval_every = {eval_every}"),
        eval_every == 0 || eval_episodes >= 1,
    )?;
    if let Some(x) = eval_reset_noise_scale {
        ensure_at_least("eval_reset_noise_scale", x, 0.0)?;
    }
    if eval_unperturbed_episodes > 0 && eval_reset_noise_scale.is_none() {
        bail!("eval_unperturbed_episodes = {eval_unperturbed_episodes} needs eval_reset_noise_scale");
    }
    Ok(())
}

/// Run `episodes` deterministic episodes of `policy` on `env` (evaluation seeds).
pub fn evaluate_policy(env: &mut dyn Env, episodes: usize, policy: impl FnMut(&[f32]) -> Result<Vec<f32>>) -> Result<EvalStats> {
    evaluate_policy_from(env, episodes, EVAL_SEED_BASE, policy)
}

/// [`evaluate_policy`] on seeds `seed_base + episode`.
pub fn evaluate_policy_from(
    env: &mut dyn Env,
    episodes: usize,
    seed_base: u64,
    mut policy: impl FnMut(&[f32]) -> Result<Vec<f32>>,
) -> Result<EvalStats> {
    if episodes == 0 {
        bail!("evaluation needs at least one episode");
    }
    let (mut rets, mut dists, mut falls, mut steps) = (Vec::new(), Vec::new(), 0, 0u64);
    let t0 = Instant::now();
    for e in 0..episodes {
        let mut obs = env.reset(Some(seed_base + e as u64));
        let mut ret = 0.0;
        loop {
            let a = policy(&obs)?;
            let s = env.step(&a)?;
            ret += s.reward;
            steps += 1;
            obs = s.observation;
            if s.terminated || s.truncated {
                falls += usize::from(s.info.fell);
                if let Some(d) = s.info.distance {
                    dists.push(d);
                }
                break;
            }
        }
        rets.push(ret);
    }
    let n = rets.len() as f64;
    let mean = rets.iter().sum::<f64>() / n;
    let std = (rets.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
    let (md, xd) = if dists.is_empty() {
        (None, None)
    } else {
        (
            Some(dists.iter().sum::<f64>() / dists.len() as f64),
            Some(dists.iter().cloned().fold(f64::MIN, f64::max)),
        )
    };
    use super::stats::{bootstrap_ci, iqm};
    Ok(EvalStats {
        episodes,
        iqm_distance: iqm(&dists),
        ci95_distance: bootstrap_ci(&dists, super::stats::mean),
        iqm_return: iqm(&rets).expect("at least one episode"),
        ci95_return: bootstrap_ci(&rets, super::stats::mean).expect("at least one episode"),
        episode_scores: if dists.is_empty() { rets.clone() } else { dists.clone() },
        mean_return: mean,
        std_return: std,
        max_return: rets.iter().cloned().fold(f64::MIN, f64::max),
        mean_distance: md,
        max_distance: xd,
        falls,
        steps_per_s: steps as f64 / t0.elapsed().as_secs_f64().max(1e-9),
        saturation: None,
    })
}

/// The score validation ranks weights by: the mean distance where the env reports one, else
/// the mean return.
pub fn validation_score(v: &EvalStats) -> f64 {
    v.mean_distance.unwrap_or(v.mean_return)
}

/// The `validation.csv` header and row of one validation round at agent step `step`.
pub fn validation_row(step: u64, v: &EvalStats, unperturbed: Option<&EvalStats>) -> (&'static str, String) {
    let distance = |e: &EvalStats| e.mean_distance.map(|d| format!("{d:.4}")).unwrap_or_default();
    let mut row = format!("{step},{:.6},{},{},{}", v.mean_return, distance(v), v.falls, v.episodes);
    if let Some(u) = unperturbed {
        row += &format!(",{},{}", distance(u), u.falls);
        (
            "step,mean_return,mean_distance,falls,episodes,unperturbed_distance,unperturbed_falls",
            row,
        )
    } else {
        ("step,mean_return,mean_distance,falls,episodes", row)
    }
}

/// Log one validation to `dir/validation.csv` (`step,mean_return,mean_distance,falls,episodes`,
/// then `unperturbed_distance,unperturbed_falls` when `unperturbed` is given) and, when it beats
/// the best score so far, update `best`, save the weights with `save(dir/best)` and then
/// `best/score.json`. The score is [`validation_score`] of `v`, or with `unperturbed` (the same
/// policy from the training env's own starts) the lower of the two; it is returned.
pub fn record_validation(
    dir: &Path,
    step: u64,
    v: &EvalStats,
    unperturbed: Option<&EvalStats>,
    best: &mut Option<f64>,
    save: impl FnOnce(&Path) -> Result<()>,
) -> Result<f64> {
    let path = dir.join("validation.csv");
    let (header, row) = validation_row(step, v, unperturbed);
    let mut text = if path.exists() {
        read_to_string(&path)?
    } else {
        format!("{header}\n")
    };
    // A resumed run validates again at the steps after its checkpoint: keep one row per step.
    let keep: Vec<&str> = text
        .lines()
        .filter(|l| l.split(',').next().and_then(|s| s.parse::<u64>().ok()).is_none_or(|s| s < step))
        .collect();
    text = keep.join("\n") + "\n" + &row + "\n";
    write_atomic(&path, text.as_bytes())?;
    let score = match unperturbed {
        Some(u) => validation_score(v).min(validation_score(u)),
        None => validation_score(v),
    };
    if best.is_some_and(|b| score <= b) {
        return Ok(score);
    }
    *best = Some(score);
    let episodes = v.episodes + unperturbed.map_or(0, |u| u.episodes);
    write_folder_atomic(&dir.join("best"), |tmp| {
        save(tmp)?;
        write_atomic(
            &tmp.join("score.json"),
            serde_json::json!({"step": step, "score": score, "episodes": episodes})
                .to_string()
                .as_bytes(),
        )
    })?;
    Ok(score)
}
