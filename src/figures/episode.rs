//! One recorded episode of a trained agent (any learner, through the door): what the figures
//! of an episode draw.

use crate::agent::open_agent;
use crate::env::runner::Skeleton;
use crate::env::{Env, RunEnv};
use crate::harvest::PatternLibrary;
use crate::run::EVAL_SEED_BASE;
use anyhow::{Context, Result};
use std::path::Path;

/// An episode's actor outputs, critic values and (runner) poses.
#[derive(Debug, Clone)]
pub struct Trace {
    /// The agent folder traced.
    pub agent: String,
    /// Its learner's variant (`ddpg`, `dqn`, `decqn`, `ppo`).
    pub variant: &'static str,
    /// Actor output per decision.
    pub outputs: Vec<Vec<f32>>,
    /// `Q(s, a)` of the action taken, per decision (DDPG: `Q(s, actor(s))`); empty for an
    /// agent without a critic (PPO).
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
type Decide<'a> = Box<dyn FnMut(&[f32]) -> Result<(Vec<f32>, Option<f32>, Option<(f32, f32)>)> + 'a>;

/// Run the agent in `dir` (any learner; its final weights, or `dir/best`'s as an agent
/// folder of its own) deterministically for one episode (seed `EVAL_SEED_BASE + seed`): its
/// greedy actions and, where it has a critic, `Q` of each and its range: over the agent's own
/// action set where it has one (a DQN), else over `library`'s patterns.
pub fn trace(dir: &Path, seed: u64, library: Option<&PatternLibrary>, frames: bool) -> Result<Trace> {
    let context = || format!("tracing an episode of {}", dir.display());
    let agent = open_agent(dir, false).with_context(context)?;
    let patterns: Option<Vec<Vec<f32>>> = library
        .map(|lib| {
            Ok::<_, anyhow::Error>(
                lib.action_set(None, crate::harvest::Expansion::None)?
                    .iter()
                    .map(|p| p.excitations())
                    .collect(),
            )
        })
        .transpose()?;
    let on = agent.env().clone();
    let decide: Decide = Box::new(|obs| {
        let d = agent.decide(obs)?;
        let Some(critic) = agent.critic() else {
            return Ok((d.action, None, None));
        };
        let q = critic.q_of(obs, &d)?;
        // An agent with an action set of its own (a DQN) is valued over it, others over the library.
        let range = match &patterns {
            _ if agent.action_set().is_some() => Some(crate::actions::range(&critic.q_values(obs, None)?)),
            Some(p) => Some(crate::actions::range(&critic.q_values(obs, Some(p))?)),
            None => None,
        };
        Ok((d.action, Some(q), range))
    });
    let k = on.action_repeat.max(1);
    let played = if on.env == "runner" {
        episode(decide, Episode::Runner(on.runner.clone()), k, seed, frames)
    } else {
        episode(decide, Episode::Env(Box::new(on.build()?)), k, seed, frames)
    };
    let mut t = played.with_context(context)?;
    t.agent = dir.display().to_string();
    t.variant = agent.variant();
    Ok(t)
}

/// Where a traced episode runs: the runner itself (not behind the Env trait, so the poses
/// can be read; the decision is held `k` steps here), or another env (its repeat inside).
enum Episode {
    Runner(crate::env::RunnerConfig),
    Env(Box<dyn Env>),
}

fn episode(mut decide: Decide, on: Episode, k: usize, seed: u64, frames: bool) -> Result<Trace> {
    let mut t = Trace {
        agent: String::new(),
        variant: "",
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
        t.q_actor.extend(q);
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
