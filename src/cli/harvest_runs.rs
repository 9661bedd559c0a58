//! `musclepat harvest`: count trained actors' (or recorded) patterns into a library.

use super::*;

#[derive(Args)]
pub(super) struct HarvestArgs {
    /// Run folders (or agent folders) of trained agents, any learner: DDPG (its actor's
    /// outputs), PPO (its greedy action), a DQN over a library (the patterns it chooses) or
    /// DecQN (its greedy bits); or each as `--run DIR`.
    runs: Vec<PathBuf>,
    /// A run or agent folder (repeatable), as the positional folders.
    #[arg(long = "run", value_name = "DIR")]
    run_flags: Vec<PathBuf>,
    /// CSV files of recorded excitations (18 numbers per row, one row per step) instead of runs.
    #[arg(long = "from-actions", num_args = 1.., conflicts_with_all = ["runs", "run_flags"])]
    from_actions: Vec<PathBuf>,
    /// Episodes per agent (fresh seeds, no exploration noise).
    #[arg(long, default_value_t = harvest::HarvestConfig::default().episodes)]
    episodes: usize,
    /// A 2017 round's conditions for the harvest episodes (`round2`: difficulty 2, 10
    /// obstacles).
    #[arg(long, value_enum, conflicts_with = "difficulty")]
    conditions: Option<musclepat::env::Conditions>,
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
    /// Decide every N env steps in place of each agent's own `action_repeat` (e.g. 2: every
    /// 20 ms instead of 40); recorded in the library's provenance.
    #[arg(long)]
    action_repeat: Option<usize>,
    /// Also write each episode's excitations (a CSV row of 18 per control step) to
    /// DIR/<agent>-ep<E>.csv: the sequences `python -m musclepat.opensim record` replays.
    #[arg(long, value_name = "DIR")]
    actions_out: Option<PathBuf>,
    /// Library file to write.
    #[arg(long)]
    out: PathBuf,
    /// Print the summary as one JSON object.
    #[arg(long)]
    json: bool,
}

pub(super) fn cmd_harvest(a: HarvestArgs) -> Result<()> {
    let (lib, timing) = if !a.from_actions.is_empty() {
        (harvest::harvest_actions(&a.from_actions, a.threshold)?, None)
    } else {
        let runs: Vec<PathBuf> = a.runs.iter().chain(&a.run_flags).cloned().collect();
        if runs.is_empty() {
            bail!("harvest: give run folders, or --from-actions FILE.csv...");
        }
        let cfg = harvest::HarvestConfig {
            episodes: a.episodes,
            conditions: a.conditions,
            difficulty: a.difficulty,
            reset_noise_scale: a.reset_noise,
            threshold: a.threshold,
            threads: a.threads,
            per: a.per,
            action_repeat: a.action_repeat,
            actions_out: a.actions_out.clone(),
        };
        let h = harvest::harvest_runs(&runs, &cfg, musclepat::agent::DOOR)?;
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
