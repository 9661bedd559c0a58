//! Action sets and Q over them: the discrete actions a critic chooses among (a library's
//! patterns, or a discrete env's own actions), and `Q(s, a)` for the whole set at once
//! ([`LibraryQ`]). Shared by critic-guided exploration, the ladder, ACE, the figures and the
//! DQN.

mod fused;
mod kernel;
pub mod q;

pub use crate::util::argmax;
pub(crate) use fused::product;
pub use q::{LibraryQ, range};

use crate::harvest::{Expansion, PatternLibrary};
use anyhow::{Result, bail};

/// An action set: what the critic sees for each action and what the env is given.
#[derive(Debug, Clone)]
pub struct ActionSet {
    /// Critic inputs (patterns' excitations, or one-hot codes).
    pub critic_inputs: Vec<Vec<f32>>,
    /// Env actions.
    pub env_actions: Vec<Vec<f32>>,
    /// Names for logs and figures (pattern text, or `action_i`).
    pub names: Vec<String>,
}

impl ActionSet {
    /// A discrete env's `n` actions: one-hot critic inputs, the index as the env's action.
    pub fn one_hot(n: usize) -> Self {
        ActionSet {
            critic_inputs: (0..n).map(|i| (0..n).map(|j| if i == j { 1.0 } else { 0.0 }).collect()).collect(),
            env_actions: (0..n).map(|i| vec![i as f32]).collect(),
            names: (0..n).map(|i| format!("action_{i}")).collect(),
        }
    }
}

/// A library's action set for an env with `act_dim` actions.
pub fn library_actions(lib: &PatternLibrary, act_dim: usize, top: Option<usize>, expansion: Expansion) -> Result<ActionSet> {
    if lib.width() != act_dim {
        bail!("patterns have {} muscles, the env takes {act_dim} actions", lib.width());
    }
    let pats = lib.action_set(top, expansion)?;
    let ex: Vec<Vec<f32>> = pats.iter().map(|p| p.excitations()).collect();
    Ok(ActionSet {
        critic_inputs: ex.clone(),
        env_actions: ex,
        names: pats.iter().map(|p| p.to_string()).collect(),
    })
}
