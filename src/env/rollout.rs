//! Replaying actions through an env (`musclepat env rollout`): every observation, reward and
//! end flag, as CSV.

use super::{ActionSpace, Env};
use crate::util::rng;
use anyhow::{Context, Result};
use rand::Rng as _;

/// A replayed episode.
#[derive(Debug, Clone, PartialEq)]
pub struct Rollout {
    /// Names of the observation entries.
    pub observation_names: Vec<String>,
    /// The reset observation, then one per step.
    pub observations: Vec<Vec<f32>>,
    /// Per step: the action taken, the reward, terminated, truncated.
    pub steps: Vec<(Vec<f32>, f64, bool, bool)>,
}

/// `steps` uniform random actions of `space` from `seed` (the CLI's random policy).
pub fn random_actions(space: &ActionSpace, seed: u64, steps: usize) -> Vec<Vec<f32>> {
    let mut r = rng(seed, 7);
    (0..steps)
        .map(|_| match space {
            ActionSpace::Box { low, high } => low.iter().zip(high).map(|(l, h)| r.random_range(*l..=*h)).collect(),
            ActionSpace::Discrete(n) => vec![r.random_range(0..*n) as f32],
        })
        .collect()
}

/// Reset `env` with `seed` and take `actions` in turn until the episode ends; `source` names
/// the actions in errors (e.g. their file).
pub fn rollout(env: &mut dyn Env, seed: u64, actions: &[Vec<f32>], source: &str) -> Result<Rollout> {
    let mut out = Rollout {
        observation_names: env.observation_names(),
        observations: vec![env.reset(Some(seed))],
        steps: Vec::new(),
    };
    for (i, a) in actions.iter().enumerate() {
        let s = env.step(a).with_context(|| format!("{source}: row {}", i + 1))?;
        out.observations.push(s.observation);
        out.steps.push((a.clone(), s.reward, s.terminated, s.truncated));
        if s.terminated || s.truncated {
            break;
        }
    }
    Ok(out)
}

fn row(v: &[f32]) -> String {
    v.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(",")
}

impl Rollout {
    /// `step,<observation names>,reward,terminated,truncated`, one row per observation (floats
    /// in their shortest exact form).
    pub fn observations_csv(&self) -> String {
        let mut text = format!("step,{},reward,terminated,truncated\n", self.observation_names.join(","));
        text += &format!("0,{},,,\n", row(&self.observations[0]));
        for (i, (o, (_, r, te, tr))) in self.observations[1..].iter().zip(&self.steps).enumerate() {
            text += &format!("{},{},{r},{},{}\n", i + 1, row(o), u8::from(*te), u8::from(*tr));
        }
        text
    }

    /// The actions taken, one row per step (as `harvest --from-actions` reads them).
    pub fn actions_csv(&self) -> String {
        self.steps.iter().map(|(a, ..)| row(a) + "\n").collect()
    }
}
