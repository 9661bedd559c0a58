//! `musclepat explore`: critic-guided exploration of trained DDPG agents (scenario A).

use super::*;

#[derive(Args)]
pub(super) struct ExploreArgs {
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

pub(super) fn cmd_explore(a: ExploreArgs) -> Result<()> {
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
