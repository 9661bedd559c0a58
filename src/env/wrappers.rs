//! Env wrappers.

use super::{ActionSpace, Env, MirrorMap, Step};
use anyhow::Result;

/// Repeat each action `k` times (frame skip), summing rewards; stops early at an episode end.
pub struct ActionRepeat {
    inner: Box<dyn Env>,
    k: usize,
}

impl ActionRepeat {
    /// Wrap `inner`; `k = 1` is the identity.
    pub fn new(inner: Box<dyn Env>, k: usize) -> Self {
        Self { inner, k: k.max(1) }
    }
    /// The wrapped env.
    pub fn inner(&self) -> &dyn Env {
        self.inner.as_ref()
    }
}

impl Env for ActionRepeat {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn observation_size(&self) -> usize {
        self.inner.observation_size()
    }
    fn action_space(&self) -> ActionSpace {
        self.inner.action_space()
    }
    fn reset(&mut self, seed: Option<u64>) -> Vec<f32> {
        self.inner.reset(seed)
    }
    fn step(&mut self, action: &[f32]) -> Result<Step> {
        let mut s = self.inner.step(action)?;
        for _ in 1..self.k {
            if s.terminated || s.truncated {
                break;
            }
            let (r, sh) = (s.reward, s.info.shaping);
            s = self.inner.step(action)?;
            s.reward += r;
            s.info.shaping += sh;
        }
        Ok(s)
    }
    fn observation_names(&self) -> Vec<String> {
        self.inner.observation_names()
    }
    fn action_names(&self) -> Vec<String> {
        self.inner.action_names()
    }
    fn max_episode_steps(&self) -> usize {
        self.inner.max_episode_steps().div_ceil(self.k)
    }
    fn mirror(&self) -> Option<MirrorMap> {
        self.inner.mirror()
    }
}
