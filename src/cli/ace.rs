//! `musclepat ace`: actor/critic ensembles over actor proposals and library patterns.

use super::*;

#[derive(Args)]
pub(super) struct AceArgs {
    /// Run or agent folders of trained DDPG agents, or PPO agents as actors (taken in order:
    /// the first K are the actors, the first M the critics).
    #[arg(required_unless_present = "run_flags", conflicts_with = "run_flags")]
    runs: Vec<PathBuf>,
    /// A run or agent folder (repeatable, in order), as the positional folders.
    #[arg(long = "run", value_name = "DIR")]
    run_flags: Vec<PathBuf>,
    /// Number of actors (the first K agents).
    #[arg(long, default_value_t = 1)]
    actors: usize,
    /// Number of critics (the first M agents).
    #[arg(long, default_value_t = 1)]
    critics: usize,
    /// Library whose patterns join the candidates.
    #[arg(long)]
    library: Option<PathBuf>,
    /// Only the K most frequent patterns.
    #[arg(long)]
    top: Option<usize>,
    /// Test episodes.
    #[arg(long, default_value_t = musclepat::run::EVAL_EPISODES)]
    episodes: usize,
    /// A 2017 round's conditions in place of the first agent's own (`round2`: difficulty 2, 10
    /// obstacles).
    #[arg(long, value_enum)]
    conditions: Option<musclepat::env::Conditions>,
    /// One JSON object.
    #[arg(long)]
    json: bool,
}

pub(super) fn cmd_ace(a: AceArgs) -> Result<()> {
    let cfg = musclepat::ace::AceConfig {
        actors: a.actors,
        critics: a.critics,
        library: a.library.clone(),
        top: a.top,
        expansion: harvest::Expansion::None,
        episodes: a.episodes,
        conditions: a.conditions,
    };
    let (s, counts) = musclepat::ace::evaluate_ace(if a.runs.is_empty() { &a.run_flags } else { &a.runs }, &cfg)?;
    let name = format!("A{}C{}{}", a.actors, a.critics, if a.library.is_some() { "+library" } else { "" });
    if a.json {
        let mut v = serde_json::to_value(&s)?;
        v["name"] = name.into();
        v["value"] = s.mean_distance.unwrap_or(s.mean_return).into();
        v["unit"] = if s.mean_distance.is_some() { "m" } else { "return" }.into();
        v["choices"] = serde_json::to_value(&counts)?;
        if let Some(c) = a.conditions {
            v["conditions"] = c.name().into();
        }
        println!("{v}");
    } else {
        println!(
            "{name}: {}; chosen: actor {} pattern {} mean {}",
            eval_line(&s),
            counts.actor,
            counts.pattern,
            counts.mean
        );
    }
    Ok(())
}
