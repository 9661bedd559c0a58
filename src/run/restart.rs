//! Population-style restarts: an attempt that has not begun to learn by a deadline starts over.
//!
//! DDPG on the runner either finds a gait in its first ~50k decisions or settles into
//! standing or falling forward, and which one is the seed's luck (docs/locomotion.md). A
//! restart gives the run's remaining budget to a fresh attempt, as population-based training
//! replaces a failing member, instead of spending it on an attempt that stands. The attempt is
//! judged on its noisy training episodes, where a gait shows up before the deterministic
//! policy validates it, and optionally again on validation, later, which catches an attempt
//! that passed the first check and then stood.

use serde::{Deserialize, Serialize};

/// When an attempt starts over (off by default).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RestartConfig {
    /// Agent steps into an attempt after which it is judged, once, at the next episode end
    /// (0: never restart).
    pub check_after: u64,
    /// The judged episodes: those ending in the last `window` agent steps before the check. Range: >= 1 when check_after > 0.
    pub window: u64,
    /// The mean score (distance on the runner, return elsewhere) of the judged training
    /// episodes that an attempt needs to go on. Range: finite.
    pub min_score: f64,
    /// Attempts at most, the first one included; the last one is never restarted. Range: >= 1.
    pub max_attempts: u64,
    /// A second deadline, on validation: from this many agent steps into an attempt, each
    /// validation restarts it while its best validation score is below `validate_min`, which
    /// catches an attempt that passed the first check and then stood (0: off).
    pub validate_after: u64,
    /// The best validation score an attempt needs by `validate_after`. Range: finite.
    pub validate_min: f64,
}

impl Default for RestartConfig {
    fn default() -> Self {
        Self {
            check_after: 0,
            window: 20_000,
            min_score: 0.0,
            max_attempts: 4,
            validate_after: 0,
            validate_min: 0.0,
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
    /// Sum and count of the judged episodes' scores so far.
    pub sum: f64,
    /// See `sum`.
    pub count: u64,
    /// It was judged and went on.
    pub passed: bool,
    /// Its best validation score so far (tracked while `validate_after` is on).
    #[serde(default)]
    pub best_validation: Option<f64>,
}

/// What [`RestartConfig::judge`] decided at an episode end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// Not judged now.
    Wait,
    /// Judged, and it goes on to the end of the run.
    Pass,
    /// Judged, and it starts over; the mean score it had (None: no episode ended in the window).
    Restart(Option<f64>),
}

impl Attempt {
    /// The first attempt before any episode counted: what a run without restarts keeps.
    pub fn is_initial(&self) -> bool {
        *self == Self::default()
    }

    /// The mean score of its judged episodes.
    pub fn mean(&self) -> Option<f64> {
        (self.count > 0).then(|| self.sum / self.count as f64)
    }
}

impl RestartConfig {
    /// Every setting in its range (`restart.FIELD` in errors).
    pub fn validate(&self) -> anyhow::Result<()> {
        use crate::util::{ensure_min, ensure_setting};
        ensure_min("restart.max_attempts", self.max_attempts, 1)?;
        ensure_setting("restart.min_score", self.min_score, "finite", self.min_score.is_finite())?;
        ensure_setting("restart.validate_min", self.validate_min, "finite", self.validate_min.is_finite())?;
        if self.enabled() {
            ensure_min("restart.window", self.window, 1)?;
        }
        Ok(())
    }

    /// Whether restarts are on.
    pub fn enabled(&self) -> bool {
        self.check_after > 0
    }

    /// Whether every setting is the default (restarts off): a config leaves it unsaved.
    pub fn is_off(&self) -> bool {
        *self == Self::default()
    }

