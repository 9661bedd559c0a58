//! How a library's patterns are widened into an action set: a setting of exploration and the
//! DQN (below both, so their configs can hold it).

use serde::{Deserialize, Serialize};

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
