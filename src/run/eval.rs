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
    /// Episodes ended by a fall before the time limit.
    pub falls: usize,
    /// Env steps per second during evaluation.
    pub steps_per_s: f64,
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

/// What an evaluation changes in the env an agent was trained on (`eval --reset-noise`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EvalEnv {
    /// Start-state noise in place of the agent's own `runner.reset_noise_scale`: the
    /// perturbed-start evaluation, which shows whether a difficulty-0 gait survives more than
    /// the one deterministic trajectory.
    pub reset_noise_scale: Option<f64>,
}

impl EvalEnv {
    /// The agent's runner settings with this evaluation's changes.
    pub fn apply(&self, runner: &RunnerConfig) -> Result<RunnerConfig> {
        let mut r = runner.clone();
        if let Some(x) = self.reset_noise_scale {
            r.reset_noise_scale = x;
        }
        r.check()?;
        Ok(r)
    }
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
    Ok(EvalStats {
        episodes,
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
    let mut text = if path.exists() {
        read_to_string(&path)?
    } else if unperturbed.is_some() {
        "step,mean_return,mean_distance,falls,episodes,unperturbed_distance,unperturbed_falls\n".to_string()
    } else {
        "step,mean_return,mean_distance,falls,episodes\n".to_string()
    };
    // A resumed run validates again at the steps after its checkpoint: keep one row per step.
    let keep: Vec<&str> = text
        .lines()
        .filter(|l| l.split(',').next().and_then(|s| s.parse::<u64>().ok()).is_none_or(|s| s < step))
        .collect();
    text = keep.join("\n") + "\n";
    let distance = |e: &EvalStats| e.mean_distance.map(|d| format!("{d:.4}")).unwrap_or_default();
    text += &format!("{step},{:.6},{},{},{}", v.mean_return, distance(v), v.falls, v.episodes);
    if let Some(u) = unperturbed {
        text += &format!(",{},{}", distance(u), u.falls);
    }
    text += "\n";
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
