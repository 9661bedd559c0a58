//! `musclepat train`: DDPG agents, one per seed.

use super::*;

#[derive(Args)]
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
            "seed {seed}: {} steps, {} episodes, recent return {:.2}, {:.0} steps/s",
            r.steps, r.episodes, r.recent_return, r.sps
        );
    }
    Ok(())
}
