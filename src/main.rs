//! `musclepat` command line: thin wrappers over the library.

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use musclepat::ddpg::{self, TrainConfig};
use musclepat::dqn::{self, DqnTrainConfig};
use musclepat::env::{self, RunnerConfig};
use musclepat::harvest::{self, PatternLibrary, View};
use musclepat::run::agent_dirs;
use musclepat::util::{read_number_rows, write_atomic};
use std::path::{Path, PathBuf};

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
    /// Count the binary patterns of trained actors (or recorded excitations) into a library.
    Harvest(HarvestArgs),
    /// Show, merge and summarise pattern libraries.
    #[command(subcommand)]
    Patterns(PatternsCmd),
    /// Train DQN agents whose actions are library patterns (or a discrete env's actions).
    Dqn(DqnArgs),
    /// Evaluate actor/critic ensembles choosing among actor proposals and library patterns.
    Ace(AceArgs),
    /// Continue trained DDPG agents, exploring with the library pattern of highest Q.
    Explore(ExploreArgs),
    /// Evaluate an agent rung by rung from continuous to discrete: continuous actor,
    /// binarized, nearest library pattern, critic's greedy pattern, DQN agents.
    Ladder(LadderArgs),
    /// Draw a figure (PNG or SVG by the output's extension).
    #[command(subcommand)]
    Plot(PlotCmd),
    /// The whole study: DDPG -> harvest -> exploration -> DQN -> evaluation -> figures -> report.
    Pipeline {
        /// quick (under 15 minutes on 2 cores) or paper (hours).
        #[arg(long, default_value = "quick")]
        preset: String,
        /// Run folder (default: runs/<preset>-pipeline).
        #[arg(long)]
        out: Option<PathBuf>,
        /// No TensorBoard event files beside the stages' `train.csv`.
        #[arg(long)]
        no_tensorboard: bool,
    },
}

