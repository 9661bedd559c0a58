//! One recorded episode of a trained DDPG agent: what the figures of an episode draw.

use crate::actions::LibraryQ;
use crate::ddpg::train::{build_env, load_agent};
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
    /// `Q(s, actor(s))` per decision.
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

/// Run the agent in `dir` deterministically for one episode (seed `EVAL_SEED_BASE + seed`).
pub fn trace(dir: &Path, seed: u64, library: Option<&PatternLibrary>, frames: bool) -> Result<Trace> {
    let (agent, cfg) = load_agent(dir).with_context(|| format!("tracing an episode of {}", dir.display()))?;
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
    let k = cfg.ddpg.action_repeat.max(1);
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
    let record = |obs: &[f32], t: &mut Trace| -> Result<Vec<f32>> {
        let a = agent.act(obs)?;
        t.q_actor.push(agent.q(obs, &a)?);
        if let Some(lq) = &lq {
            let (hi, lo) = lq.q_range(&agent.critic, obs)?;
            t.q_max.push(hi);
            t.q_min.push(lo);
        }
        t.outputs.push(a.clone());
        Ok(a)
    };
    if cfg.env == "runner" {
        // The runner itself (not behind the Env trait) so the poses can be read.
        let mut env = RunEnv::new(cfg.runner.clone());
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
    } else {
        let mut env = build_env(&cfg)?;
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
    Ok(t)
}
