//! `musclepat` command line: thin wrappers over the library.

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use musclepat::ddpg::{self, TrainConfig, train::agent_dirs};
use musclepat::env::{self, RunnerConfig};
use musclepat::util::{read_number_rows, rng, write_atomic};
use rand::Rng as _;
use std::path::PathBuf;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc; // keeps freed pages: no page-fault storms on large forwards

#[derive(Parser)]
#[command(
    name = "musclepat",
    version,
    about = "Discrete-action deep RL on emergent muscle-activation patterns"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Train DDPG agents (one per seed, one per core).
    Train(TrainArgs),
    /// Evaluate trained agents: deterministic policy, fresh seeds.
    Eval(EvalArgs),
    /// Environment tools.
    #[command(subcommand)]
    Env(EnvCmd),
}

#[derive(Args)]
struct TrainArgs {
    /// Environment: pendulum, cartpole or runner.
    #[arg(long)]
    env: Option<String>,
    /// Comma-separated seeds, one agent each.
    #[arg(long, default_value = "0", value_delimiter = ',')]
    seeds: Vec<u64>,
    /// Agent steps per agent (overrides the config).
    #[arg(long)]
    steps: Option<u64>,
    /// Run folder.
    #[arg(long)]
    out: PathBuf,
    /// TOML config file (a `TrainConfig`).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Named preset from `presets/` (e.g. pendulum).
    #[arg(long)]
    preset: Option<String>,
    /// Overrides, e.g. `--set ddpg.actor_lr=3e-4` (repeatable).
    #[arg(long = "set")]
    sets: Vec<String>,
    /// Continue from the last checkpoint of each agent.
    #[arg(long)]
    resume: bool,
    /// Runner difficulty (0, 1, 2).
    #[arg(long)]
    difficulty: Option<u32>,
}

#[derive(Args)]
struct EvalArgs {
    /// One agent's folder, or a run folder holding several.
    #[arg(long)]
    run: PathBuf,
    /// Test episodes per agent.
    #[arg(long, default_value_t = 10)]
    episodes: usize,
    /// One JSON object per line instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Subcommand)]
enum EnvCmd {
    /// Replay actions (CSV, one row per step) and write each step's observation.
    Rollout {
        /// Environment name.
        #[arg(long)]
        env: String,
        /// Runner difficulty.
        #[arg(long, default_value_t = 0)]
        difficulty: u32,
        /// Reset seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Actions CSV; without it a seeded random policy acts.
        #[arg(long)]
        actions: Option<PathBuf>,
        /// Steps when acting randomly.
        #[arg(long, default_value_t = 200)]
        steps: usize,
        /// Output CSV.
        #[arg(long)]
        out: PathBuf,
    },
    /// Name the observation and action entries.
    Info {
        /// Environment name.
        #[arg(long)]
        env: String,
    },
}

fn preset_path(name: &str) -> Result<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("presets")
        .join(format!("{name}.toml"));
    if !p.exists() {
        bail!("unknown preset {name:?} (looked for {})", p.display());
    }
    Ok(p)
}

fn cmd_train(a: TrainArgs) -> Result<()> {
    let mut cfg = match (&a.config, &a.preset) {
        (Some(p), _) => TrainConfig::load(p)?,
        (None, Some(name)) => TrainConfig::load(&preset_path(name)?)?,
        (None, None) => TrainConfig::default(),
    };
    if let Some(e) = a.env {
        env::make(&e, &RunnerConfig::default())?; // validate the name early
        cfg.env = e;
    }
    if let Some(s) = a.steps {
        cfg.total_steps = s;
    }
    if let Some(d) = a.difficulty {
        cfg.runner.difficulty = d;
    }
    let cfg = cfg.with_overrides(&a.sets)?;
    let res = ddpg::train_many(&cfg, &a.seeds, &a.out, a.resume, true)?;
    for (seed, r) in res {
        println!(
            "seed {seed}: {} steps, {} episodes, recent return {:.2}, {:.0} steps/s",
            r.steps, r.episodes, r.recent_return, r.sps
        );
    }
    Ok(())
}

fn cmd_eval(a: EvalArgs) -> Result<()> {
    let dirs = agent_dirs(&a.run)?;
    let mut all = Vec::new();
    for d in &dirs {
        let s = ddpg::evaluate(d, a.episodes)?;
        if a.json {
            let mut v = serde_json::to_value(&s)?;
            v["name"] = serde_json::Value::String(d.display().to_string());
            println!("{v}");
        } else {
            println!(
                "{}: mean {:.2} std {:.2} max {:.2} over {} episodes{}",
                d.display(),
                s.mean_return,
                s.std_return,
                s.max_return,
                s.episodes,
                s.mean_distance
                    .map(|m| format!(
                        ", distance mean {m:.2} m max {:.2} m, falls {}",
                        s.max_distance.unwrap_or(0.0),
                        s.falls
                    ))
                    .unwrap_or_default()
            );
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
                serde_json::json!({"name": "aggregate", "agents": all.len(), "mean_return": mean, "std_return": std, "max_return": max, "episodes": all.iter().map(|s| s.episodes).sum::<usize>()})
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

fn cmd_env(c: EnvCmd) -> Result<()> {
    match c {
        EnvCmd::Info { env: name } => {
            let e = env::make(&name, &RunnerConfig::default())?;
            println!("env {} observation {} entries:", e.name(), e.observation_size());
            for (i, n) in e.observation_names().iter().enumerate() {
                println!("  obs[{i}] {n}");
            }
            println!("actions ({:?}):", e.action_space());
            for (i, n) in e.action_names().iter().enumerate() {
                println!("  act[{i}] {n}");
            }
        }
        EnvCmd::Rollout {
            env: name,
            difficulty,
            seed,
            actions,
            steps,
            out,
        } => {
            let mut e = env::make(
                &name,
                &RunnerConfig {
                    difficulty,
                    ..Default::default()
                },
            )?;
            let space = e.action_space();
            let rows = match &actions {
                Some(p) => read_number_rows(p)?,
                None => {
                    let mut r = rng(seed, 7);
                    (0..steps)
                        .map(|_| match &space {
                            env::ActionSpace::Box { low, high } => low.iter().zip(high).map(|(l, h)| r.random_range(*l..=*h)).collect(),
                            env::ActionSpace::Discrete(n) => vec![r.random_range(0..*n) as f32],
                        })
                        .collect()
                }
            };
            let mut obs = e.reset(Some(seed));
            let mut text = format!("step,{},reward,terminated,truncated\n", e.observation_names().join(","));
            let fmt = |o: &[f32]| o.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(",");
            text += &format!("0,{},,,\n", fmt(&obs));
            for (i, a) in rows.iter().enumerate() {
                let s = e.step(a).with_context(|| {
                    format!(
                        "{}: row {}",
                        actions.as_ref().map(|p| p.display().to_string()).unwrap_or("random policy".into()),
                        i + 1
                    )
                })?;
                obs = s.observation;
                text += &format!(
                    "{},{},{},{},{}\n",
                    i + 1,
                    fmt(&obs),
                    s.reward,
                    u8::from(s.terminated),
                    u8::from(s.truncated)
                );
                if s.terminated || s.truncated {
                    break;
                }
            }
            write_atomic(&out, text.as_bytes())?;
            println!("wrote {}", out.display());
        }
    }
    Ok(())
}

fn main() -> Result<()> {
    musclepat::init_threads();
    match Cli::parse().cmd {
        Cmd::Train(a) => cmd_train(a),
        Cmd::Eval(a) => cmd_eval(a),
        Cmd::Env(c) => cmd_env(c),
    }
}