    /// An episode of `attempt` ended at agent step `step` with `score`: count it if it falls
    /// in the window, and judge the attempt once the deadline has passed.
    pub fn judge(&self, attempt: &mut Attempt, step: u64, score: f64) -> Verdict {
        if !self.enabled() || attempt.passed {
            return Verdict::Wait;
        }
        let age = step - attempt.start;
        if age + self.window > self.check_after {
            attempt.sum += score;
            attempt.count += 1;
        }
        if age < self.check_after {
            return Verdict::Wait;
        }
        let mean = attempt.mean();
        if attempt.index + 1 >= self.max_attempts || mean.is_some_and(|m| m >= self.min_score) {
            attempt.passed = true;
            Verdict::Pass
        } else {
            Verdict::Restart(mean)
        }
    }
}

impl RestartConfig {
    /// A validation of `attempt` at agent step `step` scored `score`: restart it if it is past
    /// `validate_after` and its best validation is still below `validate_min`.
    pub fn judge_validation(&self, attempt: &mut Attempt, step: u64, score: f64) -> Verdict {
        if !self.enabled() || self.validate_after == 0 {
            return Verdict::Wait;
        }
        let best = attempt.best_validation.map_or(score, |b| b.max(score));
        attempt.best_validation = Some(best);
        let last = attempt.index + 1 >= self.max_attempts;
        if last || step - attempt.start < self.validate_after || best >= self.validate_min {
            Verdict::Wait
        } else {
            Verdict::Restart(Some(best))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> RestartConfig {
        RestartConfig {
            check_after: 100,
            window: 50,
            min_score: 5.0,
            max_attempts: 3,
            validate_after: 0,
            validate_min: 0.0,
        }
    }

    #[test]
    fn judges_the_window_before_the_deadline_once() {
        let r = config();
        let mut a = Attempt::default();
        assert_eq!(r.judge(&mut a, 40, 100.0), Verdict::Wait, "before the window: not counted");
        assert_eq!(r.judge(&mut a, 60, 2.0), Verdict::Wait);
        assert_eq!(r.judge(&mut a, 90, 4.0), Verdict::Wait);
        assert_eq!(r.judge(&mut a, 105, 6.0), Verdict::Restart(Some(4.0)), "mean of 2, 4, 6");
        let mut b = Attempt::default();
        r.judge(&mut b, 60, 9.0);
        assert_eq!(r.judge(&mut b, 100, 5.0), Verdict::Pass);
        assert_eq!(r.judge(&mut b, 5000, -100.0), Verdict::Wait, "a passed attempt is not judged again");
        // Attempt 1 counts from its own start; the last attempt always passes.
        let mut c = Attempt {
            index: 1,
            start: 105,
            ..Attempt::default()
        };
        assert_eq!(r.judge(&mut c, 150, 0.0), Verdict::Wait);
        assert_eq!(r.judge(&mut c, 210, 0.0), Verdict::Restart(Some(0.0)));
        let mut last = Attempt {
            index: 2,
            start: 210,
            ..Attempt::default()
        };
        assert_eq!(r.judge(&mut last, 400, 0.0), Verdict::Pass);
        assert_eq!(
            RestartConfig::default().judge(&mut Attempt::default(), 10_000, 0.0),
            Verdict::Wait,
            "off by default"
        );
    }

    #[test]
    fn a_validation_deadline_catches_a_passed_attempt_that_stands() {
        let r = RestartConfig {
            validate_after: 200,
            validate_min: 3.0,
            ..config()
        };
        let mut a = Attempt {
            passed: true,
            ..Attempt::default()
        };
        assert_eq!(r.judge_validation(&mut a, 100, 2.0), Verdict::Wait, "before its deadline");
        assert_eq!(r.judge_validation(&mut a, 200, 1.0), Verdict::Restart(Some(2.0)), "best 2 < 3");
        let mut b = Attempt::default();
        r.judge_validation(&mut b, 150, 4.0);
        assert_eq!(r.judge_validation(&mut b, 250, 0.0), Verdict::Wait, "reached 4 before");
        let mut last = Attempt {
            index: 2,
            ..Attempt::default()
        };
        assert_eq!(r.judge_validation(&mut last, 1000, 0.0), Verdict::Wait, "the last attempt runs on");
        assert_eq!(
            config().judge_validation(&mut Attempt::default(), 1000, 0.0),
            Verdict::Wait,
            "off by default"
        );
    }
}
