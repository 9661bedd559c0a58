//! The ladder: one agent's policy evaluated rung by rung from continuous to discrete, so a
//! user sees where a gait is lost on the way to a pattern policy. A DDPG agent's rungs:
//!
//! 1. `continuous`: the actor's raw outputs.
//! 2. `binarized`: each output binarized at the library's threshold (the pattern the
//!    harvester counts).
//! 3. `nearest`: the library pattern nearest (Hamming) to the binarized output.
//! 4. `critic`: the agent's critic's greedy choice over the library, `argmax_p Q(s, p)`.
//! 5. `dqn` / `dqn-best`: DQN agents over a library (final and validation-kept weights);
//!    `decqn` / `decqn-best`: DecQN agents (every pattern theirs to choose).
//!
//! A PPO agent's (a Bernoulli policy is a pattern policy already): `sampled` (the policy's
//! draws, as in training; sampling seed 0), `greedy` (each muscle on where its logit is
//! positive: what `eval` and `harvest` run), `nearest` (the library pattern nearest the
//! greedy one), then the DQN rungs. It has no Q(s, a) critic, so no `critic` rung.
//!
//! Every agent comes in through the door ([`crate::agent`]); a DQN can head a ladder too
//! (`greedy`, `nearest`, `critic`). Every rung runs the same protocol ([`crate::run::evaluate_policy`]: deterministic,
//! the evaluation seeds, falls counted) on the agent's own env settings, and reports how often
//! its executed pattern equals the actor's binarized one.

use crate::actions::{LibraryQ, library_actions};
use crate::agent::{TrainedAgent, open_agent};
use crate::env::{ActionSpace, Env};
use crate::harvest::{Expansion, Pattern, PatternLibrary, binarize, nearest};
use crate::run::{EvalEnv, EvalStats, evaluate_policy};
use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One rung of the ladder.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Rung {
    /// `continuous`, `binarized`, `nearest`, `critic`, `dqn`, `dqn-best`, `decqn` or
    /// `decqn-best`.
    pub rung: String,
    /// The agent folder that acted.
    pub agent: String,
    /// The evaluation.
    pub stats: EvalStats,
    /// Fraction of decisions whose executed pattern equals the actor's binarized output
    /// (none for the continuous rung).
    pub agreement: Option<f64>,
}

/// Ladder settings.
#[derive(Debug, Clone)]
pub struct LadderConfig {
    /// Evaluation episodes per rung.
    pub episodes: usize,
    /// Only the library's `top` most frequent patterns (all: None).
    pub top: Option<usize>,
    /// A 2017 round's conditions (applied before `difficulty`).
    pub conditions: Option<crate::env::Conditions>,
    /// Runner difficulty (default: the agent's own).
    pub difficulty: Option<u32>,
    /// Perturbed starts of this scale for every rung (`eval --reset-noise`; default: the
    /// agent's own starts).
    pub reset_noise_scale: Option<f64>,
}

impl Default for LadderConfig {
    fn default() -> Self {
        Self {
            episodes: 10,
            top: None,
            conditions: None,
            difficulty: None,
            reset_noise_scale: None,
        }
    }
}

/// The rungs of `agent` (an agent folder, any learner: the rungs its policy has) over
/// `library`, then one or two rungs for each agent folder in `others` (a DQN or DecQN over the
/// library, say: its final weights, and its `best/` where it has one), named by its variant.
/// Rungs run in parallel, one per core.
pub fn ladder(agent: &Path, library: &Path, others: &[PathBuf], cfg: &LadderConfig) -> Result<Vec<Rung>> {
    let lib = PatternLibrary::load(library)?;
    let own = own_rungs(open_agent(agent, false)?.as_ref());
    let mut jobs: Vec<(String, PathBuf, bool)> = own.iter().map(|r| (r.to_string(), agent.to_path_buf(), false)).collect();
    for d in others {
        let variant = open_agent(d, false)?.variant();
        jobs.push((variant.to_string(), d.clone(), false));
        if crate::run::best_weights(d).is_some() {
            jobs.push((format!("{variant}-best"), d.clone(), true));
        }
    }
    crate::util::per_core(&jobs, |(rung, dir, best)| {
        rung_of(rung, agent, dir, *best, &lib, cfg).with_context(|| format!("ladder rung {rung} ({})", dir.display()))
    })
}

/// The rungs an agent's own policy has: `sampled` where it samples, `continuous` and
/// `binarized` for a continuous actor (else `greedy`), `nearest`, and `critic` where it has a
/// `Q(s, a)` network.
fn own_rungs(agent: &dyn TrainedAgent) -> Vec<&'static str> {
    let mut rungs = Vec::new();
    if agent.sampler().is_some() {
        rungs.push("sampled");
    }
    if agent.continuous_outputs() {
        rungs.extend(["continuous", "binarized"]);
    } else {
        rungs.push("greedy");
    }
    rungs.push("nearest");
    if agent.critic().and_then(|c| c.network()).is_some() {
        rungs.push("critic");
    }
    rungs
}

