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
//! Every rung runs the same protocol ([`crate::run::evaluate_policy`]: deterministic,
//! the evaluation seeds, falls counted) on the agent's own env settings, and reports how often
//! its executed pattern equals the actor's binarized one.

use crate::actions::{LibraryQ, library_actions};
use crate::ddpg::train::load_agent;
use crate::dqn;
use crate::env::wrappers::ActionRepeat;
use crate::env::{ActionSpace, Env};
use crate::harvest::{Expansion, Pattern, PatternLibrary, binarize, nearest};
use crate::run::{EvalEnv, EvalStats, evaluate_policy};
use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A rung's policy: the action the env gets per observation.
type Policy = Box<dyn Fn(&[f32]) -> Result<Vec<f32>>>;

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

/// The four DDPG rungs of `agent` (an agent folder) over `library`, then one or two rungs for
/// each DQN or DecQN agent folder in `dqns` (its final weights, and its `best/` where it has
/// one).
/// Rungs run in parallel, one per core.
pub fn ladder(agent: &Path, library: &Path, dqns: &[PathBuf], cfg: &LadderConfig) -> Result<Vec<Rung>> {
    let lib = PatternLibrary::load(library)?;
    let own: &[&str] = if crate::ppo::is_ppo_run(agent)? {
        &["sampled", "greedy", "nearest"]
    } else {
        &["continuous", "binarized", "nearest", "critic"]
    };
    let mut jobs: Vec<(&str, PathBuf)> = own.iter().copied().map(|r| (r, agent.to_path_buf())).collect();
    for d in dqns {
        if !dqn::is_dqn_run(d)? {
            bail!("{}: not a DQN agent folder (its config has no [dqn] table)", d.display());
        }
        let (last, kept) = if dqn::is_decoupled(d)? {
            ("decqn", "decqn-best")
        } else {
            ("dqn", "dqn-best")
        };
        jobs.push((last, d.clone()));
        if crate::run::best_weights(d).is_some() {
            jobs.push((kept, d.clone()));
        }
    }
    crate::util::per_core(&jobs, |(rung, dir)| {
        rung_of(rung, agent, dir, &lib, cfg).with_context(|| format!("ladder rung {rung} ({})", dir.display()))
    })
}

/// The agent a ladder starts from: its env, and its policy's action and pattern per observation.
struct Source {
    env: String,
    runner: crate::env::RunnerConfig,
    action_repeat: usize,
    /// The action the `continuous` (DDPG) or `greedy` (PPO) rung executes.
    act: Policy,
}

fn source_of(agent_dir: &Path, conditions: &EvalEnv) -> Result<Source> {
    if crate::ppo::is_ppo_run(agent_dir)? {
        let (agent, pcfg) = crate::ppo::load_agent(agent_dir, false)?;
        return Ok(Source {
            env: pcfg.env.clone(),
            runner: conditions.apply(&pcfg.runner)?,
            action_repeat: pcfg.action_repeat,
            act: Box::new(move |o| agent.act(o)),
        });
    }
    let (agent, tcfg) = load_agent(agent_dir)?;
    Ok(Source {
        env: tcfg.env.clone(),
        runner: conditions.apply(&tcfg.runner)?,
        action_repeat: tcfg.ddpg.action_repeat,
        act: Box::new(move |o| agent.act_continuous(o)),
    })
}

impl Source {
    /// A fresh env as the agent's, under the ladder's conditions.
    fn env(&self) -> Result<ActionRepeat> {
        Ok(ActionRepeat::new(crate::env::make(&self.env, &self.runner)?, self.action_repeat))
    }
}

