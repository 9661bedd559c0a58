//! `musclepat dqn`: DQN agents over a library (or a discrete env's actions), and DecQN.

use super::*;

#[derive(Args)]
#[command(
    mut_arg("preset", |a| a.help("Named preset: dqn-cartpole, dqn-quick, dqn-paper, dqn-quick-20ms, dqn-paper-20ms, dqn-scratch, dqn-scratch-paper, dqn-decqn; `--env cartpole` alone takes dqn-cartpole; MUSCLEPAT_PRESETS=DIR reads DIR/<name>.toml")),
    mut_arg("steps", |a| a.help("Agent decisions per agent (one per action_repeat control steps; overrides the config)")),
    after_help = "Examples:\n  musclepat dqn --env cartpole --out runs/dqn-cartpole\n  musclepat dqn --preset dqn-scratch --library patterns/paper-pipeline.json --top 214 --out runs/scratch\n  musclepat dqn --preset dqn-paper --demo agents/sprint/seed_0/best --library patterns/sprint-r2.json --out runs/demo --set dqn.lr=1e-4"
)]
pub(super) struct DqnArgs {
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

pub(super) fn cmd_dqn(a: DqnArgs) -> Result<()> {
    let preset = a
        .run
        .preset
        .clone()
        .or_else(|| (a.env.as_deref() == Some("cartpole") && a.run.config.is_none()).then(|| "dqn-cartpole".to_string()));
    let mut cfg = match (&a.run.config, &preset) {
        _ if let Some(saved) = a.run.saved_config() => DqnTrainConfig::load_saved(&saved)?,
        // Validated below, with the flags (`--demo`, `--library` ...) the file may rely on.
        (Some(p), _) => musclepat::util::read_config(p, "DQN config")?,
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
    a.run.apply_to(&mut cfg.total_steps, &mut cfg.runner, &mut cfg.tensorboard);
    let cfg = cfg.with_overrides(&a.run.sets).map_err(|e| match &a.run.config {
        Some(p) => anyhow::anyhow!("{} with the command's flags: {e:#}", p.display()),
        None => e,
    })?;
    for (seed, r) in dqn::train_many(&cfg, &a.run.seeds, &a.run.out, a.run.resume, true, musclepat::agent::DOOR)? {
        println!(
            "seed {seed}: {} decisions (each held {} env steps), {} episodes, {} actions, recent return {:.2}, {:.0} decisions/s",
            r.steps, cfg.dqn.action_repeat, r.episodes, r.actions, r.recent_return, r.sps
        );
    }
    Ok(())
}
