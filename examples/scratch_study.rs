//! The paper's scenario B from scratch: new agents over a library, with no DDPG agent behind
//! them, against DecQN over every pattern and DDPG, at equal decisions (issue 39's study).
//!
//! Arms (each `--seeds`, `--budget` decisions, validated as its preset does, then evaluated
//! over `--episodes` fresh episodes, final and validation-kept weights; at difficulty 0 from
//! perturbed starts, `eval --reset-noise 0.005`):
//! * `ddpg`: the `quick` (difficulty 0) or `paper` (difficulty 2) DDPG recipe;
//! * `decqn`: DecQN over all 2^18 patterns (`dqn-decqn`);
//! * `library-quick`: a DQN from scratch (`dqn-scratch`, at difficulty 2 `dqn-scratch-paper`)
//!   over the merged harvest of the shipped `quick` agents (50 perturbed-start episodes
//!   each; built into `OUT/libs/` if missing);
//! * `library-paper`: the same over the 214 most frequent patterns of
//!   `patterns/paper-pipeline.json` (the paper's library size; the whole file holds 7,055);
//! * `decqn-library`: DecQN's per-muscle network over the `quick` merged library;
//! * `decqn-grow`: the same with a growing library (`dqn.grow_after`, default 50);
//! * `decqn-restart`, `decqn-library-restart`: `decqn` and `decqn-library` with the DDPG
//!   recipe's judged restarts (its preset's `[restart]` table).
//!
//! Resumable: each run continues from its checkpoints, and each finished evaluation is kept in
//! `OUT/ARM/eval-seed_S.json`. Writes `OUT/study.md` (the table: decisions to 5 m and 10 m of
//! validation distance, final and kept distance at the budget) and `OUT/curves.png` (training
//! return and distance, and the greedy validations' distance, against env steps: mean and band
//! over seeds, one curve per arm).
//!
//! ```sh
//! cargo run --release --example scratch_study -- --out runs/study-d0                    # all arms, 3 seeds, 600k
//! cargo run --release --example scratch_study -- --arms decqn,decqn-library --seeds 0 --budget 20000 --episodes 5 --json
//! ```
use anyhow::{Context, Result, bail};
use clap::Parser;
use musclepat::evaluate::{EvalOptions, evaluate};
use musclepat::harvest::{HarvestConfig, harvest_runs};
use musclepat::run::{EvalEnv, EvalStats};
use std::path::{Path, PathBuf};

const ARMS: [&str; 8] = [
    "ddpg",
    "decqn",
    "library-quick",
    "library-paper",
    "decqn-library",
    "decqn-grow",
    "decqn-restart",
    "decqn-library-restart",
];

/// Patterns of `patterns/paper-pipeline.json` the `library-paper` arm chooses among (`--top`).
const PAPER_TOP: usize = 214;

#[derive(Parser)]
struct Args {
    /// Study folder.
    #[arg(long, default_value = "runs/scratch-study")]
    out: PathBuf,
    /// Runner difficulty: 0 (the `quick` recipe's env, perturbed evaluation) or 2.
    #[arg(long, default_value_t = 0)]
    difficulty: u32,
    /// Seeds per arm.
    #[arg(long, value_delimiter = ',', default_value = "0,1,2")]
    seeds: Vec<u64>,
    /// Decisions per run (the `quick` DDPG's budget).
    #[arg(long, default_value_t = 600_000)]
    budget: u64,
    /// Arms, comma-separated (default: all).
    #[arg(long, value_delimiter = ',')]
    arms: Vec<String>,
    /// Evaluation episodes per agent.
    #[arg(long, default_value_t = 100)]
    episodes: usize,
    /// `decqn-grow`'s `dqn.grow_after`.
    #[arg(long, default_value_t = 50)]
    grow_after: u64,
    /// Print one JSON object per measurement.
    #[arg(long)]
    json: bool,
}

/// What one arm trains: a DDPG or a DQN config.
enum ArmConfig {
    Ddpg(musclepat::ddpg::TrainConfig),
    Dqn(musclepat::dqn::DqnTrainConfig),
}

