//! ACE (actor-critic ensemble, the PKU team's method) generalised: at each step the candidates
//! are the proposals of one or more trained actors plus, optionally, the patterns of a library;
//! the score is the mean of one or more critics; the best candidate is executed.
//!
//! `A{k}C{m}` in the paper's table: `k` actors, `m` critics. With no critic the actors'
//! proposals are averaged (A1C0 is the plain actor). Agents come in through the door: an actor
//! is any agent acting on excitations (a PPO agent's greedy action proposes); a critic is any
//! agent with a `Q(s, a)` network (DDPG; PPO has none).

use crate::actions::{LibraryQ, argmax, library_actions};
use crate::agent::{TrainedAgent, open_agent};
use crate::env::{ActionSpace, Env};
use crate::harvest::{Expansion, PatternLibrary};
use crate::nn::Mlp;
use crate::run::{EvalEnv, EvalStats, agent_dirs, evaluate_policy};
use anyhow::{Context, Result, bail};
use candle_core::{Device, Tensor};
use serde::Serialize;
use std::path::PathBuf;

/// Candidates and critics for inference-time selection.
pub struct AceSelector {
    /// Agents whose greedy outputs propose (a DDPG actor's raw outputs, a PPO agent's action).
    actors: Vec<Box<dyn TrainedAgent>>,
    critics: Vec<(Box<dyn TrainedAgent>, Option<LibraryQ>)>,
    patterns: Vec<Vec<f32>>,
    obs_dim: usize,
}

/// A critic agent's `[s, a]` network (checked when the selector was made).
fn network(agent: &dyn TrainedAgent) -> Result<&Mlp> {
    agent.critic().and_then(|c| c.network()).with_context(|| {
        format!(
            "{}: a {} agent has no Q(s, a) critic network; ACE's critics are DDPG agents (--critics counts the first)",
            agent.folder().display(),
            agent.variant()
        )
    })
}

/// Which candidate won a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Choice {
    /// Average of the actors (no critic).
    Mean,
    /// Actor `i`'s proposal.
    Actor(usize),
    /// Library pattern `i`.
    Pattern(usize),
}

/// Counts of the winning candidates over an evaluation.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ChoiceCounts {
    /// Steps won by an actor's proposal.
    pub actor: u64,
    /// Steps won by a library pattern.
    pub pattern: u64,
    /// Steps where the actors were averaged.
    pub mean: u64,
}

impl AceSelector {
    /// `actors` from agent folders whose actions are excitations (DDPG, PPO) and `critics` from
    /// agents with a `Q(s, a)` network (DDPG; any order; the same folder may give both), and
    /// the library's action set when given.
    pub fn from_agents(
        actors: &[PathBuf],
        critics: &[PathBuf],
        library: Option<(&PatternLibrary, Option<usize>, Expansion)>,
    ) -> Result<Self> {
        if actors.is_empty() {
            bail!("ACE needs at least one actor");
        }
        if library.is_some() && critics.is_empty() {
            bail!("ACE: choosing among library patterns needs at least one critic");
        }
        let mut act = Vec::new();
        let mut obs_dim = 0;
        let mut act_dim = 0;
        for d in actors {
            let agent = open_agent(d, false)?;
            let env = agent.env().build()?;
            let ActionSpace::Box { low, .. } = env.action_space() else {
                bail!(
                    "{}: an ACE actor proposes excitations; this {} agent's actions are discrete",
                    d.display(),
                    agent.variant()
                );
            };
            let (o, w) = (env.observation_size(), low.len());
            if !act.is_empty() && (o, w) != (obs_dim, act_dim) {
                bail!(
                    "{}: observes {o} and acts on {w}, the first actor {obs_dim} and {act_dim}",
                    d.display()
                );
            }
            (obs_dim, act_dim) = (o, w);
            act.push(agent);
        }
        let patterns = match library {
            Some((lib, top, exp)) => library_actions(lib, act_dim, top, exp)?.critic_inputs,
            None => Vec::new(),
        };
        let mut crit = Vec::new();
        for d in critics {
            let agent = open_agent(d, false)?;
            let net = network(agent.as_ref())?;
            if net.in_dim() != obs_dim + act_dim {
                bail!(
                    "{}: critic takes {} inputs, the actors' env {}",
                    d.display(),
                    net.in_dim(),
                    obs_dim + act_dim
                );
            }
            let lq = if patterns.is_empty() {
                None
            } else {
                Some(LibraryQ::new(net, obs_dim, &patterns)?)
            };
            crit.push((agent, lq));
        }
        Ok(Self {
            actors: act,
            critics: crit,
            patterns,
            obs_dim,
        })
    }