#[derive(Args)]
struct EpisodeArgs {
    /// Agent folder (or a run folder: its first agent).
    #[arg(long)]
    run: PathBuf,
    /// Episode seed (offset from the evaluation seeds).
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

#[derive(Subcommand)]
enum PlotCmd {
    /// Pattern frequencies with cumulative share, and the log-log rank-frequency fit.
    Pareto {
        /// Library file.
        #[arg(long)]
        library: PathBuf,
        /// Fold mirrors.
        #[arg(long, conflicts_with = "legs")]
        fold: bool,
        /// Per-leg patterns.
        #[arg(long)]
        legs: bool,
        /// Output file.
        #[arg(long, default_value = "plots/pareto.png")]
        out: PathBuf,
    },
    /// Max/min Q over the library and Q of the actor's proposal along an episode.
    Qrange {
        #[command(flatten)]
        episode: EpisodeArgs,
        /// Library file.
        #[arg(long)]
        library: PathBuf,
        /// Output file.
        #[arg(long, default_value = "plots/qrange.png")]
        out: PathBuf,
    },
    /// Muscle-activation raster of an episode.
    Raster {
        #[command(flatten)]
        episode: EpisodeArgs,
        /// Show outputs binarized at 0.5.
        #[arg(long)]
        binary: bool,
        /// Add a strip of pattern ranks in this library.
        #[arg(long)]
        library: Option<PathBuf>,
        /// At most this many decisions.
        #[arg(long)]
        steps: Option<usize>,
        /// Output file.
        #[arg(long, default_value = "plots/raster.png")]
        out: PathBuf,
    },
    /// Return and distance vs env steps (mean and band across seeds) of one or more runs.
    Curves {
        /// Run folders.
        #[arg(required = true)]
        runs: Vec<PathBuf>,
        /// Output file.
        #[arg(long, default_value = "plots/curves.png")]
        out: PathBuf,
    },
    /// Expected unique patterns against sample size, per source and pooled, with the paper's
    /// 214 patterns in ~1000 steps marked.
    Rarefaction {
        /// Library file.
        #[arg(long)]
        library: PathBuf,
        /// Output file.
        #[arg(long, default_value = "plots/rarefaction.png")]
        out: PathBuf,
    },
    /// The pattern table as Markdown and CSV.
    Table {
        /// Library file.
        #[arg(long)]
        library: PathBuf,
        /// Fold mirrors.
        #[arg(long, conflicts_with = "legs")]
        fold: bool,
        /// Per-leg patterns.
        #[arg(long)]
        legs: bool,
        /// Only the K most frequent rows.
        #[arg(long)]
        top: Option<usize>,
        /// Output (.md; the .csv is written beside it).
        #[arg(long, default_value = "plots/patterns.md")]
        out: PathBuf,
    },
    /// Stick-figure filmstrip of an episode, and an animated GIF.
    Gait {
        #[command(flatten)]
        episode: EpisodeArgs,
        /// Frames in the strip.
        #[arg(long, default_value_t = 8)]
        frames: usize,
        /// Output strip.
        #[arg(long, default_value = "plots/gait.png")]
        out: PathBuf,
        /// Also write an animated GIF here.
        #[arg(long)]
        gif: Option<PathBuf>,
    },
}

#[derive(Args)]
struct ExploreArgs {
    /// Run folder (or agent folder) of trained DDPG agents.
    #[arg(long)]
    run: PathBuf,
    /// Pattern library; without it the agents continue with plain DDPG (the baseline).
    #[arg(long)]
    library: Option<PathBuf>,
    /// Only the K most frequent patterns.
    #[arg(long)]
    top: Option<usize>,
    /// More agent steps per agent.
    #[arg(long)]
    steps: u64,
    /// Probability of a library action at the start ...
    #[arg(long, default_value_t = ddpg::ExploreConfig::default().prob)]
    prob: f64,
    /// ... annealed to this ...
    #[arg(long, default_value_t = ddpg::ExploreConfig::default().prob_final)]
    prob_final: f64,
    /// ... over this many steps (default: --steps).
    #[arg(long)]
    anneal_steps: Option<u64>,
    /// Output run folder (one subfolder per agent).
    #[arg(long)]
    out: PathBuf,
    /// Start from each agent's validation-kept weights (`best/`, a fresh replay, its final
    /// exploration noise) instead of its last checkpoint.
    #[arg(long)]
    from_best: bool,
    /// Overrides of the continued agents' config, e.g. `--set eval_every=10000` (repeatable).
    #[arg(long = "set")]
    sets: Vec<String>,
    /// No TensorBoard event file beside `train.csv` (as `--set tensorboard=false`).
    #[arg(long)]
    no_tensorboard: bool,
}

#[derive(Args)]
struct DqnArgs {
    /// Environment: runner (needs --library) or cartpole.
    #[arg(long)]
    env: Option<String>,
    /// Pattern library: its patterns are the actions.
    #[arg(long)]
    library: Option<PathBuf>,
    /// Only the K most frequent patterns.
    #[arg(long)]
    top: Option<usize>,
    /// Widen the library: none, mirrors, leg-product.
    #[arg(long, value_enum)]
    expansion: Option<harvest::Expansion>,
    /// Initialise the critic from a DDPG agent folder.
    #[arg(long)]
    init_critic: Option<PathBuf>,
    /// A DDPG agent folder whose pattern policy demonstrates (DQfD: it acts for
    /// `dqn.demo_steps` and labels batches for the large-margin loss).
    #[arg(long)]
    demo: Option<PathBuf>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Args)]
