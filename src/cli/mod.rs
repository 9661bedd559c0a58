//! The command line: each command's arguments beside its handler, one file per command; this
//! file holds the command list, what several commands share, and the dispatch.

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use musclepat::ddpg::{self, TrainConfig};
use musclepat::dqn::{self, DqnTrainConfig};
use musclepat::env::{self, RunnerConfig};
use musclepat::harvest::{self, PatternLibrary, View};
use musclepat::run::agent_dirs;
use musclepat::util::{read_number_rows, write_atomic};
use std::path::PathBuf;

mod ace;
mod dqn_train;
mod env_tools;
mod eval;
mod explore;
mod harvest_runs;
mod ladder;
mod patterns;
mod plot;
mod ppo_train;
mod sac_train;
mod train;

use self::{
    ace::*, dqn_train::*, env_tools::*, eval::*, explore::*, harvest_runs::*, ladder::*, patterns::*, plot::*, ppo_train::*, sac_train::*,
    train::*,
};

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
    /// Train agents of the learner a preset or config names (DDPG when none does), one per
    /// seed, one per core; `dqn`, `ppo` and `sac` are its shorthands with their own flags.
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
    /// Train PPO agents (Bernoulli muscles, Gaussian or Beta excitations, categorical
    /// actions), one per seed, one per core.
    Ppo(PpoArgs),
    /// Train discrete SAC agents over a pattern library's patterns (or a discrete env's
    /// actions), one per seed, one per core.
    Sac(SacArgs),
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
        /// Every stage under a 2017 round's conditions (`round2`: difficulty 2, 10 obstacles;
        /// the report names them).
        #[arg(long, value_enum)]
        conditions: Option<musclepat::env::Conditions>,
    },
}

/// What `train` and `dqn` share: seeds, length, folder, config and overrides.
#[derive(Args)]
pub(super) struct RunArgs {
    /// Comma-separated seeds, one agent each.
    #[arg(long, default_value = "0", value_delimiter = ',')]
    seeds: Vec<u64>,
    /// Agent steps per agent (overrides the config).
    #[arg(long)]
    steps: Option<u64>,
    /// Run folder.
    #[arg(long)]
    out: PathBuf,
    /// TOML config file (`train`: a `TrainConfig`; `dqn`: a `DqnTrainConfig`; `ppo`: a
    /// `PpoTrainConfig`).
    #[arg(long, conflicts_with = "preset")]
    config: Option<PathBuf>,
    /// Named preset, compiled in from `presets/` (`MUSCLEPAT_PRESETS=DIR` reads
    /// `DIR/<name>.toml`); each command's help lists its own.
    #[arg(long)]
    preset: Option<String>,
    /// Overrides of the config's fields, `KEY=VALUE` as its TOML names them (repeatable).
    #[arg(long = "set")]
    sets: Vec<String>,
    /// Continue from the last checkpoint of each agent; with no `--config` or `--preset`, on
    /// the config the run saved.
    #[arg(long)]
    resume: bool,
    /// Runner difficulty (0, 1, 2).
    #[arg(long)]
    difficulty: Option<u32>,
    /// Train under a 2017 round's conditions (`round2`: difficulty 2, 10 obstacles), set in
    /// the config's `[runner]` before `--set`.
    #[arg(long, value_enum, conflicts_with = "difficulty")]
    conditions: Option<musclepat::env::Conditions>,
    /// No TensorBoard event file beside `train.csv` (as `--set tensorboard=false`).
    #[arg(long)]
    no_tensorboard: bool,
}

impl RunArgs {
    /// The flags every training command shares (`--steps`, `--difficulty`, `--conditions`,
    /// `--no-tensorboard`), written into a config's fields before its `--set` overrides.
    fn apply_to(&self, total_steps: &mut u64, runner: &mut RunnerConfig, tensorboard: &mut bool) {
        if let Some(s) = self.steps {
            *total_steps = s;
        }
        if let Some(d) = self.difficulty {
            runner.difficulty = d;
        }
        if let Some(c) = self.conditions {
            *runner = c.apply(runner);
        }
        *tensorboard &= !self.no_tensorboard;
    }

