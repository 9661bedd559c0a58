//! `musclepat eval`: any agent kind, deterministic policy, fresh seeds.

use super::*;
use musclepat::evaluate::{EvalOptions, evaluate};

#[derive(Args)]
pub(super) struct EvalArgs {
    /// One agent's folder, or a run folder holding several.
    #[arg(long = "run", value_name = "DIR", required_unless_present = "run_dir")]
    run: Option<PathBuf>,
    /// The folder given without `--run`.
    #[arg(id = "run_dir", value_name = "DIR", conflicts_with = "run", hide = true)]
    run_dir: Option<PathBuf>,
    /// Test episodes per agent.
    #[arg(long, default_value_t = musclepat::run::EVAL_EPISODES)]
    episodes: usize,
    /// One JSON object per line instead of a table.
    #[arg(long)]
    json: bool,
    /// The best weights validation kept (`best/`, runs trained with `eval_every > 0`) instead
    /// of the final ones.
    #[arg(long)]
    best: bool,
    /// DDPG: act with the Polyak-averaged target actor instead of the trained one.
    #[arg(long)]
    target_actor: bool,
    /// Perturbed starts: each episode's start pose gets U(-x, x) radians on the pelvis tilt
    /// and the six joint angles (`runner.reset_noise_scale`; Gymnasium's Walker2d uses
    /// 0.005). Without it, the agent's own setting (0 unless trained otherwise).
    #[arg(long)]
    reset_noise: Option<f64>,
    /// A 2017 round's conditions in place of the agent's own: `round2` (difficulty 2, 10
    /// obstacles: the final's), `round1` (3); recorded in the JSON.
    #[arg(long, value_enum, conflicts_with = "difficulty")]
    conditions: Option<musclepat::env::Conditions>,
    /// Runner difficulty in place of the agent's own (0: flat; 1: obstacles; 2: obstacles and
    /// per-episode psoas strengths).
    #[arg(long)]
    difficulty: Option<u32>,
    /// Change a runner setting for the evaluation, `runner.KEY=VALUE` (repeatable; e.g.
    /// `runner.max_obstacles=10`, 2017 round 2).
    #[arg(long = "set", value_name = "runner.KEY=VALUE")]
    sets: Vec<String>,
    /// Decide every N env steps in place of each agent's own `action_repeat` (e.g. 2: every
    /// 20 ms instead of 40; DDPG and DQN agents alike).
    #[arg(long)]
    action_repeat: Option<usize>,
    /// Compare with another agent (folder) on the same episodes: the probability that an
    /// episode of each agent of --run beats one of this agent's, with its 95% interval.
    #[arg(long)]
    against: Option<PathBuf>,
    /// The share of each agent's decisions on patterns found in only one source of this
    /// library (e.g. a merged harvest), in several, or in none (any learner: its executed
    /// actions binarized).
    #[arg(long)]
    sources: Option<PathBuf>,
    /// Agents with a critic over one action set (the DQN seeds of a run folder): act as one
    /// agent, each decision the pattern of highest mean Q over them.
    #[arg(long)]
    ensemble: bool,
}