struct AceArgs {
    /// Run folders holding trained DDPG agents (taken in order).
    #[arg(required = true)]
    runs: Vec<PathBuf>,
    /// Number of actors (the first K agents).
    #[arg(long, default_value_t = 1)]
    actors: usize,
    /// Number of critics (the first M agents).
    #[arg(long, default_value_t = 1)]
    critics: usize,
    /// Library whose patterns join the candidates.
    #[arg(long)]
    library: Option<PathBuf>,
    /// Only the K most frequent patterns.
    #[arg(long)]
    top: Option<usize>,
    /// Test episodes.
    #[arg(long, default_value_t = musclepat::run::EVAL_EPISODES)]
    episodes: usize,
    /// One JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct HarvestArgs {
    /// Run folders (or agent folders) of trained DDPG agents.
    runs: Vec<PathBuf>,
    /// CSV files of recorded excitations (one row of numbers per step) instead of runs.
    #[arg(long = "from-actions", num_args = 1.., conflicts_with = "runs")]
    from_actions: Vec<PathBuf>,
    /// Episodes per agent (fresh seeds, no exploration noise).
    #[arg(long, default_value_t = harvest::HarvestConfig::default().episodes)]
    episodes: usize,
    /// Runner difficulty of the harvest episodes (default: each run's own).
    #[arg(long)]
    difficulty: Option<u32>,
    /// Perturbed starts for the harvest episodes (radians, as `eval --reset-noise`): at
    /// difficulty 0 each episode is its own trajectory.
    #[arg(long)]
    reset_noise: Option<f64>,
    /// An output is "on" above this.
    #[arg(long, default_value_t = harvest::HarvestConfig::default().threshold)]
    threshold: f32,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Count per decision, or per control step (each decision as often as it is held: the
    /// paper's unit); recorded in the library's provenance.
    #[arg(long, value_enum, default_value = "decision")]
    per: harvest::StepUnit,
    /// Library file to write.
    #[arg(long)]
    out: PathBuf,
    /// Print the summary as one JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum TableFormat {
    Md,
    Csv,
    Json,
}

#[derive(Subcommand)]
enum PatternsCmd {
    /// The paper-style table: ID, pattern, occurrence %, cumulative %.
    Show {
        /// Library file.
        library: PathBuf,
        /// Fold each pattern with its mirror (legs swapped).
        #[arg(long, conflicts_with = "legs")]
        fold: bool,
        /// Per-leg (9-muscle) patterns, both legs pooled.
        #[arg(long)]
        legs: bool,
        /// Only the K most frequent rows.
        #[arg(long)]
        top: Option<usize>,
        /// Output format.
        #[arg(long, value_enum, default_value = "md")]
        format: TableFormat,
    },
    /// Merge libraries (counts add; commutative and associative).
    Merge {
        /// Libraries to merge.
        #[arg(required = true, num_args = 2..)]
        libraries: Vec<PathBuf>,
        /// Output library.
        #[arg(long)]
        out: PathBuf,
    },
    /// Statistics: unique patterns, folded and per-leg uniques, singletons, top-8 share,
    /// rank-frequency exponent, saturation.
    Stats {
        /// Library file.
        library: PathBuf,
        /// Also the statistics of a sample of this many steps drawn from the library
        /// (rarefaction; the paper's sample is one 1000-step episode).
        #[arg(long)]
        at_steps: Option<u64>,
        /// Unit of `--at-steps`.
        #[arg(long, value_enum, default_value = "control-step")]
        per: harvest::StepUnit,
        /// One JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Write the paper's printed top-8 table as a (partial) library.
    Paper {
        /// Output library.
        #[arg(long, default_value = "patterns/paper-top8.json")]
        out: PathBuf,
    },
}

#[derive(Args)]
struct TrainArgs {
    /// Environment: pendulum, cartpole or runner.
    #[arg(long)]
    env: Option<String>,
    /// Start from this agent folder's weights (`init_from`; `{seed}` stands for each seed),
    /// e.g. `runs/quick/seed_{seed}/best` with `--preset quick-binary`.
    #[arg(long)]
    init_from: Option<PathBuf>,
    #[command(flatten)]
    run: RunArgs,
}

/// What `train` and `dqn` share: seeds, length, folder, config and overrides.
#[derive(Args)]
struct RunArgs {
    /// Comma-separated seeds, one agent each.
    #[arg(long, default_value = "0", value_delimiter = ',')]
    seeds: Vec<u64>,
    /// Agent steps per agent (overrides the config).
    #[arg(long)]
    steps: Option<u64>,
    /// Run folder.
    #[arg(long)]
    out: PathBuf,
    /// TOML config file (`train`: a `TrainConfig`; `dqn`: a `DqnTrainConfig`).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Named preset, compiled in from `presets/` (pendulum, quick, quick-binary, paper,
    /// dqn-cartpole, dqn-quick, dqn-paper, dqn-scratch, dqn-decqn; `MUSCLEPAT_PRESETS=DIR` reads `DIR/<name>.toml`);
    /// `dqn --env cartpole` defaults to dqn-cartpole.
    #[arg(long)]
    preset: Option<String>,
    /// Overrides, e.g. `--set ddpg.actor_lr=3e-4` or `--set dqn.lr=1e-3` (repeatable).
    #[arg(long = "set")]
    sets: Vec<String>,
    /// Continue from the last checkpoint of each agent.
    #[arg(long)]
    resume: bool,
    /// Runner difficulty (0, 1, 2).
    #[arg(long)]
    difficulty: Option<u32>,
    /// No TensorBoard event file beside `train.csv` (as `--set tensorboard=false`).
    #[arg(long)]
    no_tensorboard: bool,
}

#[derive(Args)]
struct LadderArgs {
    /// DDPG agent folder (e.g. `runs/quick/seed_0/best`), or a run folder: a ladder per agent.
    #[arg(long)]
    run: PathBuf,
    /// Pattern library (its threshold binarizes; its patterns are the discrete rungs' actions).
    #[arg(long)]
    library: PathBuf,
    /// Only the library's K most frequent patterns.
    #[arg(long)]
    top: Option<usize>,
    /// DQN agent folders (or run folders) to add as the last rungs.
    #[arg(long, num_args = 1..)]
    dqn: Vec<PathBuf>,
    /// Evaluation episodes per rung.
    #[arg(long, default_value_t = musclepat::run::EVAL_EPISODES)]
    episodes: usize,
    /// Runner difficulty (default: each agent's own).
    #[arg(long)]
    difficulty: Option<u32>,
    /// Perturbed starts for every rung, as `eval --reset-noise` (at difficulty 0 the
    /// unperturbed start is one trajectory).
    #[arg(long)]
    reset_noise: Option<f64>,
    /// One JSON object per rung.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct EvalArgs {
    /// One agent's folder, or a run folder holding several.
    #[arg(long)]
    run: PathBuf,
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
    /// Runner difficulty in place of the agent's own (0: flat; 1: obstacles; 2: obstacles and
    /// per-episode psoas strengths).
    #[arg(long)]
    difficulty: Option<u32>,
    /// Change a runner setting for the evaluation, `runner.KEY=VALUE` (repeatable; e.g.
    /// `runner.max_obstacles=10`, 2017 round 2).
    #[arg(long = "set", value_name = "runner.KEY=VALUE")]
    sets: Vec<String>,
    /// Compare with another agent (folder) on the same episodes: the probability that an
    /// episode of each agent of --run beats one of this agent's, with its 95% interval.
    #[arg(long)]
    against: Option<PathBuf>,
    /// DQN agents: the share of their decisions on patterns found in only one source of this
    /// library (e.g. a merged harvest), in several, or in none.
    #[arg(long)]
    sources: Option<PathBuf>,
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
        /// Also write the actions taken (one row per step, as `harvest --from-actions` reads).
        #[arg(long)]
        actions_out: Option<PathBuf>,
        #[command(flatten)]
        obs: ObsArgs,
    },
    /// Name the observation and action entries.
    Info {
        /// Environment name.
        #[arg(long)]
        env: String,
        #[command(flatten)]
        obs: ObsArgs,
    },
}

/// The runner's settings for the env commands: its observation (`[runner.observation]` in a
/// training config) and any other `[runner]` setting by `--set`.
#[derive(clap::Args, Debug, Clone)]
struct ObsArgs {
    /// Runner: the normalised feature observation instead of the 2017 41 values.
    #[arg(long)]
    features: bool,
    /// Runner features: past frames stacked (4 control steps apart).
    #[arg(long, default_value_t = 0)]
    history: usize,
    /// Runner settings as a training config names them, e.g. earlier versions' physics:
    /// `--set runner.substeps=2 --set runner.muscle_coupling=held --set
    /// runner.fibre_solver=regula_falsi` (repeatable; an unknown key is an error).
    #[arg(long = "set")]
    sets: Vec<String>,
}

impl ObsArgs {
    fn runner(&self, difficulty: u32) -> Result<RunnerConfig> {
        let cfg = RunnerConfig {
            difficulty,
            observation: musclepat::env::runner::ObservationConfig {
                features: self.features,
                history: self.history,
                ..Default::default()
            },
            ..Default::default()
        };
        // The keys are a training config's (`runner.…`), so they are applied to a config
        // with just that table: an error names the key as the user wrote it.
        #[derive(serde::Serialize, serde::Deserialize)]
        struct RunnerOnly {
            runner: RunnerConfig,
        }
        Ok(musclepat::util::apply_overrides(&RunnerOnly { runner: cfg }, &self.sets)?.runner)
    }
}

fn cmd_train(a: TrainArgs) -> Result<()> {
    let mut cfg = match (&a.run.config, &a.run.preset) {
        (Some(p), _) => TrainConfig::load(p)?,
        (None, Some(name)) => musclepat::presets::train(name)?,
        (None, None) => TrainConfig::default(),
    };
    if let Some(e) = a.env {
        env::make(&e, &RunnerConfig::default())?; // validate the name early
        cfg.env = e;
    }
    if let Some(s) = a.run.steps {
        cfg.total_steps = s;
    }
    if let Some(d) = a.run.difficulty {
        cfg.runner.difficulty = d;
    }
    if let Some(p) = a.init_from {
        cfg.init_from = Some(p);
    }
    cfg.tensorboard &= !a.run.no_tensorboard;
    let cfg = cfg.with_overrides(&a.run.sets)?;
    // A config with `explore.library` explores over it (scenario A) from the start.
    let res = musclepat::explore::train_many(&cfg, &a.run.seeds, &a.run.out, a.run.resume, true)?;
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
    let actor = if a.target_actor {
        ddpg::EvalActor::Target
    } else {
        ddpg::EvalActor::Online
    };
    let changes = musclepat::run::EvalEnv {
        reset_noise_scale: a.reset_noise,
        difficulty: a.difficulty,
        sets: a.sets.clone(),
    };
    let evaluate = |d: &Path| -> Result<(&'static str, musclepat::run::EvalStats)> {
        Ok(if dqn::is_dqn_run(d)? {
            if a.target_actor {
                bail!("{}: --target-actor is for DDPG agents; a DQN has no actor", d.display());
            }
            if a.best {
                ("dqn-best", dqn::evaluate_best_in(d, a.episodes, &changes)?)
            } else {
                ("dqn", dqn::evaluate_in(d, a.episodes, &changes)?)
            }
        } else if a.best {
            let kind = if a.target_actor { "ddpg-best-target" } else { "ddpg-best" };
            (kind, ddpg::evaluate_best_in(d, a.episodes, actor, &changes)?)
        } else {
            let kind = if a.target_actor { "ddpg-target" } else { "ddpg" };
            (kind, ddpg::evaluate_in(d, a.episodes, actor, &changes)?)
        })
    };
    // The agent compared against: its final weights (its `best/` folder is an agent too).
    let baseline = match &a.against {
        Some(dir) => {
            let s = if dqn::is_dqn_run(dir)? {
                dqn::evaluate_in(dir, a.episodes, &changes)?
            } else {
                ddpg::evaluate_in(dir, a.episodes, ddpg::EvalActor::Online, &changes)?
            };
            if !a.json {
                println!("{} (against): {}", dir.display(), eval_line(&s));
            }
            Some((dir, s))
        }
        None => None,
    };
    let source_lib = a.sources.as_deref().map(musclepat::harvest::PatternLibrary::load).transpose()?;
    for d in &dirs {
        let (kind, s, shares) = match &source_lib {
            Some(lib) => {
                if !dqn::is_dqn_run(d)? {
                    bail!(
                        "{}: --sources is for DQN agents (their decisions are library patterns)",
                        d.display()
                    );
                }
                let (s, used) = dqn::evaluate_usage(d, a.episodes, &changes, a.best)?;
                let used: Vec<(musclepat::harvest::Pattern, u64)> = used
                    .iter()
                    .map(|(x, n)| Ok((musclepat::harvest::binarize(x, lib.threshold())?, *n)))
                    .collect::<Result<_>>()?;
                (if a.best { "dqn-best" } else { "dqn" }, s, Some(lib.source_shares(&used)))
            }
            None => {
                let (kind, s) = evaluate(d)?;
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

fn cmd_env(c: EnvCmd) -> Result<()> {
    match c {
        EnvCmd::Info { env: name, obs } => {
            let e = env::make(&name, &obs.runner(0)?)?;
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
            actions_out,
            obs: obs_args,
        } => {
            let mut e = env::make(&name, &obs_args.runner(difficulty)?)?;
            let (rows, source) = match &actions {
                Some(p) => (read_number_rows(p)?, p.display().to_string()),
                None => (env::rollout::random_actions(&e.action_space(), seed, steps), "random policy".into()),
            };
            let r = env::rollout::rollout(e.as_mut(), seed, &rows, &source)?;
            let (text, taken) = (r.observations_csv(), r.actions_csv());
            write_atomic(&out, text.as_bytes())?;
            println!("wrote {}", out.display());
            if let Some(p) = actions_out {
                write_atomic(&p, taken.as_bytes())?;
                println!("wrote {}", p.display());
            }
        }
    }
    Ok(())
}

fn cmd_harvest(a: HarvestArgs) -> Result<()> {
    let (lib, timing) = if !a.from_actions.is_empty() {
        (harvest::harvest_actions(&a.from_actions, a.threshold)?, None)
    } else {
        if a.runs.is_empty() {
            bail!("harvest: give run folders, or --from-actions FILE.csv...");
        }
        let cfg = harvest::HarvestConfig {
            episodes: a.episodes,
            difficulty: a.difficulty,
            reset_noise_scale: a.reset_noise,
            threshold: a.threshold,
            threads: a.threads,
            per: a.per,
        };
        let h = harvest::harvest_runs(&a.runs, &cfg)?;
        (h.library.clone(), Some(h))
    };
    lib.save(&a.out)?;
    let st = lib.stats();
    if a.json {
        let mut v = serde_json::to_value(&st)?;
        v["out"] = a.out.display().to_string().into();
        if let Some(h) = &timing {
            v["wall_s"] = h.wall_s.into();
            v["actor_s"] = h.actor_s.into();
            v["env_s"] = h.env_s.into();
            v["count_s"] = h.count_s.into();
        }
        println!("{v}");
    } else {
        println!(
            "wrote {}: {} steps, {} unique patterns ({} folded, {} per leg), top 8 cover {:.1}%",
            a.out.display(),
            st.total_steps,
            st.unique,
            st.folded_unique,
            st.legs_unique,
            100.0 * st.top8_share
        );
        if let Some(h) = timing {
            let busy = (h.actor_s + h.env_s + h.count_s).max(1e-12);
            println!(
                "time: {:.2} s wall; of the busy time, actor {:.1}%, env {:.1}%, counting {:.2}% ({:.2} µs per step)",
                h.wall_s,
                100.0 * h.actor_s / busy,
                100.0 * h.env_s / busy,
                100.0 * h.count_s / busy,
                1e6 * h.count_s / h.steps.max(1) as f64
            );
        }
    }
    Ok(())
}

fn cmd_patterns(c: PatternsCmd) -> Result<()> {
    match c {
        PatternsCmd::Show {
            library,
            fold,
            legs,
            top,
            format,
        } => {
            let lib = PatternLibrary::load(&library)?;
            if lib.is_empty() {
                bail!("{}: the library is empty", library.display());
            }
            let view = if fold {
                View::Folded
            } else if legs {
                View::Legs
            } else {
                View::Raw
            };
            let rows: Vec<_> = lib.ranked(view).into_iter().take(top.unwrap_or(usize::MAX)).collect();
            print!("{}", harvest::table::render(&rows, format.into(), lib.is_partial())?);
        }
        PatternsCmd::Merge { libraries, out } => {
            let lib = harvest::merge_files(&libraries)?;
            lib.save(&out)?;
            println!(
                "wrote {}: {} libraries, {} steps, {} unique patterns",
                out.display(),
                libraries.len(),
                lib.total_steps(),
                lib.len()
            );
        }
        PatternsCmd::Stats {
            library,
            at_steps,
            per,
            json,
        } => {
            let lib = PatternLibrary::load(&library)?;
            let st = lib.stats();
            let at = at_steps
                .map(|n| lib.at_steps(n, per))
                .transpose()
                .with_context(|| format!("{}: --at-steps", library.display()))?;
            let per = lib.per_episode_stats();
            if json {
                println!("{}", harvest::table::stats_json(&st, per.as_ref(), at.as_ref())?);
            } else {
                print!("{}", harvest::table::stats_report(&st, per.as_ref(), at.as_ref()));
            }
        }
        PatternsCmd::Paper { out } => {
            let lib = harvest::paper_top8()?;
            lib.save(&out)?;
            println!("wrote {} (partial: the paper's top 8 of 214 patterns)", out.display());
        }
    }
    Ok(())
}

impl From<TableFormat> for harvest::table::Format {
    fn from(f: TableFormat) -> Self {
        match f {
            TableFormat::Md => Self::Markdown,
            TableFormat::Csv => Self::Csv,
            TableFormat::Json => Self::Json,
        }
    }
}

fn cmd_dqn(a: DqnArgs) -> Result<()> {
    let preset = a
        .run
        .preset
        .clone()
        .or_else(|| (a.env.as_deref() == Some("cartpole") && a.run.config.is_none()).then(|| "dqn-cartpole".to_string()));
    let mut cfg = match (&a.run.config, &preset) {
        (Some(p), _) => DqnTrainConfig::load(p)?,
        (None, Some(name)) => musclepat::presets::dqn(name)?,
        (None, None) => DqnTrainConfig::default(),
    };
    if let Some(e) = a.env {
        env::make(&e, &RunnerConfig::default())?;
        cfg.env = e;
    }
    if let Some(l) = a.library {
        cfg.library = Some(l);
    }
    if a.top.is_some() {
        cfg.top = a.top;
    }
    if let Some(x) = a.expansion {
        cfg.expansion = x;
    }
    if let Some(c) = a.init_critic {
        cfg.init_critic = Some(c);
    }
    if let Some(d) = a.demo {
        cfg.demo = Some(d);
    }
    if let Some(s) = a.run.steps {
        cfg.total_steps = s;
    }
    if let Some(d) = a.run.difficulty {
        cfg.runner.difficulty = d;
    }
    cfg.tensorboard &= !a.run.no_tensorboard;
    let cfg = cfg.with_overrides(&a.run.sets)?;
    for (seed, r) in dqn::train_many(&cfg, &a.run.seeds, &a.run.out, a.run.resume, true)? {
        println!(
            "seed {seed}: {} steps, {} episodes, {} actions, recent return {:.2}, {:.0} steps/s",
            r.steps, r.episodes, r.actions, r.recent_return, r.sps
        );
    }
    Ok(())
}

fn cmd_explore(a: ExploreArgs) -> Result<()> {
    let cfg = ddpg::ExploreConfig {
        library: a.library,
        top: a.top,
        expansion: harvest::Expansion::None,
        prob: a.prob,
        prob_final: a.prob_final,
        anneal_steps: a.anneal_steps.unwrap_or(a.steps),
        from_step: 0,
    };
    let start = if a.from_best {
        musclepat::explore::ExploreStart::Best
    } else {
        musclepat::explore::ExploreStart::Checkpoint
    };
    let mut sets = a.sets.clone();
    if a.no_tensorboard {
        sets.push("tensorboard=false".into());
    }
    for (dir, r) in musclepat::explore::explore(&a.run, &a.out, a.steps, &cfg, start, &sets, true)? {
        println!(
            "{}: {} steps, {} episodes, recent return {:.2}, {} library actions, {:.0} steps/s",
            dir.display(),
            r.steps,
            r.episodes,
            r.recent_return,
            r.library_actions,
            r.sps
        );
    }
    Ok(())
}

fn cmd_ladder(a: LadderArgs) -> Result<()> {
    let cfg = musclepat::ladder::LadderConfig {
        episodes: a.episodes,
        top: a.top,
        difficulty: a.difficulty,
        reset_noise_scale: a.reset_noise,
    };
    let mut dqns = Vec::new();
    for d in &a.dqn {
        dqns.extend(agent_dirs(d)?);
    }
    for agent in agent_dirs(&a.run)? {
        let rungs = musclepat::ladder::ladder(&agent, &a.library, &dqns, &cfg)?;
        if a.json {
            for r in &rungs {
                let mut v = serde_json::to_value(r)?;
                v["name"] = format!("ladder/{}", r.rung).into();
                v["value"] = r.stats.mean_distance.unwrap_or(r.stats.mean_return).into();
                v["unit"] = if r.stats.mean_distance.is_some() { "m" } else { "return" }.into();
                println!("{v}");
            }
        } else {
            println!(
                "ladder of {} over {}:\n{}",
                agent.display(),
                a.library.display(),
                musclepat::ladder::markdown(&rungs)
            );
        }
    }
    Ok(())
}

fn first_agent(run: &std::path::Path) -> Result<PathBuf> {
    Ok(agent_dirs(run)?.remove(0))
}

fn view_of(fold: bool, legs: bool) -> View {
    if fold {
        View::Folded
    } else if legs {
        View::Legs
    } else {
        View::Raw
    }
}

fn cmd_plot(c: PlotCmd) -> Result<()> {
    use musclepat::figures;
    let out = match c {
        PlotCmd::Pareto { library, fold, legs, out } => {
            figures::pareto::plot(&PatternLibrary::load(&library)?, view_of(fold, legs), &out)?;
            out
        }
        PlotCmd::Qrange { episode, library, out } => {
            let lib = PatternLibrary::load(&library)?;
            let t = figures::episode::trace(&first_agent(&episode.run)?, episode.seed, Some(&lib), false)
                .with_context(|| format!("library {}", library.display()))?;
            figures::qrange::plot(&t, &out)?;
            out
        }
        PlotCmd::Raster {
            episode,
            binary,
            library,
            steps,
            out,
        } => {
            let lib = library.as_ref().map(|l| PatternLibrary::load(l)).transpose()?;
            let t = figures::episode::trace(&first_agent(&episode.run)?, episode.seed, None, false)?;
            let opts = figures::raster::RasterOptions {
                binary: binary.then_some(0.5),
                max_steps: steps,
            };
            figures::raster::plot(&t, lib.as_ref(), &opts, &out)?;
            out
        }
        PlotCmd::Rarefaction { library, out } => {
            figures::rarefaction::plot(&PatternLibrary::load(&library)?, &out)?;
            out
        }
        PlotCmd::Curves { runs, out } => {
            figures::curves::plot(&runs, &out)?;
            out
        }
        PlotCmd::Table {
            library,
            fold,
            legs,
            top,
            out,
        } => {
            let (md, csv) = figures::table::write(&PatternLibrary::load(&library)?, view_of(fold, legs), top, &out)?;
            println!("wrote {}", csv.display());
            md
        }
        PlotCmd::Gait { episode, frames, out, gif } => {
            let t = figures::episode::trace(&first_agent(&episode.run)?, episode.seed, None, true)?;
            figures::gait::strip(&t, frames, &out)?;
            if let Some(g) = gif {
                figures::gait::gif(&t, 2, &g)?;
                println!("wrote {}", g.display());
            }
            out
        }
    };
    println!("wrote {}", out.display());
    Ok(())
}

fn cmd_ace(a: AceArgs) -> Result<()> {
    let cfg = dqn::ace::AceConfig {
        actors: a.actors,
        critics: a.critics,
        library: a.library.clone(),
        top: a.top,
        expansion: harvest::Expansion::None,
        episodes: a.episodes,
    };
    let (s, counts) = dqn::ace::evaluate_ace(&a.runs, &cfg)?;
    let name = format!("A{}C{}{}", a.actors, a.critics, if a.library.is_some() { "+library" } else { "" });
    if a.json {
        let mut v = serde_json::to_value(&s)?;
        v["name"] = name.into();
        v["value"] = s.mean_distance.unwrap_or(s.mean_return).into();
        v["unit"] = if s.mean_distance.is_some() { "m" } else { "return" }.into();
        v["choices"] = serde_json::to_value(&counts)?;
        println!("{v}");
    } else {
        println!(
            "{name}: {}; chosen: actor {} pattern {} mean {}",
            eval_line(&s),
            counts.actor,
            counts.pattern,
            counts.mean
        );
    }
    Ok(())
}

fn eval_line(s: &musclepat::run::EvalStats) -> String {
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

fn main() -> Result<()> {
    // `musclepat ... | head` ends quietly, as Unix tools do, instead of panicking on EPIPE.
    sigpipe::reset();
    musclepat::init_threads();
    match Cli::parse().cmd {
        Cmd::Train(a) => cmd_train(a),
        Cmd::Eval(a) => cmd_eval(a),
        Cmd::Env(c) => cmd_env(c),
        Cmd::Harvest(a) => cmd_harvest(a),
        Cmd::Patterns(c) => cmd_patterns(c),
        Cmd::Dqn(a) => cmd_dqn(a),
        Cmd::Ace(a) => cmd_ace(a),
        Cmd::Explore(a) => cmd_explore(a),
        Cmd::Ladder(a) => cmd_ladder(a),
        Cmd::Plot(c) => cmd_plot(c),
        Cmd::Pipeline {
            preset,
            out,
            no_tensorboard,
        } => {
            let mut cfg = musclepat::pipeline::PipelineConfig::shipped(&preset)?;
            cfg.train.tensorboard &= !no_tensorboard;
            cfg.dqn.tensorboard &= !no_tensorboard;
            let out = out.unwrap_or_else(|| PathBuf::from(format!("runs/{preset}-pipeline")));
            let report = musclepat::pipeline::run(&cfg, &out, true)?;
            println!("wrote {}", report.display());
            Ok(())
        }
    }
}
