//! Action sets: the discrete actions a critic chooses among (a library's patterns, or a discrete
//! env's own actions), shared by critic-guided exploration, the DQN and ACE.

use serde::{Deserialize, Serialize};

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

/// How to widen a library's patterns into an action set (for critic-guided exploration and
/// the DQN; [`crate::harvest::PatternLibrary::action_set`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Expansion {
    /// The patterns as found.
    #[default]
    None,
    /// Plus every pattern's mirror.
    Mirrors,
    /// Every combination of a per-leg pattern (pooled over both legs) on each leg.
    LegProduct,
}
