//! The shared core of every learner: run folders and their layout, seeds, evaluation and
//! validation (`best/`), progress, action sets, and the off-policy loop every learner runs in. DDPG and DQN (and the stages after them) build on this;
//! it imports no learner.

pub mod agent;
pub mod eval;
pub mod expansion;
pub mod folder;
pub mod offpolicy;
pub mod progress;
pub mod replay;
pub mod restart;
pub mod resume;
pub mod schedule;
pub mod stall;
pub mod stats;
pub mod sum_tree;
pub mod tensorboard;

pub use eval::{
    EVAL_EPISODES, EVAL_SEED_BASE, EvalEnv, EvalStats, VALIDATION_SEED_BASE, check_schedule, evaluate_policy, evaluate_policy_from,
    record_validation, validation_row, validation_score,
};
pub use expansion::Expansion;
pub use folder::{
    agent_dirs, best_weights, ckpt_dir, config_has_table, ensure_total_covers_checkpoint, kept_agent, load_saved_config,
    recover_agent_folder, seed_path,
};
pub use progress::{progress_bar, progress_visible};
pub use replay::{Batch, ReplayBuffer};
pub use restart::{Attempt, RestartConfig, Verdict};
pub use resume::resumable;
pub use schedule::Schedule;
pub use stall::StallConfig;

/// Seed of the env for a given training episode (so a resumed run meets the same episodes).
pub fn episode_seed(seed: u64, episode: u64) -> u64 {
    seed.wrapping_mul(1_000_003).wrapping_add(episode)
}
