//! `musclepat sac`: discrete SAC agents over a pattern library (or a discrete env's actions).

use super::*;

#[derive(Args)]
#[command(
    mut_arg("preset", |a| a.help("No presets yet: give --config FILE or --set overrides")),
    mut_arg("steps", |a| a.help("Agent decisions per agent (overrides the config)")),
    after_help = "Examples:\n  musclepat sac --env cartpole --steps 20000 --out runs/sac-cartpole --set sac.learning_starts=1000\n  musclepat sac --env runner --library patterns/sprint-r2.json --top 214 --out runs/sac"
)]
pub(super) struct SacArgs {
    /// Environment: cartpole, or runner with `--library`.
    #[arg(long)]
    env: Option<String>,
    /// Pattern library whose patterns are the actions (the runner needs one).
    #[arg(long)]
    library: Option<PathBuf>,
    /// Only the library's K most frequent patterns.
    #[arg(long)]
    top: Option<usize>,
    #[command(flatten)]
    run: RunArgs,
}

pub(super) fn cmd_sac(a: SacArgs) -> Result<()> {
    if a.run.preset.is_some() {
        bail!("sac has no presets: give --config FILE (a SacTrainConfig) or --set overrides");
    }
    let mut cfg = match &a.run.config {
        _ if let Some(saved) = a.run.saved_config() => musclepat::sac::SacTrainConfig::load_saved(&saved)?,
        Some(p) => musclepat::sac::SacTrainConfig::load(p)?,
        None => musclepat::sac::SacTrainConfig::default(),
    };
    if let Some(e) = a.env {
        env::make(&e, &RunnerConfig::default())?;
        cfg.env = e;
    }
    if let Some(l) = a.library {
        PatternLibrary::load(&l)?;
        cfg.library = Some(l);
    }
    if a.top.is_some() {
        cfg.top = a.top;
    }
    a.run.apply_to(&mut cfg.total_steps, &mut cfg.runner, &mut cfg.tensorboard);
    let cfg = cfg.with_overrides(&a.run.sets)?;
    for (seed, r) in musclepat::sac::train_many(&cfg, &a.run.seeds, &a.run.out, a.run.resume, true)? {
        println!(
            "seed {seed}: {} decisions (each held {} env steps), {} episodes, {} actions, recent return {:.2}, {:.0} decisions/s",
            r.steps, cfg.sac.action_repeat, r.episodes, r.actions, r.recent_return, r.sps
        );
    }
    Ok(())
}
