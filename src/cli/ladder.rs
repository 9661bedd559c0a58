//! `musclepat ladder`: an agent evaluated rung by rung from continuous to discrete.

use super::*;

#[derive(Args)]
pub(super) struct LadderArgs {
    /// An agent folder of any learner (e.g. `runs/quick/seed_0/best`), or a run folder: a
    /// ladder per agent. Its rungs are those its policy has: a DDPG agent's continuous,
    /// binarized, nearest and critic; a PPO agent's sampled, greedy and nearest; a DQN's
    /// greedy, nearest and critic.
    #[arg(long)]
    run: PathBuf,
    /// Pattern library (its threshold binarizes; its patterns are the discrete rungs' actions).
    #[arg(long)]
    library: PathBuf,
    /// Only the library's K most frequent patterns.
    #[arg(long)]
    top: Option<usize>,
    /// Agent folders (or run folders) to add as the last rungs, each named by its learner: DQN
    /// or DecQN agents over the library, say.
    #[arg(long, num_args = 1..)]
    dqn: Vec<PathBuf>,
    /// Evaluation episodes per rung.
    #[arg(long, default_value_t = musclepat::run::EVAL_EPISODES)]
    episodes: usize,
    /// A 2017 round's conditions for every rung (`round2`: difficulty 2, 10 obstacles).
    #[arg(long, value_enum, conflicts_with = "difficulty")]
    conditions: Option<musclepat::env::Conditions>,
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

pub(super) fn cmd_ladder(a: LadderArgs) -> Result<()> {
    let cfg = musclepat::ladder::LadderConfig {
        episodes: a.episodes,
        top: a.top,
        conditions: a.conditions,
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
