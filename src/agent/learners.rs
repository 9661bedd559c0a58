//! Every learner, each a room of its own (`src/<name>/`): declared here beside its
//! registration, so a new learner touches the door in this one file. The crate root
//! re-exports them (`musclepat::ddpg`, `musclepat::ppo`, ...).

use crate::run::agent::Door;

#[path = "../ddpg/mod.rs"]
pub mod ddpg;
#[path = "../dqn/mod.rs"]
pub mod dqn;
#[path = "../ppo/mod.rs"]
pub mod ppo;
#[path = "../sac/mod.rs"]
pub mod sac;

/// Every learner: its `learner` key (also its config's table, `[ppo]` ...) and how a folder of
/// it opens. A new learner registers here.
pub(super) const LEARNERS: &[(&str, Door)] = &[
    ("ddpg", ddpg::trained::open),
    ("dqn", dqn::trained::open),
    ("ppo", ppo::trained::open),
    ("sac", sac::trained::open),
];