fn rung_of(rung: &str, agent_dir: &Path, dir: &Path, lib: &PatternLibrary, cfg: &LadderConfig) -> Result<Rung> {
    let conditions = EvalEnv {
        conditions: cfg.conditions,
        reset_noise_scale: cfg.reset_noise_scale,
        difficulty: cfg.difficulty,
        ..Default::default()
    };
    let src = source_of(agent_dir, &conditions)?;
    let threshold = lib.threshold();
    let patterns: Vec<Pattern> = lib.action_set(cfg.top, Expansion::None)?;
    let (mut same, mut decisions) = (0u64, 0u64);
    let mut count = |executed: &[f32], actor: Pattern| -> Result<()> {
        same += u64::from(binarize(executed, threshold)? == actor);
        decisions += 1;
        Ok(())
    };
    let stats = match rung {
        "continuous" | "greedy" => {
            let mut env = src.env()?;
            evaluate_policy(&mut env, cfg.episodes, |o| (src.act)(o))?
        }
        "sampled" => {
            let (agent, _) = crate::ppo::load_agent(agent_dir, false)?;
            let mut env = src.env()?;
            let mut rng = crate::util::rng(0, 0);
            evaluate_policy(&mut env, cfg.episodes, |o| {
                let a = agent.act_sampled(o, &mut rng)?;
                count(&a, binarize(&(src.act)(o)?, threshold)?)?;
                Ok(a)
            })?
        }
        "binarized" | "nearest" | "critic" => {
            let mut env = src.env()?;
            let width = match env.action_space() {
                ActionSpace::Box { low, .. } => low.len(),
                ActionSpace::Discrete(_) => bail!("{}: a ladder needs a box of excitations", agent_dir.display()),
            };
            let set = library_actions(lib, width, cfg.top, Expansion::None)?;
            let critic = if rung == "critic" {
                let (agent, _) = load_agent(agent_dir)?;
                let lq = LibraryQ::new(&agent.critic, env.observation_size(), &set.critic_inputs)?;
                Some((agent, lq))
            } else {
                None
            };
            evaluate_policy(&mut env, cfg.episodes, |o| {
                let bin = binarize(&(src.act)(o)?, threshold)?;
                let a = match (&critic, rung) {
                    (_, "binarized") => bin.excitations(),
                    (_, "nearest") => {
                        let (i, _) = nearest(&patterns, bin).context("empty library")?;
                        set.env_actions[i].clone()
                    }
                    (Some((agent, lq)), _) => set.env_actions[lq.best(&agent.critic, o)?.0].clone(),
                    (None, _) => unreachable!("the critic rung loads its critic"),
                };
                count(&a, bin)?;
                Ok(a)
            })?
        }
        "dqn" | "dqn-best" | "decqn" | "decqn-best" => {
            let qcfg = dqn::DqnTrainConfig::load_saved(&dir.join("config.toml"))?;
            if qcfg.runner.observation != src.runner.observation || qcfg.dqn.action_repeat != src.action_repeat {
                bail!(
                    "{}: its observation or action repeat differs from {}'s",
                    dir.join("config.toml").display(),
                    agent_dir.join("config.toml").display()
                );
            }
            let best = rung.ends_with("-best");
            let mut qenv_cfg = qcfg.clone();
            qenv_cfg.runner = conditions.apply(&qcfg.runner)?;
            let mut env = dqn::build_env(&qenv_cfg)?;
            let policy: Policy = if rung.starts_with("decqn") {
                let (q, _) = dqn::decqn::load_agent(dir, best)?;
                let ends = dqn::decqn::bounds(&env, &qcfg)?;
                Box::new(move |o| Ok(ends.action(&q.act(o)?)))
            } else {
                let (mut q, _, qset) = dqn::load_agent(dir)?;
                if best {
                    q.load(&crate::run::best_weights(dir).context("no best weights")?, false)?;
                }
                Box::new(move |o| Ok(qset.env_actions[q.act(o)?].clone()))
            };
            evaluate_policy(&mut env, cfg.episodes, |o| {
                let bin = binarize(&(src.act)(o)?, threshold)?;
                let a = policy(o)?;
                count(&a, bin)?;
                Ok(a)
            })?
        }
        other => bail!("unknown rung {other}"),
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
