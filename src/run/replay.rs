//! Replay buffer in contiguous f32 storage (one allocation per field, not one tensor per
//! transition), saved and restored with safetensors: the off-policy learners' memory.

use crate::nn::io::{load_tensors, save_tensors};
use crate::util::Rng;
use anyhow::{Context, Result, bail};
use candle_core::{Device, Tensor};
use rand::Rng as _;
use std::collections::HashMap;
use std::path::Path;

/// A sampled minibatch, row-major.
#[derive(Debug, Clone, Default)]
pub struct Batch {
    /// Observations `[n, obs]`.
    pub obs: Vec<f32>,
    /// Actions `[n, act]`.
    pub act: Vec<f32>,
    /// Rewards `[n]`.
    pub rew: Vec<f32>,
    /// Next observations `[n, obs]`.
    pub next_obs: Vec<f32>,
    /// 1.0 where the transition ended the task (no bootstrap), 0.0 otherwise (timeouts too).
    pub done: Vec<f32>,
    /// Rows.
    pub n: usize,
}

/// A hint that `x`'s cache line is read soon (no effect on values).
#[inline(always)]
fn prefetch(x: &f32) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch reads nothing and faults on no address; SSE is baseline on x86-64.
    unsafe {
        std::arch::x86_64::_mm_prefetch(std::ptr::from_ref(x).cast::<i8>(), std::arch::x86_64::_MM_HINT_T0)
    };
    #[cfg(not(target_arch = "x86_64"))]
    let _ = x;
}

/// Ring buffer of transitions (the fields, row-major, are readable inside the crate for tests).
pub struct ReplayBuffer {
    obs_dim: usize,
    act_dim: usize,
    cap: usize,
    len: usize,
    pos: usize,
    pub(crate) obs: Vec<f32>,
    pub(crate) act: Vec<f32>,
    pub(crate) rew: Vec<f32>,
    pub(crate) next_obs: Vec<f32>,
    pub(crate) done: Vec<f32>,
}

impl ReplayBuffer {
    /// An empty buffer of `cap` transitions. Storage grows as it fills.
    pub fn new(obs_dim: usize, act_dim: usize, cap: usize) -> Self {
        Self {
            obs_dim,
            act_dim,
            cap: cap.max(1),
            len: 0,
            pos: 0,
            obs: vec![],
            act: vec![],
            rew: vec![],
            next_obs: vec![],
            done: vec![],
        }
    }
    /// Stored transitions.
    pub fn len(&self) -> usize {
        self.len
    }
    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    /// Add one transition. `terminated` is a true end; pass false for time-limit truncation.
    pub fn push(&mut self, obs: &[f32], act: &[f32], rew: f32, next_obs: &[f32], terminated: bool) {
        debug_assert_eq!(obs.len(), self.obs_dim);
        debug_assert_eq!(act.len(), self.act_dim);
        let d = if terminated { 1.0 } else { 0.0 };
        if self.len < self.cap {
            self.obs.extend_from_slice(obs);
            self.act.extend_from_slice(act);
            self.rew.push(rew);
            self.next_obs.extend_from_slice(next_obs);
            self.done.push(d);
            self.len += 1;
        } else {
            let (o, a) = (self.pos * self.obs_dim, self.pos * self.act_dim);
            self.obs[o..o + self.obs_dim].copy_from_slice(obs);
            self.act[a..a + self.act_dim].copy_from_slice(act);
            self.rew[self.pos] = rew;
            self.next_obs[o..o + self.obs_dim].copy_from_slice(next_obs);
            self.done[self.pos] = d;
        }
        self.pos = (self.pos + 1) % self.cap;
    }
    /// Uniform sample of `n` transitions (with replacement).
    pub fn sample(&self, n: usize, rng: &mut Rng) -> Batch {
        let mut b = Batch { n, ..Default::default() };
        b.obs.reserve(n * self.obs_dim);
        b.next_obs.reserve(n * self.obs_dim);
        b.act.reserve(n * self.act_dim);
        let rows: Vec<usize> = (0..n).map(|_| rng.random_range(0..self.len)).collect();
        // Every row is a cache miss in a full buffer: asking for all rows' lines first lets
        // those misses overlap instead of each copy waiting for its own.
        for &i in &rows {
            let o = i * self.obs_dim;
            for line in (0..self.obs_dim).step_by(16) {
                prefetch(&self.obs[o + line]);
                prefetch(&self.next_obs[o + line]);
            }
            prefetch(&self.act[i * self.act_dim]);
            prefetch(&self.rew[i]);
            prefetch(&self.done[i]);
        }
        for &i in &rows {
            let (o, a) = (i * self.obs_dim, i * self.act_dim);
            b.obs.extend_from_slice(&self.obs[o..o + self.obs_dim]);
            b.next_obs.extend_from_slice(&self.next_obs[o..o + self.obs_dim]);
            b.act.extend_from_slice(&self.act[a..a + self.act_dim]);
            b.rew.push(self.rew[i]);
            b.done.push(self.done[i]);
        }
        b
    }