fn arm_config(arm: &str, a: &Args, quick_lib: &Path) -> Result<ArmConfig> {
    let d2 = a.difficulty == 2;
    let scratch = if d2 { "dqn-scratch-paper" } else { "dqn-scratch" };
    let dqn = |preset: &str, lib: Option<PathBuf>| -> Result<musclepat::dqn::DqnTrainConfig> {
        let mut c = musclepat::presets::dqn(preset)?;
        c.total_steps = a.budget;
        c.checkpoint_every = c.checkpoint_every.min(a.budget);
        // Short budgets still validate (four times at least), so kept weights exist.
        c.eval_every = c.eval_every.min((a.budget / 4).max(1));
        c.library = lib;
        if d2 {
            // Difficulty 2's episodes differ by themselves; validation keeps its own seeds.
            c.runner.difficulty = 2;
            c.eval_reset_noise_scale = None;
            c.eval_unperturbed_episodes = 0;
        }
        Ok(c)
    };
    Ok(match arm {
        "ddpg" => {
            let mut c = musclepat::presets::train(if d2 { "paper" } else { "quick" })?;
            c.total_steps = a.budget;
            c.checkpoint_every = c.checkpoint_every.min(a.budget);
            c.eval_every = c.eval_every.min((a.budget / 4).max(1));
            ArmConfig::Ddpg(c)
        }
        "decqn" => ArmConfig::Dqn(dqn("dqn-decqn", None)?),
        "library-quick" => ArmConfig::Dqn(dqn(scratch, Some(quick_lib.to_path_buf()))?),
        "library-paper" => {
            let mut c = dqn(scratch, Some("patterns/paper-pipeline.json".into()))?;
            c.top = Some(PAPER_TOP);
            ArmConfig::Dqn(c)
        }
        "decqn-library" => ArmConfig::Dqn(dqn("dqn-decqn", Some(quick_lib.to_path_buf()))?),
        "decqn-grow" => {
            let mut c = dqn("dqn-decqn", Some(quick_lib.to_path_buf()))?;
            c.dqn.grow_after = a.grow_after;
            ArmConfig::Dqn(c)
        }
        "decqn-restart" | "decqn-library-restart" => {
            let lib = (arm == "decqn-library-restart").then(|| quick_lib.to_path_buf());
            let mut c = dqn("dqn-decqn", lib)?;
            c.restart = musclepat::presets::train(if d2 { "paper" } else { "quick" })?.restart;
            ArmConfig::Dqn(c)
        }
        other => bail!("unknown arm {other:?} (arms: {})", ARMS.join(", ")),
    })
}

/// The merged harvest of the shipped `quick` agents from perturbed starts, built once.
fn quick_library(out: &Path) -> Result<PathBuf> {
    let path = out.join("libs/quick-merged.json");
    if !path.exists() {
        let agents: Vec<PathBuf> = (0..5).map(|s| PathBuf::from(format!("agents/quick/seed_{s}"))).collect();
        let h = harvest_runs(
            &agents,
            &HarvestConfig {
                episodes: 50,
                reset_noise_scale: Some(0.005),
                ..Default::default()
            },
            musclepat::agent::DOOR,
        )?;
        h.library.save(&path)?;
    }
    Ok(path)
}

/// The first validation step whose mean distance reached `metres` (None: never).
fn decisions_to(dir: &Path, metres: f64) -> Result<Option<u64>> {
    let path = dir.join("validation.csv");
    let text = musclepat::util::read_to_string(&path)?;
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let (Some(step), Some(dist)) = (
        head.iter().position(|h| *h == "step"),
        head.iter().position(|h| *h == "mean_distance"),
    ) else {
        bail!("{}: no step and mean_distance columns", path.display());
    };
    for (i, l) in lines.enumerate() {
        let f: Vec<&str> = l.split(',').collect();
        let parse = |j: usize| {
            f.get(j)
                .and_then(|x| x.parse::<f64>().ok())
                .with_context(|| format!("{}: row {}", path.display(), i + 2))
        };
        if parse(dist)? >= metres {
            return Ok(Some(parse(step)? as u64));
        }
    }
    Ok(None)
}

/// The agent's evaluation (final or kept weights), kept in `ARM/eval-seed_S[-best].json`.
fn evaluation(dir: &Path, a: &Args, best: bool) -> Result<EvalStats> {
    let name = format!(
        "eval-{}{}.json",
        dir.file_name().unwrap_or_default().to_string_lossy(),
        if best { "-best" } else { "" }
    );
    let cache = dir.parent().unwrap_or(dir).join(name);
    if let Ok(text) = std::fs::read_to_string(&cache) {
        return serde_json::from_str(&text).with_context(|| format!("{}: not an evaluation", cache.display()));
    }
    let env = if a.difficulty == 0 {
        EvalEnv::reset_noise(Some(0.005))
    } else {
        EvalEnv::default()
    };
    let opts = EvalOptions {
        episodes: a.episodes,
        best,
        env,
        ..Default::default()
    };
    let (_, s) = evaluate(dir, &opts)?;
    musclepat::util::write_atomic(&cache, serde_json::to_string_pretty(&s)?.as_bytes())?;
    Ok(s)
}

