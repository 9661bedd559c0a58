//! When a training loop validates and checkpoints: the one rule both loops (the off-policy
//! loop and PPO's) count by, in their own step unit.

/// A run's validation and checkpoint intervals (`eval_every`, `checkpoint_every` of its config).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Schedule {
    /// Steps between validations; 0: never.
    pub eval_every: u64,
    /// Steps between checkpoints (at least 1).
    pub checkpoint_every: u64,
}

impl Schedule {
    /// Whether a validation is due at `step`: once each time `step` passes a multiple of
    /// `eval_every` not yet validated; `last_eval` (the multiple last validated, saved with a
    /// checkpoint) advances when so.
    pub fn validation_due(&self, step: u64, last_eval: &mut u64) -> bool {
        if self.eval_every == 0 || step / self.eval_every <= *last_eval {
            return false;
        }
        *last_eval = step / self.eval_every;
        true
    }

    /// Whether a checkpoint is due at `step`: `checkpoint_every` steps after the last one
    /// (`last_checkpoint`, the step a run started or resumed at before its first), or at the run's `end`.
    pub fn checkpoint_due(&self, step: u64, last_checkpoint: u64, end: bool) -> bool {
        end || step - last_checkpoint >= self.checkpoint_every
    }
}

#[cfg(test)]
mod tests {
    use super::Schedule;

    #[test]
    fn validations_fall_once_per_interval_crossed_and_never_at_zero() {
        let s = Schedule {
            eval_every: 100,
            checkpoint_every: 250,
        };
        let mut last = 0;
        // A loop whose steps jump (PPO's rollouts, an episode's end) validates once per multiple.
        let due: Vec<u64> = [40, 99, 100, 160, 240, 410, 420]
            .into_iter()
            .filter(|&t| s.validation_due(t, &mut last))
            .collect();
        assert_eq!((due, last), (vec![100, 240, 410], 4));
        let mut last = 0;
        assert!(!Schedule { eval_every: 0, ..s }.validation_due(10_000, &mut last));
        // A resumed run goes on from its saved count.
        let mut last = 4;
        assert!(!s.validation_due(450, &mut last) && s.validation_due(500, &mut last));
    }

    #[test]
    fn checkpoints_fall_every_interval_after_the_last_and_at_the_end() {
        let s = Schedule {
            eval_every: 0,
            checkpoint_every: 250,
        };
        assert!(!s.checkpoint_due(249, 0, false));
        assert!(s.checkpoint_due(250, 0, false));
        assert!(!s.checkpoint_due(400, 250, false));
        assert!(s.checkpoint_due(260, 250, true));
    }
}