    /// Save to a safetensors file (atomically).
    pub fn save(&self, path: &Path) -> Result<()> {
        let dev = Device::Cpu;
        let mut m: HashMap<String, Tensor> = HashMap::new();
        m.insert("obs".into(), Tensor::from_slice(&self.obs, (self.len, self.obs_dim), &dev)?);
        m.insert("act".into(), Tensor::from_slice(&self.act, (self.len, self.act_dim), &dev)?);
        m.insert("rew".into(), Tensor::from_slice(&self.rew, self.len, &dev)?);
        m.insert(
            "next_obs".into(),
            Tensor::from_slice(&self.next_obs, (self.len, self.obs_dim), &dev)?,
        );
        m.insert("done".into(), Tensor::from_slice(&self.done, self.len, &dev)?);
        let meta = [self.cap as f64, self.pos as f64];
        m.insert("meta".into(), Tensor::from_slice(&meta, 2, &dev)?);
        save_tensors(&m, path)
    }

    /// Load from a file written by [`save`](Self::save), checking dimensions.
    pub fn load(path: &Path, obs_dim: usize, act_dim: usize) -> Result<Self> {
        let m = load_tensors(path)?;
        fn read<T: candle_core::WithDType>(m: &HashMap<String, Tensor>, path: &Path, k: &str) -> Result<Vec<T>> {
            m.get(k)
                .with_context(|| format!("{}: replay tensor {k:?} is missing", path.display()))?
                .flatten_all()
                .and_then(|t| t.to_dtype(T::DTYPE))
                .and_then(|t| t.to_vec1())
                .with_context(|| format!("{}: replay tensor {k:?} is unreadable", path.display()))
        }
        let get = |k: &str| read::<f32>(&m, path, k);
        let meta: Vec<f64> = read(&m, path, "meta")?;
        let (obs, act, rew, next_obs, done) = (get("obs")?, get("act")?, get("rew")?, get("next_obs")?, get("done")?);
        let len = rew.len();
        if obs.len() != len * obs_dim || next_obs.len() != len * obs_dim || act.len() != len * act_dim || done.len() != len {
            bail!(
                "{}: replay buffer shapes do not match obs {obs_dim} / action {act_dim}",
                path.display()
            );
        }
        // meta = [capacity, write position]: whole numbers with len <= capacity, position < capacity.
        let whole = |x: f64| x.is_finite() && x >= 0.0 && x.fract() == 0.0 && x < 1e15;
        let (cap, pos) = match meta.as_slice() {
            [c, p] if whole(*c) && whole(*p) => (*c as usize, *p as usize),
            _ => bail!(
                "{}: replay tensor \"meta\" must be [capacity, position], got {meta:?}",
                path.display()
            ),
        };
        if cap == 0 || len > cap || pos >= cap || (len < cap && pos != len) {
            bail!(
                "{}: replay tensor \"meta\": capacity {cap}, position {pos} and {len} stored transitions do not fit together",
                path.display()
            );
        }
        Ok(Self {
            obs_dim,
            act_dim,
            cap,
            len,
            pos,
            obs,
            act,
            rew,
            next_obs,
            done,
        })
    }
}
