//! `musclepat env`: the environment's tools (info, rollouts).

use super::*;

#[derive(Subcommand)]
pub(super) enum EnvCmd {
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
    /// Replay every rollout file of the original 2017 env in DIR (the format of
    /// `../shared/reference/opensim/`) and set the runner beside it: fall step, pelvis x and y,
    /// the six joint angles at 50 ms, 100 ms and the end, and each single muscle's own effect
    /// against its baseline (docs/runner.md, "Fidelity").
    Compare {
        /// Folder of rollout files (`*.json`).
        dir: PathBuf,
        /// One JSON object per measurement instead of the tables.
        #[arg(long)]
        json: bool,
        /// Runner settings (`--set runner.contact=rigid`; repeatable).
        #[arg(long = "set")]
        sets: Vec<String>,
    },
    /// Name the observation and action entries.
    Info {
        /// Environment name.
        #[arg(long)]
        env: String,
        #[command(flatten)]
        obs: ObsArgs,
        /// One JSON object: `env`, `observations` (names), `actions` (names, with `low` and
        /// `high` for a box or `discrete` for a discrete space).
        #[arg(long)]
        json: bool,
    },
}

/// The runner's settings for the env commands: its observation (`[runner.observation]` in a
/// training config) and any other `[runner]` setting by `--set`.
#[derive(clap::Args, Debug, Clone)]
pub(super) struct ObsArgs {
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

pub(super) fn cmd_env(c: EnvCmd) -> Result<()> {
    match c {
        EnvCmd::Info { env: name, obs, json } => {
            let e = env::make(&name, &obs.runner(0)?)?;
            let (obs_names, act_names) = (e.observation_names(), e.action_names());
            let space = match e.action_space() {
                env::ActionSpace::Box { low, high } => serde_json::json!({"low": low, "high": high}),
                env::ActionSpace::Discrete(n) => serde_json::json!({ "discrete": n }),
            };
            if json {
                let v = serde_json::json!({"env": e.name(), "observations": obs_names, "actions": {"names": act_names, "space": space}});
                println!("{v}");
                return Ok(());
            }
            let kind = match e.action_space() {
                env::ActionSpace::Box { .. } => "continuous",
                env::ActionSpace::Discrete(_) => "discrete",
            };
            println!(
                "{}: {} observations, {} {kind} actions\n",
                e.name(),
                obs_names.len(),
                act_names.len()
            );
            let w = obs_names.iter().chain(&act_names).map(String::len).max().unwrap_or(0).max(11);
            println!("{:>5}  observation", "index");
            for (i, n) in obs_names.iter().enumerate() {
                println!("{i:>5}  {n}");
            }
            println!();
            match e.action_space() {
                env::ActionSpace::Box { low, high } => {
                    println!("{:>5}  {:<w$}  range", "index", "action");
                    for (i, n) in act_names.iter().enumerate() {
                        println!("{i:>5}  {n:<w$}  {} to {}", low[i], high[i]);
                    }
                }
                env::ActionSpace::Discrete(_) => {
                    println!("{:>5}  action", "index");
                    for (i, n) in act_names.iter().enumerate() {
                        println!("{i:>5}  {n}");
                    }
                }
            }
        }
        EnvCmd::Compare { dir, json, sets } => {
            let cfg = ObsArgs {
                features: false,
                history: 0,
                sets,
            }
            .runner(0)?;
            let c = musclepat::env::runner::reference::compare_dir(&cfg, &dir)?;
            if json {
                for m in c.measurements() {
                    println!("{m}");
                }
            } else {
                print!("{}", c.table());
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
