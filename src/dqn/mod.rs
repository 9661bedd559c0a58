//! dqn