    /// The learner the run's config trains (its saved one on a bare `--resume`, `--config`'s
    /// or `--preset`'s), `None` when neither names one.
    fn learner(&self) -> Result<Option<String>> {
        use musclepat::agent::learner_of_config;
        if let Some(saved) = self.saved_config() {
            return learner_of_config(&musclepat::util::read_to_string(&saved)?, &saved.display().to_string()).map(Some);
        }
        if let Some(p) = &self.config {
            return learner_of_config(&musclepat::util::read_to_string(p)?, &p.display().to_string()).map(Some);
        }
        match &self.preset {
            Some(name) if let Some(study) = name.strip_prefix("pipeline-") => {
                bail!("preset {name:?} is a whole study: run `musclepat pipeline --preset {study}`")
            }
            Some(name) => {
                let (text, source) = musclepat::presets::text(name)?;
                learner_of_config(&text, &source).map(Some)
            }
            None => Ok(None),
        }
    }

    /// The config a bare `--resume` continues: the first seed's saved `config.toml` under
    /// `--out`, when neither `--config` nor `--preset` names another (`--set` still applies).
    fn saved_config(&self) -> Option<PathBuf> {
        let path = self.out.join(format!("seed_{}", self.seeds.first()?)).join("config.toml");
        (self.resume && self.config.is_none() && self.preset.is_none() && path.exists()).then_some(path)
    }
}

/// The path given positionally or by its flag (clap requires one of them; `flag` names it).
pub(super) fn one_path(positional: Option<PathBuf>, flag: Option<PathBuf>, name: &str) -> Result<PathBuf> {
    positional.or(flag).with_context(|| format!("give {name}"))
}

pub(super) fn first_agent(run: &std::path::Path) -> Result<PathBuf> {
    Ok(agent_dirs(run)?.remove(0))
}

/// Which view of a library a command shows: its patterns, mirror-folded, or per leg.
#[derive(Args)]
pub(super) struct ViewArgs {
    /// Fold each pattern with its mirror (legs swapped).
    #[arg(long, conflicts_with = "legs")]
    fold: bool,
    /// Per-leg (9-muscle) patterns, both legs pooled.
    #[arg(long)]
    legs: bool,
}

impl ViewArgs {
    pub(super) fn view(&self) -> View {
        if self.fold {
            View::Folded
        } else if self.legs {
            View::Legs
        } else {
            View::Raw
        }
    }
}

/// Parse the command line and run the command.
pub fn run() -> Result<()> {
    dispatch(Cli::parse().cmd)
}

/// Run a parsed command.
fn dispatch(cmd: Cmd) -> Result<()> {
    match cmd {
        Cmd::Train(a) => cmd_train(a),
        Cmd::Eval(a) => cmd_eval(a),
        Cmd::Env(c) => cmd_env(c),
        Cmd::Harvest(a) => cmd_harvest(a),
        Cmd::Patterns(c) => cmd_patterns(c),
        Cmd::Dqn(a) => cmd_dqn(a),
        Cmd::Ppo(a) => cmd_ppo(a),
        Cmd::Sac(a) => cmd_sac(a),
        Cmd::Ace(a) => cmd_ace(a),
        Cmd::Explore(a) => cmd_explore(a),
        Cmd::Ladder(a) => cmd_ladder(a),
        Cmd::Plot(c) => cmd_plot(c),
        Cmd::Pipeline {
            preset,
            out,
            no_tensorboard,
            conditions,
        } => {
            let mut cfg = musclepat::pipeline::PipelineConfig::shipped(&preset)?;
            if let Some(c) = conditions {
                cfg.train.runner = c.apply(&cfg.train.runner);
                cfg.dqn.runner = c.apply(&cfg.dqn.runner);
            }
            cfg.train.tensorboard &= !no_tensorboard;
            cfg.dqn.tensorboard &= !no_tensorboard;
            let out = out.unwrap_or_else(|| PathBuf::from(format!("runs/{preset}-pipeline")));
            let report = musclepat::pipeline::run(&cfg, &out, true)?;
            println!("wrote {}", report.display());
            Ok(())
        }
    }
}