    /// The action for one observation and which candidate it was.
    pub fn select(&self, obs: &[f32]) -> Result<(Vec<f32>, Choice)> {
        let proposals: Vec<Vec<f32>> = self.actors.iter().map(|a| Ok(a.decide(obs)?.outputs)).collect::<Result<_>>()?;
        if self.critics.is_empty() {
            if proposals.len() == 1 {
                return Ok((proposals[0].clone(), Choice::Actor(0)));
            }
            let n = proposals.len() as f32;
            let mean = (0..proposals[0].len())
                .map(|j| proposals.iter().map(|p| p[j]).sum::<f32>() / n)
                .collect();
            return Ok((mean, Choice::Mean));
        }
        let x = Tensor::from_slice(obs, (1, self.obs_dim), &Device::Cpu)?;
        let k = proposals.len();
        let pa: Vec<f32> = proposals.iter().flatten().copied().collect();
        let pa = Tensor::from_vec(pa, (k, proposals[0].len()), &Device::Cpu)?;
        let xs = x.broadcast_as((k, self.obs_dim))?;
        let mut score = vec![0.0f32; k + self.patterns.len()];
        for (agent, lq) in &self.critics {
            let c = network(agent.as_ref())?;
            let q_act: Vec<f32> = c.forward_detached(&Tensor::cat(&[&xs, &pa], 1)?)?.flatten_all()?.to_vec1()?;
            for (s, q) in score.iter_mut().zip(q_act) {
                *s += q;
            }
            if let Some(lq) = lq {
                let q_lib: Vec<f32> = lq.q(c, &x)?.flatten_all()?.to_vec1()?;
                for (s, q) in score[k..].iter_mut().zip(q_lib) {
                    *s += q;
                }
            }
        }
        let best = argmax(&score);
        Ok(if best < k {
            (proposals[best].clone(), Choice::Actor(best))
        } else {
            (self.patterns[best - k].clone(), Choice::Pattern(best - k))
        })
    }
}

/// Settings of an ACE evaluation from a set of runs.
#[derive(Debug, Clone)]
pub struct AceConfig {
    /// Actors: the first `actors` agents of the runs.
    pub actors: usize,
    /// Critics: the first `critics` agents of the runs.
    pub critics: usize,
    /// Library whose patterns join the candidates.
    pub library: Option<PathBuf>,
    /// Only its `top` patterns.
    pub top: Option<usize>,
    /// Library widening.
    pub expansion: Expansion,
    /// Test episodes.
    pub episodes: usize,
    /// A 2017 round's conditions in place of the first agent's own runner settings.
    pub conditions: Option<crate::env::Conditions>,
}

/// Evaluate `A{actors}C{critics}` (optionally with a library) on the env of the first agent
/// (under `conditions` when set).
pub fn evaluate_ace(runs: &[PathBuf], cfg: &AceConfig) -> Result<(EvalStats, ChoiceCounts)> {
    let mut agents = Vec::new();
    for r in runs {
        agents.extend(agent_dirs(r)?);
    }
    if cfg.actors == 0 || cfg.actors > agents.len() || cfg.critics > agents.len() {
        bail!("ACE A{}C{}: the runs hold {} agents", cfg.actors, cfg.critics, agents.len());
    }
    let lib = match &cfg.library {
        Some(p) => Some(PatternLibrary::load(p)?),
        None => None,
    };
    let sel = AceSelector::from_agents(
        &agents[..cfg.actors],
        &agents[..cfg.critics],
        lib.as_ref().map(|l| (l, cfg.top, cfg.expansion)),
    )?;
    let changes = EvalEnv {
        conditions: cfg.conditions,
        ..Default::default()
    };
    let mut env = sel.actors[0].env().changed(&changes)?.build()?;
    let mut counts = ChoiceCounts::default();
    let stats = evaluate_policy(&mut env, cfg.episodes, |o| {
        let (a, c) = sel.select(o)?;
        match c {
            Choice::Actor(_) => counts.actor += 1,
            Choice::Pattern(_) => counts.pattern += 1,
            Choice::Mean => counts.mean += 1,
        }
        Ok(a)
    })?;
    Ok((stats, counts))
}
