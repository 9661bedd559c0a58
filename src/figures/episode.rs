//! One recorded episode of a trained agent (DDPG, DQN or DecQN): what the figures of an
//! episode draw.

use crate::actions::LibraryQ;
use crate::ddpg::train::{build_env, load_agent};
use crate::dqn;
use crate::env::runner::Skeleton;
use crate::env::{Env, RunEnv};
use crate::harvest::PatternLibrary;
use crate::run::EVAL_SEED_BASE;
use anyhow::{Context, Result};
use std::path::Path;

/// An episode's actor outputs, critic values and (runner) poses.
#[derive(Debug, Clone)]
pub struct Trace {
    /// Actor output per decision.
    pub outputs: Vec<Vec<f32>>,
    /// `Q(s, a)` of the action taken, per decision (DDPG: `Q(s, actor(s))`).
    pub q_actor: Vec<f32>,
    /// `max_p Q(s, p)` over the library per decision (empty without a library).
    pub q_max: Vec<f32>,
    /// `min_p Q(s, p)`.
    pub q_min: Vec<f32>,
    /// Poses after every control step (runner only, when asked for).
    pub frames: Vec<Skeleton>,
    /// Action names.
    pub names: Vec<String>,
    /// Env steps each decision was held.
    pub action_repeat: usize,
    /// Episode return.
    pub ret: f64,
    /// Distance (runner).
    pub distance: Option<f64>,
}

/// One decision of a traced agent: the action, `Q` of it, and `(max, min)` of `Q` over the
/// library (when one is given).
type Decide<'a> = Box<dyn FnMut(&[f32]) -> Result<(Vec<f32>, f32, Option<(f32, f32)>)> + 'a>;

/// Run the agent in `dir` deterministically for one episode (seed `EVAL_SEED_BASE + seed`): a
/// DDPG agent (its actor, its critic's values), a DQN over a library (its greedy pattern, its
/// Q over its own action set) or DecQN (its greedy bits, its mean per-muscle Q; the range over
/// `library`'s patterns).
pub fn trace(dir: &Path, seed: u64, library: Option<&PatternLibrary>, frames: bool) -> Result<Trace> {
    let context = || format!("tracing an episode of {}", dir.display());
    if dqn::is_dqn_run(dir).with_context(context)? {
        return trace_dqn(dir, seed, library, frames).with_context(context);
    }
    let (agent, cfg) = load_agent(dir).with_context(context)?;
    let lq = match library {
        Some(lib) => {
            let set = crate::actions::library_actions(lib, agent.actor.out_dim(), None, crate::harvest::Expansion::None)?;
            Some(LibraryQ::new(
                &agent.critic,
                agent.critic.in_dim() - agent.actor.out_dim(),
                &set.critic_inputs,
            )?)
        }
        None => None,
    };
    let decide: Decide = Box::new(|obs| {
        let a = agent.act(obs)?;
        let q = agent.q(obs, &a)?;
        let range = match &lq {
            Some(lq) => Some(lq.q_range(&agent.critic, obs)?),
            None => None,
        };
        Ok((a, q, range))
    });
    let k = cfg.ddpg.action_repeat.max(1);
    if cfg.env == "runner" {
        return episode(decide, Episode::Runner(cfg.runner.clone()), k, seed, frames);
    }
    episode(decide, Episode::Env(Box::new(build_env(&cfg)?)), k, seed, frames)
}

/// [`trace`] of a DQN or DecQN agent folder.
fn trace_dqn(dir: &Path, seed: u64, library: Option<&PatternLibrary>, frames: bool) -> Result<Trace> {
    let cfg = dqn::DqnTrainConfig::load_saved(&dir.join("config.toml"))?;
    let env = dqn::build_env(&cfg)?;
    let k = cfg.dqn.action_repeat.max(1);
    let decide: Decide = if cfg.dqn.decoupled {
        let (agent, _) = dqn::decqn::load_agent(dir, false)?;
        let ends = dqn::decqn::bounds(&env, &cfg)?;
        let patterns: Vec<Vec<f32>> = match library {
            Some(lib) => lib
                .action_set(None, crate::harvest::Expansion::None)?
                .iter()
                .map(|p| p.excitations())
                .collect(),
            None => Vec::new(),
        };
        Box::new(move |obs| {
            let bits = agent.act(obs)?;
            let q = agent.q_patterns(obs, std::slice::from_ref(&bits))?[0];
            let range = if patterns.is_empty() {
                None
            } else {
                Some(crate::actions::range(&agent.q_patterns(obs, &patterns)?))
            };
            Ok((ends.action(&bits), q, range))
        })
    } else {
        let (agent, _, set) = dqn::load_agent(dir)?;
        Box::new(move |obs| {
            let q = agent.q_all(obs, 1, false)?;
            let i = crate::actions::argmax(&q);
            Ok((set.env_actions[i].clone(), q[i], Some(crate::actions::range(&q))))
        })
    };
    if cfg.env == "runner" {
        return episode(decide, Episode::Runner(cfg.runner.clone()), k, seed, frames);
    }
    episode(decide, Episode::Env(Box::new(env)), k, seed, frames)
}

/// Where a traced episode runs: the runner itself (not behind the Env trait, so the poses
/// can be read; the decision is held `k` steps here), or another env (its repeat inside).
enum Episode {
    Runner(crate::env::RunnerConfig),
    Env(Box<dyn Env>),
}

fn episode(mut decide: Decide, on: Episode, k: usize, seed: u64, frames: bool) -> Result<Trace> {
    let mut t = Trace {
        outputs: vec![],
        q_actor: vec![],
        q_max: vec![],
        q_min: vec![],
        frames: vec![],
        names: vec![],
        action_repeat: k,
        ret: 0.0,
        distance: None,
    };
    let mut record = |obs: &[f32], t: &mut Trace| -> Result<Vec<f32>> {
        let (a, q, range) = decide(obs)?;
        t.q_actor.push(q);
        if let Some((hi, lo)) = range {
            t.q_max.push(hi);
            t.q_min.push(lo);
        }
        t.outputs.push(a.clone());
        Ok(a)
    };
    match on {
        Episode::Runner(runner) => {
            let mut env = RunEnv::new(runner);
            t.names = env.action_names();
            let mut obs = env.reset(Some(EVAL_SEED_BASE + seed));
            if frames {
                t.frames.push(env.skeleton());
            }
            'episode: loop {
                let a = record(&obs, &mut t)?;
                for _ in 0..k {
                    let s = env.step(&a)?;
                    t.ret += s.reward;
                    t.distance = s.info.distance;
                    obs = s.observation;
                    if frames {
                        t.frames.push(env.skeleton());
                    }
                    if s.terminated || s.truncated {
                        break 'episode;
                    }
                }
            }
        }
        Episode::Env(mut env) => {
            t.names = env.action_names();
            let mut obs = env.reset(Some(EVAL_SEED_BASE + seed));
            loop {
                let a = record(&obs, &mut t)?;
                let s = env.step(&a)?;
                t.ret += s.reward;
                t.distance = s.info.distance;
                obs = s.observation;
                if s.terminated || s.truncated {
                    break;
                }
            }
        }
    }
    Ok(t)
}
