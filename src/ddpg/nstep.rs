//! The n-step window between DDPG's decisions and its replay buffer.

use crate::run::ReplayBuffer;
use std::collections::VecDeque;

/// Turns decisions into n-step transitions on their way to the buffer (n-step returns): each
/// stored transition holds `sum_k gamma^k r_(t+k)` over `n` decisions and the observation after
/// them. With `n = 1` every decision goes to the buffer as it is.
pub struct NStep {
    n: usize,
    gamma: f64,
    /// This episode's decisions still waiting for their `n`-th reward: (obs, action, reward).
    pending: VecDeque<(Vec<f32>, Vec<f32>, f32)>,
}

impl NStep {
    /// Windows of `n` decisions (at least 1), discounted by `gamma` per decision.
    pub fn new(n: usize, gamma: f64) -> Self {
        Self {
            n: n.max(1),
            gamma,
            pending: VecDeque::new(),
        }
    }

    /// Add one decision, storing in `replay` each transition whose window it completes. At the
    /// episode's `end`, a termination stores the windows cut short by it (nothing follows to
    /// bootstrap from); a time limit drops them (a window shorter than `n` would bootstrap
    /// with the wrong discount).
    #[allow(clippy::too_many_arguments)]
    pub fn push(&mut self, replay: &mut ReplayBuffer, obs: &[f32], act: &[f32], rew: f32, next_obs: &[f32], terminated: bool, end: bool) {
        if self.n == 1 {
            replay.push(obs, act, rew, next_obs, terminated);
            return;
        }
        self.pending.push_back((obs.to_vec(), act.to_vec(), rew));
        if self.pending.len() == self.n {
            self.store_first(replay, next_obs, terminated);
        }
        if end {
            while terminated && !self.pending.is_empty() {
                self.store_first(replay, next_obs, true);
            }
            self.pending.clear();
        }
    }

    fn store_first(&mut self, replay: &mut ReplayBuffer, next_obs: &[f32], terminated: bool) {
        let (mut ret, mut discount) = (0.0f64, 1.0f64);
        for (_, _, r) in &self.pending {
            ret += discount * f64::from(*r);
            discount *= self.gamma;
        }
        if let Some((obs, act, _)) = self.pending.pop_front() {
            replay.push(&obs, &act, ret as f32, next_obs, terminated);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Decisions t = 0..len of an episode: observation [t], action [10 t], reward t + 1.
    fn episode(window: &mut NStep, replay: &mut ReplayBuffer, len: usize, terminated: bool) {
        for t in 0..len {
            let end = t + 1 == len;
            window.push(
                replay,
                &[t as f32],
                &[10.0 * t as f32],
                t as f32 + 1.0,
                &[t as f32 + 1.0],
                terminated && end,
                end,
            );
        }
    }

    #[test]
    fn one_step_windows_store_each_decision_as_it_is() {
        let (mut a, mut b) = (ReplayBuffer::new(1, 1, 100), ReplayBuffer::new(1, 1, 100));
        episode(&mut NStep::new(1, 0.5), &mut a, 4, true);
        for t in 0..4 {
            b.push(&[t as f32], &[10.0 * t as f32], t as f32 + 1.0, &[t as f32 + 1.0], t == 3);
        }
        assert_eq!((a.obs, a.act, a.rew, a.next_obs, a.done), (b.obs, b.act, b.rew, b.next_obs, b.done));
    }

    #[test]
    fn a_termination_stores_the_windows_it_cuts_short() {
        let mut r = ReplayBuffer::new(1, 1, 100);
        episode(&mut NStep::new(3, 0.5), &mut r, 5, true);
        // Rewards 1..=5: full windows from t = 0, 1, 2, then t = 3, 4 to the end.
        assert_eq!(r.obs, [0.0, 1.0, 2.0, 3.0, 4.0]);
        assert_eq!(r.act, [0.0, 10.0, 20.0, 30.0, 40.0]);
        assert_eq!(
            r.rew,
            [1.0 + 0.5 * 2.0 + 0.25 * 3.0, 2.0 + 1.5 + 1.0, 3.0 + 2.0 + 1.25, 4.0 + 2.5, 5.0]
        );
        assert_eq!(r.next_obs, [3.0, 4.0, 5.0, 5.0, 5.0]);
        assert_eq!(r.done, [0.0, 0.0, 1.0, 1.0, 1.0]);
    }

    #[test]
    fn a_time_limit_drops_the_short_windows_and_the_next_episode_starts_clean() {
        let mut r = ReplayBuffer::new(1, 1, 100);
        let mut w = NStep::new(3, 0.5);
        episode(&mut w, &mut r, 5, false);
        assert_eq!(r.obs, [0.0, 1.0, 2.0]);
        assert_eq!(r.next_obs, [3.0, 4.0, 5.0]);
        assert_eq!(r.done, [0.0, 0.0, 0.0]);
        // An episode shorter than the window that times out stores nothing.
        episode(&mut w, &mut r, 2, false);
        assert_eq!(r.len(), 3);
        episode(&mut w, &mut r, 3, false);
        assert_eq!(r.rew[3..], [1.0 + 1.0 + 0.75]);
    }
}
