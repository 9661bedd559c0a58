//! Stall ends: a training episode that has stopped moving forward ends as a termination.
//!
//! With an alive bonus, a runner that has not found a gait learns to stand still for the
//! whole episode, and those episodes fill the replay with one posture and make standing worth
//! the bonus to the horizon (docs/locomotion.md). Ending a training episode that advanced less
//! than `min_distance` in `window` decisions takes that value away, as Gymnasium's
//! `terminate_when_unhealthy` ends a fallen walker, and gives the budget to more starts.
//! Validation and evaluation never stall: they run the env's own episode.

use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};

/// When a training episode ends for standing still (off by default).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StallConfig {
    /// Decisions between checks; each check ends the episode when the env's distance
    /// (`info.distance`) grew by less than `min_distance` since the previous one (0: off).
    pub window: u64,
    /// Forward progress an episode needs per window to go on (metres on the runner).
    pub min_distance: f64,
}

impl Default for StallConfig {
    fn default() -> Self {
        Self {
            window: 0,
            min_distance: 0.2,
        }
    }
}

impl StallConfig {
    /// Reject settings that cannot mean anything, naming the field.
    pub fn check(&self) -> Result<()> {
        let x = self.min_distance;
        if !x.is_finite() {
            bail!("stall.min_distance must be a finite number, got {x}");
        }
        Ok(())
    }

    /// After decision `len` of an episode (counted from 1) at distance `distance`: whether
    /// the episode stalls, with `mark` the distance at the previous check (0 at the start).
    /// Envs without a distance never stall.
    pub fn stalls(&self, len: u64, distance: Option<f64>, mark: &mut f64) -> bool {
        let Some(d) = distance else { return false };
        if self.window == 0 || !len.is_multiple_of(self.window) {
            return false;
        }
        let stalled = d - *mark < self.min_distance;
        *mark = d;
        stalled
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_episode_stalls_at_the_first_window_without_progress() {
        let c = StallConfig {
            window: 10,
            min_distance: 0.5,
        };
        let mut mark = 0.0;
        // 0.1 m per decision: 1 m per window, goes on.
        assert!((1..=20).all(|len| !c.stalls(len, Some(0.1 * len as f64), &mut mark)));
        // Then it stands at 2 m: the check at 30 ends it, not before.
        assert!((21..30).all(|len| !c.stalls(len, Some(2.0), &mut mark)));
        assert!(c.stalls(30, Some(2.0), &mut mark));
        // Off, or without a distance, nothing stalls.
        let mut mark = 0.0;
        assert!(!StallConfig::default().stalls(10, Some(0.0), &mut mark));
        assert!(!c.stalls(10, None, &mut mark));
        assert!(
            StallConfig {
                min_distance: f64::NAN,
                ..c
            }
            .check()
            .is_err()
        );
    }
}