fn main() -> Result<()> {
    musclepat::init_threads();
    let mut a = Args::parse();
    if a.arms.is_empty() {
        a.arms = ARMS.iter().map(|s| s.to_string()).collect();
    }
    if ![0, 2].contains(&a.difficulty) {
        bail!("--difficulty {}: 0 or 2", a.difficulty);
    }
    let quick_lib = quick_library(&a.out)?;
    let mut rows = Vec::new();
    let mut curves = Vec::new();
    for arm in &a.arms {
        let dir = a.out.join(arm);
        match arm_config(arm, &a, &quick_lib)? {
            ArmConfig::Ddpg(c) => {
                musclepat::ddpg::train_many(&c, &a.seeds, &dir, true, false)?;
            }
            ArmConfig::Dqn(c) => {
                musclepat::dqn::train_many(&c, &a.seeds, &dir, true, false, musclepat::agent::DOOR)?;
            }
        }
        curves.push((dir.clone(), arm.clone()));
        let mut per_seed = Vec::new();
        for &s in &a.seeds {
            let d = dir.join(format!("seed_{s}"));
            let (fin, kept) = (evaluation(&d, &a, false)?, evaluation(&d, &a, true)?);
            per_seed.push((s, decisions_to(&d, 5.0)?, decisions_to(&d, 10.0)?, fin, kept));
        }
        rows.push((arm.clone(), per_seed));
    }
    musclepat::figures::curves::plot_named(&curves, &a.out.join("curves.png"))?;
    let starts = if a.difficulty == 0 {
        " from perturbed starts (0.005 rad)"
    } else {
        ""
    };
    let mut md = format!(
        "# From scratch: library DQN, DecQN and DDPG at {} decisions (difficulty {})\n\n{} evaluation episodes per agent{starts}; decisions to 5 m / 10 m: the first validation at that mean distance (-: not reached). `cargo run --release --example scratch_study -- --out {} --difficulty {} --arms {} --seeds {} --budget {} --episodes {}`\n\n| arm | seed | decisions to 5 m | to 10 m | final: mean (95% CI), falls | kept: mean (95% CI), falls |\n|---|---:|---:|---:|---:|---:|\n",
        a.budget,
        a.difficulty,
        a.episodes,
        a.out.display(),
        a.difficulty,
        a.arms.join(","),
        a.seeds.iter().map(u64::to_string).collect::<Vec<_>>().join(","),
        a.budget,
        a.episodes
    );
    let at = |x: Option<u64>| x.map_or("-".to_string(), |s| s.to_string());
    let cell = |e: &EvalStats| {
        format!(
            "{:.2} m ({}), {}",
            e.mean_distance.unwrap_or(f64::NAN),
            e.ci95_distance.map(|[l, h]| format!("{l:.2}-{h:.2}")).unwrap_or_default(),
            e.falls
        )
    };
    for (arm, per_seed) in &rows {
        for (s, to5, to10, fin, kept) in per_seed {
            md += &format!("| {arm} | {s} | {} | {} | {} | {} |\n", at(*to5), at(*to10), cell(fin), cell(kept));
            if a.json {
                for (what, e) in [("final", fin), ("kept", kept)] {
                    println!(
                        "{}",
                        serde_json::json!({"name": format!("{arm}/seed_{s}/{what}"), "value": e.mean_distance, "unit": "m",
                            "falls": e.falls, "episodes": e.episodes, "ci95_distance": e.ci95_distance, "difficulty": a.difficulty,
                            "budget": a.budget, "decisions_to_5m": to5, "decisions_to_10m": to10})
                    );
                }
            }
        }
    }
    md += "\n![Training return and distance, and greedy validation distance, against env steps: mean and band over seeds](curves.png)\n";
    musclepat::util::write_atomic(&a.out.join("study.md"), md.as_bytes())?;
    if !a.json {
        print!("{md}");
    }
    Ok(())
}
