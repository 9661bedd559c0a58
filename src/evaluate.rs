//! One evaluation entry for every agent folder, through the door ([`crate::agent`]): any
//! learner, final or validation-kept weights, under the agent's own conditions or changed ones;
//! the actions it executed; several agents with critics acting as one.
//!
//! ```
//! use musclepat::evaluate::{EvalOptions, evaluate};
//!
//! let opts = EvalOptions { episodes: 2, ..Default::default() };
//! let (kind, stats) = evaluate("agents/quick/seed_4".as_ref(), &opts)?;
//! assert_eq!((kind.as_str(), stats.episodes), ("ddpg", 2));
//! assert!(stats.mean_distance.unwrap() > 10.0);
//! # Ok::<(), anyhow::Error>(())
//! ```

use crate::agent::{Open, TrainedAgent, open_agent, open_agent_with};
use crate::env::{ActionSpace, Env};
use crate::run::{EvalEnv, EvalStats, evaluate_policy};
use crate::util::argmax;
use anyhow::{Result, bail};
use std::path::{Path, PathBuf};

/// How to evaluate an agent folder (the CLI's `eval` flags).
#[derive(Debug, Clone, Default)]
pub struct EvalOptions {
    /// Test episodes, on the evaluation seeds (validation never sees them).
    pub episodes: usize,
    /// The validation-kept weights (`best/`) instead of the final ones.
    pub best: bool,
    /// DDPG: act with the Polyak-averaged target actor (an error for every other learner).
    pub target_actor: bool,
    /// Changes to the agent's env (perturbed starts, difficulty, runner settings).
    pub env: EvalEnv,
}

impl EvalOptions {
    fn open(&self) -> Open {
        Open {
            best: self.best,
            target_actor: self.target_actor,
        }
    }

    /// The label `eval` gives an agent: its learner (`ddpg`, `dqn`, `ppo`), then `-best`
    /// and `-target` where they apply.
    pub fn label(&self, agent: &dyn TrainedAgent) -> String {
        format!(
            "{}{}{}",
            agent.learner(),
            if self.best { "-best" } else { "" },
            if self.target_actor { "-target" } else { "" }
        )
    }
}

/// Evaluate the agent in `dir`: its label ([`EvalOptions::label`]) and the statistics.
pub fn evaluate(dir: &Path, opts: &EvalOptions) -> Result<(String, EvalStats)> {
    let agent = open_agent_with(dir, &opts.open())?;
    let stats = evaluate_agent(agent.as_ref(), opts.episodes, &opts.env)?;
    Ok((opts.label(agent.as_ref()), stats))
}

/// Evaluate an opened agent (greedy) on its env changed by `changes`; a continuous actor's
/// saturation (outputs within 5% of a bound) is recorded.
pub fn evaluate_agent(agent: &dyn TrainedAgent, episodes: usize, changes: &EvalEnv) -> Result<EvalStats> {
    let mut env = agent.env().changed(changes)?.build()?;
    if !agent.continuous_outputs() {
        return evaluate_policy(&mut env, episodes, |o| agent.act(o));
    }
    let ActionSpace::Box { low, high } = env.action_space() else {
        bail!("{}: a continuous actor on discrete actions", agent.folder().display());
    };
    let (mut near, mut total) = (0u64, 0u64);
    let mut stats = evaluate_policy(&mut env, episodes, |o| {
        let d = agent.decide(o)?;
        for ((v, l), h) in d.outputs.iter().zip(&low).zip(&high) {
            let band = 0.05 * (h - l);
            near += u64::from(v - l <= band || h - v <= band);
        }
        total += d.outputs.len() as u64;
        Ok(d.action)
    })?;
    stats.saturation = Some(near as f64 / total.max(1) as f64);
    Ok(stats)
}

/// The actions an evaluation executed: `(excitations, decisions)` per action used.
pub type ActionUsage = Vec<(Vec<f32>, u64)>;

/// [`evaluate`] counting the decisions that executed each action, most used first (ties: an
/// agent with an action set in its order, others in order of first use).
pub fn evaluate_usage(dir: &Path, opts: &EvalOptions) -> Result<(String, EvalStats, ActionUsage)> {
    let agent = open_agent_with(dir, &opts.open())?;
    let mut env = agent.env().changed(&opts.env)?.build()?;
    let mut used: ActionUsage = agent
        .action_set()
        .map_or_else(Vec::new, |s| s.iter().map(|a| (a.clone(), 0)).collect());
    let stats = evaluate_policy(&mut env, opts.episodes, |o| {
        let d = agent.decide(o)?;
        match d.index {
            Some(i) => used[i].1 += 1,
            None => match used.iter_mut().find(|(a, _)| *a == d.action) {
                Some(u) => u.1 += 1,
                None => used.push((d.action.clone(), 1)),
            },
        }
        Ok(d.action)
    })?;
    used.retain(|u| u.1 > 0);
    used.sort_by_key(|u| std::cmp::Reverse(u.1));
    Ok((opts.label(agent.as_ref()), stats, used))
}

/// Several agents over one action set acting as one: each decision takes the action with the
/// highest mean `Q` over the members (final weights, or with `best` the kept ones). The first
/// member gives the env (changed by `changes`); every member needs a critic over its own
/// action set, the first's, and the first's physics, or the error names the member.
pub fn evaluate_ensemble(dirs: &[PathBuf], episodes: usize, changes: &EvalEnv, best: bool) -> Result<EvalStats> {
    let Some(first) = dirs.first() else {
        bail!("an ensemble needs at least one agent");
    };
    let members: Vec<Box<dyn TrainedAgent>> = dirs.iter().map(|d| open_agent(d, best)).collect::<Result<_>>()?;
    let lead = &members[0];
    let Some(actions) = lead.action_set() else {
        bail!(
            "{}: a {} agent has no action set; an ensemble's members are DQN agents over one library",
            first.display(),
            lead.variant()
        );
    };
    for (d, m) in dirs.iter().zip(&members) {
        m.require_critic("an ensemble")?;
        let Some(set) = m.action_set() else {
            bail!(
                "{}: a {} agent has no action set; an ensemble's members are DQN agents over one library",
                d.display(),
                m.variant()
            );
        };
        if set != actions {
            bail!(
                "{}: its action set ({} actions) differs from {}'s ({}); an ensemble shares one library",
                d.display(),
                set.len(),
                first.display(),
                actions.len()
            );
        }
        m.env().runner.check_same_physics(&lead.env().runner, &d.join("config.toml"))?;
    }
    let mut env = lead.env().changed(changes)?.build()?;
    let mut sum = vec![0f32; actions.len()];
    evaluate_policy(&mut env, episodes, |o| {
        sum.iter_mut().for_each(|s| *s = 0.0);
        for m in &members {
            let q = m.require_critic("an ensemble")?.q_values(o, None)?;
            sum.iter_mut().zip(&q).for_each(|(s, q)| *s += q);
        }
        Ok(actions[argmax(&sum)].clone())
    })
}
