//! Population-style restarts: an attempt that has not learned by a deadline starts over.
//!
//! DDPG on the runner either finds a gait in its first ~200k decisions or settles into
//! standing or falling forward, and which one is the seed's luck (docs/locomotion.md). A
//! restart gives the run's remaining budget to a fresh attempt, as population-based training
//! replaces a failing member, instead of spending it on an attempt that stands.

use serde::{Deserialize, Serialize};

/// When an attempt starts over (off by default).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RestartConfig {
    /// Agent steps into an attempt after which it is judged, at its next validation (0: never
    /// restart). Needs `eval_every > 0`.
    pub check_after: u64,
    /// The best validation score (mean distance on the runner, mean return elsewhere) an
    /// attempt must have reached by then to go on.
    pub min_score: f64,
    /// Attempts at most, the first one included; the last one is never restarted.
    pub max_attempts: u64,
}

impl Default for RestartConfig {
    fn default() -> Self {
        Self {
            check_after: 0,
            min_score: 0.0,
            max_attempts: 4,
        }
    }
}

/// Where the run's current attempt stands (saved in `state.json`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Attempt {
    /// 0 for the first attempt, then 1, 2, ...
    pub index: u64,
    /// The agent step it started at.
    pub start: u64,
    /// Its best validation score so far.
    pub best: Option<f64>,
}

impl Attempt {
    /// The first attempt before any validation: what a run without restarts keeps.
    pub fn is_initial(&self) -> bool {
        *self == Self::default()
    }
}

impl RestartConfig {
    /// Whether restarts are on.
    pub fn enabled(&self) -> bool {
        self.check_after > 0
    }

    /// Whether `attempt`, validated at `step`, starts over.
    pub fn should_restart(&self, attempt: &Attempt, step: u64) -> bool {
        self.enabled()
            && attempt.index + 1 < self.max_attempts
            && step - attempt.start >= self.check_after
            && attempt.best.is_none_or(|b| b < self.min_score)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn restarts_a_failing_attempt_after_its_deadline_only() {
        let r = RestartConfig {
            check_after: 100,
            min_score: 5.0,
            max_attempts: 3,
        };
        let failing = Attempt {
            index: 0,
            start: 0,
            best: Some(1.0),
        };
        assert!(!r.should_restart(&failing, 99), "before the deadline");
        assert!(r.should_restart(&failing, 100));
        let learning = Attempt {
            best: Some(5.0),
            ..failing
        };
        assert!(!r.should_restart(&learning, 500), "reached the score");
        let second = Attempt {
            index: 1,
            start: 100,
            best: None,
        };
        assert!(!r.should_restart(&second, 150), "its own deadline counts from its start");
        assert!(r.should_restart(&second, 200));
        let last = Attempt { index: 2, ..second };
        assert!(!r.should_restart(&last, 10_000), "the last attempt runs to the end");
        assert!(!RestartConfig::default().should_restart(&failing, 10_000), "off by default");
    }
}