pub(super) fn cmd_eval(a: EvalArgs) -> Result<()> {
    let run = one_path(a.run.clone(), a.run_dir.clone(), "--run DIR")?;
    let dirs = agent_dirs(&run)?;
    let mut all = Vec::new();
    let changes = musclepat::run::EvalEnv {
        conditions: a.conditions,
        reset_noise_scale: a.reset_noise,
        difficulty: a.difficulty,
        sets: a.sets.clone(),
        action_repeat: a.action_repeat,
    };
    let opts = EvalOptions {
        episodes: a.episodes,
        best: a.best,
        target_actor: a.target_actor,
        env: changes.clone(),
    };
    // The agent compared against: its final weights (its `best/` folder is an agent too).
    let baseline = match &a.against {
        Some(dir) => {
            if !dir.join("config.toml").exists() {
                bail!("--against {}: no agent folder there (no config.toml)", dir.display());
            }
            let (_, s) = evaluate(
                dir,
                &EvalOptions {
                    episodes: a.episodes,
                    env: changes.clone(),
                    ..Default::default()
                },
            )?;
            if !a.json {
                println!("{} (against): {}", dir.display(), eval_line(&s));
            }
            Some((dir, s))
        }
        None => None,
    };
    let source_lib = a.sources.as_deref().map(musclepat::harvest::PatternLibrary::load).transpose()?;
    if a.ensemble && (a.sources.is_some() || a.target_actor) {
        bail!("--ensemble takes neither --sources nor --target-actor");
    }
    let rows: Vec<PathBuf> = if a.ensemble { vec![run.clone()] } else { dirs.clone() };
    for d in &rows {
        let (kind, s, shares) = match &source_lib {
            _ if a.ensemble => {
                let s = musclepat::evaluate::evaluate_ensemble(&dirs, a.episodes, &changes, a.best)?;
                (if a.best { "dqn-ensemble-best" } else { "dqn-ensemble" }.to_string(), s, None)
            }
            Some(lib) => {
                let (kind, s, used) = musclepat::evaluate::evaluate_usage(d, &opts)?;
                let used: Vec<(musclepat::harvest::Pattern, u64)> = used
                    .iter()
                    .map(|(x, n)| Ok((musclepat::harvest::binarize(x, lib.threshold())?, *n)))
                    .collect::<Result<_>>()
                    .map_err(|e: anyhow::Error| e.context(format!("{}: --sources counts patterns of excitations", d.display())))?;
                (kind, s, Some(lib.source_shares(&used)))
            }
            None => {
                let (kind, s) = evaluate(d, &opts)?;
                (kind, s, None)
            }
        };
        let improvement = baseline
            .as_ref()
            .and_then(|(_, b)| musclepat::run::stats::probability_of_improvement_ci(&s.episode_scores, &b.episode_scores));
        if a.json {
            let mut v = serde_json::to_value(&s)?;
            v["name"] = serde_json::Value::String(d.display().to_string());
            v["agent"] = kind.into();
            v["value"] = s.mean_distance.unwrap_or(s.mean_return).into();
            v["unit"] = if s.mean_distance.is_some() { "m" } else { "return" }.into();
            for (k, x) in changes.record() {
                v[k] = x;
            }
            if let Some(sh) = &shares {
                v["decisions_by_source"] = serde_json::to_value(sh)?;
            }
            if let (Some((dir, b)), Some((p, ci))) = (&baseline, improvement) {
                v["against"] = serde_json::json!({"agent": dir.display().to_string(), "mean_distance": b.mean_distance,
                    "mean_return": b.mean_return, "falls": b.falls, "probability_of_improvement": p, "ci95_probability_of_improvement": ci});
            }
            println!("{v}");
        } else {
            println!("{} ({kind}): {}", d.display(), eval_line(&s));
            if let Some((p, [lo, hi])) = improvement {
                println!("  P(beats the --against agent on an episode) = {p:.3} (95% CI {lo:.3}-{hi:.3})");
            }
            for (source, share) in shares.iter().flatten() {
                let whose = match source.as_str() {
                    "shared" => "found in several sources".to_string(),
                    "not in library" => "not in the library".to_string(),
                    id => format!("found only in {id}"),
                };
                println!("  decisions on patterns {whose}: {:.1}%", 100.0 * share);
            }
        }
        all.push(s);
    }
    if all.len() > 1 {
        let n = all.len() as f64;
        let mean = all.iter().map(|s| s.mean_return).sum::<f64>() / n;
        let max = all.iter().map(|s| s.max_return).fold(f64::MIN, f64::max);
        let std = (all.iter().map(|s| (s.mean_return - mean).powi(2)).sum::<f64>() / n).sqrt();
        if a.json {
            println!(
                "{}",
                serde_json::json!({"name": "aggregate", "value": mean, "unit": "return", "agents": all.len(), "mean_return": mean, "std_return": std, "max_return": max, "episodes": all.iter().map(|s| s.episodes).sum::<usize>()})
            );
        } else {
            println!(
                "aggregate of {} agents: mean {mean:.2} (std across agents {std:.2}), max {max:.2}",
                all.len()
            );
        }
    }
    Ok(())
}

pub(super) fn eval_line(s: &musclepat::run::EvalStats) -> String {
    format!(
        "mean {:.2} std {:.2} max {:.2} over {} episodes{}, {:.0} steps/s",
        s.mean_return,
        s.std_return,
        s.max_return,
        s.episodes,
        s.mean_distance
            .map(|m| format!(
                ", distance mean {m:.2} m (95% CI {}, IQM {:.2} m) max {:.2} m, falls {}",
                s.ci95_distance.map(|[lo, hi]| format!("{lo:.2}-{hi:.2}")).unwrap_or_default(),
                s.iqm_distance.unwrap_or(m),
                s.max_distance.unwrap_or(0.0),
                s.falls
            ))
            .unwrap_or_default(),
        s.steps_per_s
    ) + &s
        .saturation
        .map(|f| format!(", saturated outputs {:.1}%", 100.0 * f))
        .unwrap_or_default()
}
