//! ACE (actor-critic ensemble, the PKU team's method) generalised: at each step the candidates
//! are the proposals of one or more trained actors plus, optionally, the patterns of a library;
//! the score is the mean of one or more critics; the best candidate is executed.
//!
//! `A{k}C{m}` in the paper's table: `k` actors, `m` critics. With no critic the actors'
//! proposals are averaged (A1C0 is the plain actor). An actor may be a PPO agent (its greedy
//! action proposes); critics are DDPG agents', PPO having no Q(s, a).

use crate::actions::{LibraryQ, argmax, library_actions};
use crate::ddpg::train::{build_env, load_agent};
use crate::harvest::{Expansion, PatternLibrary};
use crate::nn::Mlp;
use crate::run::{EvalStats, agent_dirs, evaluate_policy};
use anyhow::{Result, bail};
use candle_core::{Device, Tensor};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// An actor whose proposal joins the candidates.
enum Proposer {
    /// A DDPG actor's output.
    Ddpg(Mlp),
    /// A PPO agent's greedy action (observations normalised inside).
    Ppo(Box<crate::ppo::PpoAgent>),
}

impl Proposer {
    fn propose(&self, obs: &[f32]) -> Result<Vec<f32>> {
        match self {
            Proposer::Ddpg(m) => m.forward_row(obs),
            Proposer::Ppo(a) => a.act(obs),
        }
    }
}

/// Candidates and critics for inference-time selection.
pub struct AceSelector {
    actors: Vec<Proposer>,
    critics: Vec<(Mlp, Option<LibraryQ>)>,
    patterns: Vec<Vec<f32>>,
    obs_dim: usize,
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
    /// `actors` from DDPG or PPO agent folders and `critics` from DDPG ones (any order; the
    /// same folder may give both), and the library's action set when given.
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
            let (proposer, (o, w)) = if crate::ppo::is_ppo_run(d)? {
                let (a, _) = crate::ppo::load_agent(d, false)?;
                let crate::env::ActionSpace::Box { low, .. } = &a.space else {
                    bail!(
                        "{}: an ACE actor proposes excitations; this PPO agent's actions are discrete",
                        d.display()
                    );
                };
                let dims = (a.obs_dim(), low.len());
                (Proposer::Ppo(Box::new(a)), dims)
            } else {
                let (a, _) = load_agent(d)?;
                let dims = (a.critic.in_dim() - a.actor.out_dim(), a.actor.out_dim());
                (Proposer::Ddpg(a.actor), dims)
            };
            if !act.is_empty() && (o, w) != (obs_dim, act_dim) {
                bail!(
                    "{}: observes {o} and acts on {w}, the first actor {obs_dim} and {act_dim}",
                    d.display()
                );
            }
            (obs_dim, act_dim) = (o, w);
            act.push(proposer);
        }
        let patterns = match library {
            Some((lib, top, exp)) => library_actions(lib, act_dim, top, exp)?.critic_inputs,
            None => Vec::new(),
        };
        let mut crit = Vec::new();
        for d in critics {
            if crate::ppo::is_ppo_run(d)? {
                bail!(
                    "{}: a PPO agent has no Q(s, a) critic; ACE's critics are DDPG agents (--critics counts the first)",
                    d.display()
                );
            }
            let (a, _) = load_agent(d)?;
            if a.critic.in_dim() != obs_dim + act_dim {
                bail!(
                    "{}: critic takes {} inputs, the actors' env {}",
                    d.display(),
                    a.critic.in_dim(),
                    obs_dim + act_dim
                );
            }
            let lq = if patterns.is_empty() {
                None
            } else {
                Some(LibraryQ::new(&a.critic, obs_dim, &patterns)?)
            };
            crit.push((a.critic, lq));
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
        let proposals: Vec<Vec<f32>> = self.actors.iter().map(|a| a.propose(obs)).collect::<Result<_>>()?;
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
        for (c, lq) in &self.critics {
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
    let first = first(&agents);
    let mut env = if crate::ppo::is_ppo_run(first)? {
        let (_, mut pcfg) = crate::ppo::load_agent(first, false)?;
        if let Some(c) = cfg.conditions {
            pcfg.runner = c.apply(&pcfg.runner);
        }
        crate::ppo::train::build_env(&pcfg)?
    } else {
        let (_, mut tcfg) = load_agent(first)?;
        if let Some(c) = cfg.conditions {
            tcfg.runner = c.apply(&tcfg.runner);
        }
        build_env(&tcfg)?
    };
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

fn first(v: &[PathBuf]) -> &Path {
    &v[0]
}
