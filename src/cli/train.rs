//! `musclepat train`: agents of the learner its preset or config names (DDPG when neither
//! does), one per seed; `dqn`, `ppo` and `sac` are its shorthands with their own flags.

use super::*;

#[derive(Args)]
#[command(
    mut_arg("preset", |a| a.help("Named preset: pendulum, quick, quick-binary, paper, sprint (DDPG); dqn-*, ppo-* train their learner (see `dqn --help`, `ppo --help`); MUSCLEPAT_PRESETS=DIR reads DIR/<name>.toml")),
    after_help = "Examples:\n  musclepat train --preset quick --seeds 0,1 --out runs/quick\n  musclepat train --preset ppo-runner --out runs/ppo   (the same as `musclepat ppo --preset ppo-runner`)\n  musclepat train --preset quick --out runs/quick --set ddpg.actor_lr=3e-4 --steps 200000\n\n--steps counts agent decisions for DDPG and DQN (one per action_repeat control steps), env steps for PPO."
)]
pub(super) struct TrainArgs {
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

pub(super) fn cmd_train(a: TrainArgs) -> Result<()> {
    // A preset or config knows its learner: `train --preset ppo-runner` is `ppo --preset
    // ppo-runner`, parsed again as that learner's own command (named by its `learner` key).
    if let Some(learner) = a.run.learner()?.filter(|l| l != "ddpg") {
        let known = musclepat::agent::learners();
        if !known.contains(&learner.as_str()) {
            bail!("learner = {learner:?}: must be one of {}", known.join(", "));
        }
        let mut args: Vec<std::ffi::OsString> = std::env::args_os().collect();
        if args.get(1).is_none_or(|c| c != "train") {
            bail!("train: a {learner} config needs `musclepat {learner}`");
        }
        args[1] = learner.into();
        return dispatch(Cli::parse_from(args).cmd);
    }
    let mut cfg = match (&a.run.config, &a.run.preset) {
        _ if let Some(saved) = a.run.saved_config() => TrainConfig::load_saved(&saved)?,
        (Some(p), _) => TrainConfig::load(p)?,
        (None, Some(name)) => musclepat::presets::train(name)?,
        (None, None) => TrainConfig::default(),
    };
    if let Some(e) = a.env {
        env::make(&e, &RunnerConfig::default())?; // validate the name early
        cfg.env = e;
    }
    a.run.apply_to(&mut cfg.total_steps, &mut cfg.runner, &mut cfg.tensorboard);
    if let Some(p) = a.init_from {
        cfg.init_from = Some(p);
    }
    let cfg = cfg.with_overrides(&a.run.sets)?;
    // Plain DDPG; a config with `explore.library` explores over it (scenario A) from the start.
    let res = if cfg.explore.library.is_some() {
        musclepat::explore::train_many(&cfg, &a.run.seeds, &a.run.out, a.run.resume, true)?
    } else {
        ddpg::train_many(&cfg, &a.run.seeds, &a.run.out, a.run.resume, true)?
    };
    for (seed, r) in res {
        println!(
            "seed {seed}: {} decisions (each held {} env steps), {} episodes, recent return {:.2}, {:.0} decisions/s",
            r.steps, cfg.ddpg.action_repeat, r.episodes, r.recent_return, r.sps
        );
    }
    Ok(())
}
