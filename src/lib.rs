//! musclepat — discrete-action deep RL on emergent muscle-activation patterns.
//!
//! The pipeline (Melnik, Schilling and Ritter, NIPS 2017 *Learning to Run*):
//! env -> DDPG agents -> run directories -> harvester -> pattern library -> DQN -> figures.
//!
//! The runner is a Gymnasium-style env: 18 muscle excitations in, the 2017 observation out.
//!
//! ```
//! use musclepat::env::{Env, RunEnv, RunnerConfig};
//!
//! let mut env = RunEnv::new(RunnerConfig::default());
//! let obs = env.reset(Some(0));
//! assert_eq!(obs.len(), env.observation_size());
//! let step = env.step(&[0.0; 18])?;
//! assert!(!step.terminated);
//! assert_eq!(env.action_names().len(), 18);
//! # Ok::<(), anyhow::Error>(())
//! ```
#![warn(missing_docs)]

pub mod ace;
pub mod actions;
pub mod agent;
pub mod env;
pub mod evaluate;
pub mod explore;
pub mod figures;
pub mod harvest;
pub mod ladder;
pub mod nn;
pub mod pipeline;
pub mod presets;
pub mod run;
pub mod util;

// The learners are declared in the door (`agent/learners.rs`), where each registers.
pub use agent::learners::*;

/// Pin candle's matmul and elementwise pools to one thread per agent.
///
/// Small networks run fastest single-threaded (docs/results.md, "Measured"); the
/// parallelism we use is one agent (or one env worker) per core. Respects values already set.
pub fn init_threads() {
    for key in ["RAYON_NUM_THREADS", "CANDLE_NUM_THREADS"] {
        if std::env::var_os(key).is_none() {
            // SAFETY: called at start-up before any other thread reads the environment.
            unsafe { std::env::set_var(key, "1") };
        }
    }
}