fn rung_of(rung: &str, agent_dir: &Path, dir: &Path, best: bool, lib: &PatternLibrary, cfg: &LadderConfig) -> Result<Rung> {
    let conditions = EvalEnv {
        conditions: cfg.conditions,
        reset_noise_scale: cfg.reset_noise_scale,
        difficulty: cfg.difficulty,
        ..Default::default()
    };
    let src = open_agent(agent_dir, false)?;
    // What the `continuous` or `greedy` rung executes; its binarization is the actor's pattern.
    let act = |o: &[f32]| Ok::<_, anyhow::Error>(src.decide(o)?.outputs);
    let threshold = lib.threshold();
    let patterns: Vec<Pattern> = lib.action_set(cfg.top, Expansion::None)?;
    let (mut same, mut decisions) = (0u64, 0u64);
    let mut count = |executed: &[f32], actor: Pattern| -> Result<()> {
        same += u64::from(binarize(executed, threshold)? == actor);
        decisions += 1;
        Ok(())
    };
    let own_env = || src.env().changed(&conditions)?.build();
    let stats = match rung {
        "continuous" | "greedy" => evaluate_policy(&mut own_env()?, cfg.episodes, act)?,
        "sampled" => {
            let sampler = src.require_sampler("the ladder's sampled rung")?;
            let mut rng = crate::util::rng(0, 0);
            evaluate_policy(&mut own_env()?, cfg.episodes, |o| {
                let a = sampler.act_sampled(o, &mut rng)?;
                count(&a, binarize(&act(o)?, threshold)?)?;
                Ok(a)
            })?
        }
        "binarized" | "nearest" | "critic" => {
            let mut env = own_env()?;
            let width = match env.action_space() {
                ActionSpace::Box { low, .. } => low.len(),
                ActionSpace::Discrete(_) => bail!("{}: a ladder needs a box of excitations", agent_dir.display()),
            };
            let set = library_actions(lib, width, cfg.top, Expansion::None)?;
            let critic = if rung == "critic" {
                let net = src
                    .require_critic("the ladder's critic rung")?
                    .network()
                    .with_context(|| format!("{}: its critic is no Q(s, a) network", agent_dir.display()))?;
                Some((net, LibraryQ::new(net, env.observation_size(), &set.critic_inputs)?))
            } else {
                None
            };
            evaluate_policy(&mut env, cfg.episodes, |o| {
                let bin = binarize(&act(o)?, threshold)?;
                let a = match (&critic, rung) {
                    (_, "binarized") => bin.excitations(),
                    (_, "nearest") => {
                        let (i, _) = nearest(&patterns, bin).context("empty library")?;
                        set.env_actions[i].clone()
                    }
                    (Some((net, lq)), _) => set.env_actions[lq.best(net, o)?.0].clone(),
                    (None, _) => unreachable!("the critic rung loads its critic"),
                };
                count(&a, bin)?;
                Ok(a)
            })?
        }
        _ => {
            let other = open_agent(dir, best)?;
            if other.env().runner.observation != src.env().runner.observation || other.env().action_repeat != src.env().action_repeat {
                bail!(
                    "{}: its observation or action repeat differs from {}'s",
                    dir.join("config.toml").display(),
                    agent_dir.join("config.toml").display()
                );
            }
            let mut env = other.env().changed(&conditions)?.build()?;
            evaluate_policy(&mut env, cfg.episodes, |o| {
                let bin = binarize(&act(o)?, threshold)?;
                let a = other.act(o)?;
                count(&a, bin)?;
                Ok(a)
            })?
        }
    };
    Ok(Rung {
        rung: rung.to_string(),
        agent: dir.display().to_string(),
        stats,
        agreement: (decisions > 0).then(|| same as f64 / decisions as f64),
    })
}

/// A ladder as a Markdown table (the pipeline report's section and `ladder`'s text output).
pub fn markdown(rungs: &[Rung]) -> String {
    let mut s = String::from(
        "| rung | agent | mean distance (m) | falls | episodes | same pattern as the binarized actor |\n|---|---|---:|---:|---:|---:|\n",
    );
    for r in rungs {
        s += &format!(
            "| {} | `{}` | {} | {} | {} | {} |\n",
            r.rung,
            r.agent,
            r.stats
                .mean_distance
                .map_or_else(|| format!("return {:.2}", r.stats.mean_return), |d| format!("{d:.2}")),
            r.stats.falls,
            r.stats.episodes,
            r.agreement.map_or("-".to_string(), |a| format!("{:.1}%", 100.0 * a))
        );
    }
    s
}
