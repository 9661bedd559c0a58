//! `musclepat ppo`: PPO agents (categorical, Bernoulli, Gaussian or Beta policies).

use super::*;

#[derive(Args)]
#[command(
    mut_arg("preset", |a| a.help("Named preset: ppo-cartpole, ppo-pendulum, ppo-runner, ppo-race, ppo-sprint; `--env cartpole` / `--env pendulum` alone take theirs; MUSCLEPAT_PRESETS=DIR reads DIR/<name>.toml")),
    mut_arg("steps", |a| a.help("Env steps per agent (control steps of the env, each action held action_repeat of them; overrides the config)")),
    after_help = "Examples:\n  musclepat ppo --env cartpole --seeds 0,1 --out runs/ppo-cartpole\n  musclepat ppo --preset ppo-runner --out runs/ppo-runner\n  musclepat ppo --preset ppo-race --init-from runs/ppo-runner/seed_{seed}/best --out runs/ppo-race --set ppo.learning_rate=3e-5"
)]
pub(super) struct PpoArgs {
    /// Environment: cartpole, pendulum or runner.
    #[arg(long)]
    env: Option<String>,
    /// Start from this PPO agent folder's networks and observation normalisation
    /// (`init_from`; `{seed}` stands for each seed), e.g. `runs/ppo/seed_{seed}/best`.
    #[arg(long)]
    init_from: Option<PathBuf>,
    #[command(flatten)]
    run: RunArgs,
}

pub(super) fn cmd_ppo(a: PpoArgs) -> Result<()> {
    // `--env cartpole` and `--env pendulum` alone take their presets.
    let preset = a.run.preset.clone().or_else(|| match (a.env.as_deref(), &a.run.config) {
        (Some("cartpole"), None) => Some("ppo-cartpole".to_string()),
        (Some("pendulum"), None) => Some("ppo-pendulum".to_string()),
        _ => None,
    });
    let mut cfg = match (&a.run.config, &preset) {
        _ if let Some(saved) = a.run.saved_config() => musclepat::ppo::PpoTrainConfig::load_saved(&saved)?,
        (Some(p), _) => musclepat::ppo::PpoTrainConfig::load(p)?,
        (None, Some(name)) => musclepat::presets::ppo(name)?,
        (None, None) => musclepat::ppo::PpoTrainConfig::default(),
    };
    if let Some(e) = a.env {
        env::make(&e, &RunnerConfig::default())?;
        cfg.env = e;
    }
    a.run.apply_to(&mut cfg.total_steps, &mut cfg.runner, &mut cfg.tensorboard);
    if let Some(p) = a.init_from {
        cfg.init_from = Some(p);
    }
    let cfg = cfg.with_overrides(&a.run.sets)?;
    for (seed, r) in musclepat::ppo::train_many(&cfg, &a.run.seeds, &a.run.out, a.run.resume, true)? {
        println!(
            "seed {seed}: {} env steps (a decision every {}), {} episodes, {} updates, recent return {:.2}, {:.0} env steps/s",
            r.steps, cfg.action_repeat, r.episodes, r.updates, r.recent_return, r.sps
        );
    }
    Ok(())
}
