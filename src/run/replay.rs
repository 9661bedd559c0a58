//! Replay buffer in contiguous f32 storage (one allocation per field, not one tensor per
//! transition), saved and restored with safetensors: the off-policy learners' memory. Uniform
//! sampling, or proportional prioritized sampling (Schaul et al. 2016) over a [`SumTree`].

use super::sum_tree::SumTree;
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
    /// Prioritized sampling: each row's importance weight `(N P(i))^-beta`, divided by the
    /// batch's largest (empty for a uniform sample).
    pub weights: Vec<f32>,
    /// Each row's slot in the buffer (prioritized sampling, for its priority's update, and
    /// [`ReplayBuffer::sample_indexed`]); empty otherwise.
    pub indices: Vec<usize>,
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
    prioritized: Option<Priorities>,
}

/// Proportional priorities: `p_i^alpha` in a sum tree, new transitions at the largest
/// priority yet.
#[derive(Debug, Clone, PartialEq)]
struct Priorities {
    alpha: f64,
    tree: SumTree,
    max: f64,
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
            prioritized: None,
        }
    }

    /// An empty buffer sampled in proportion to priority `p_i^alpha` (`alpha` > 0), `p_i` a
    /// transition's last |TD error| plus a floor ([`Self::update_priorities`]).
    pub fn prioritized(obs_dim: usize, act_dim: usize, cap: usize, alpha: f64) -> Self {
        let mut b = Self::new(obs_dim, act_dim, cap);
        b.prioritized = Some(Priorities {
            alpha,
            tree: SumTree::new(b.cap),
            max: 1.0,
        });
        b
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
        if let Some(p) = &mut self.prioritized {
            p.tree.set(self.pos, p.max.powf(p.alpha));
        }
        self.pos = (self.pos + 1) % self.cap;
    }
    /// Uniform sample of `n` transitions (with replacement).
    pub fn sample(&self, n: usize, rng: &mut Rng) -> Batch {
        let rows: Vec<usize> = (0..n).map(|_| rng.random_range(0..self.len)).collect();
        self.gather(&rows)
    }

    /// [`Self::sample`] (the same draws) with each row's slot in the buffer in `indices`.
    pub fn sample_indexed(&self, n: usize, rng: &mut Rng) -> Batch {
        let rows: Vec<usize> = (0..n).map(|_| rng.random_range(0..self.len)).collect();
        let mut b = self.gather(&rows);
        b.indices = rows;
        b
    }

    /// A prioritized sample of `n` transitions (stratified: one draw from each of `n` equal
    /// slices of the priority mass) with importance weights for `beta`; a buffer built by
    /// [`Self::new`] samples uniformly.
    pub fn sample_prioritized(&self, n: usize, beta: f64, rng: &mut Rng) -> Batch {
        let Some(p) = &self.prioritized else { return self.sample(n, rng) };
        let (total, len) = (p.tree.total(), self.len);
        let slice = total / n as f64;
        let rows: Vec<usize> = (0..n).map(|j| p.tree.find(slice * (j as f64 + rng.random::<f64>()), len)).collect();
        let w: Vec<f64> = rows.iter().map(|&i| (len as f64 * p.tree.get(i) / total).powf(-beta)).collect();
        let top = w.iter().copied().fold(0.0, f64::max);
        let mut b = self.gather(&rows);
        b.weights = w.iter().map(|x| (x / top) as f32).collect();
        b.indices = rows;
        b
    }

    /// Set each sampled row's priority to its |TD error| `td` plus `floor` (a prioritized
    /// buffer; nothing otherwise).
    pub fn update_priorities(&mut self, indices: &[usize], td: &[f32], floor: f64) {
        let Some(p) = &mut self.prioritized else { return };
        for (&i, &e) in indices.iter().zip(td) {
            let priority = f64::from(e.abs()) + floor;
            p.max = p.max.max(priority);
            p.tree.set(i, priority.powf(p.alpha));
        }
    }

    /// The rows `rows`, in that order.
    fn gather(&self, rows: &[usize]) -> Batch {
        let n = rows.len();
        let mut b = Batch { n, ..Default::default() };
        b.obs.reserve(n * self.obs_dim);
        b.next_obs.reserve(n * self.obs_dim);
        b.act.reserve(n * self.act_dim);
        // Every row is a cache miss in a full buffer: asking for all rows' lines first lets
        // those misses overlap instead of each copy waiting for its own.
        for &i in rows {
            let o = i * self.obs_dim;
            for line in (0..self.obs_dim).step_by(16) {
                prefetch(&self.obs[o + line]);
                prefetch(&self.next_obs[o + line]);
            }
            prefetch(&self.act[i * self.act_dim]);
            prefetch(&self.rew[i]);
            prefetch(&self.done[i]);
        }
        for &i in rows {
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
        if let Some(p) = &self.prioritized {
            // The leaves and the largest priority: the tree is rebuilt from them bit for bit.
            let leaves: Vec<f64> = (0..self.len).map(|i| p.tree.get(i)).collect();
            m.insert("priorities".into(), Tensor::from_slice(&leaves, self.len, &dev)?);
            m.insert("priority_max".into(), Tensor::from_slice(&[p.max, p.alpha], 2, &dev)?);
        }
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
        let prioritized = match (m.contains_key("priorities"), m.contains_key("priority_max")) {
            (false, false) => None,
            (true, true) => {
                let leaves: Vec<f64> = read(&m, path, "priorities")?;
                let (max, alpha) = match read::<f64>(&m, path, "priority_max")?.as_slice() {
                    [max, alpha] if max.is_finite() && *max > 0.0 && alpha.is_finite() && *alpha > 0.0 => (*max, *alpha),
                    other => bail!(
                        "{}: replay tensor \"priority_max\" must be [max > 0, alpha > 0], got {other:?}",
                        path.display()
                    ),
                };
                if leaves.len() != len || leaves.iter().any(|w| !w.is_finite() || *w < 0.0) {
                    bail!(
                        "{}: replay tensor \"priorities\" must hold {len} finite priorities >= 0",
                        path.display()
                    );
                }
                let mut tree = SumTree::new(cap);
                for (i, w) in leaves.into_iter().enumerate() {
                    tree.set(i, w);
                }
                Some(Priorities { alpha, tree, max })
            }
            _ => bail!(
                "{}: replay tensors \"priorities\" and \"priority_max\" come together",
                path.display()
            ),
        };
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
            prioritized,
        })
    }

    /// Whether this buffer samples by priority, and with which `alpha`.
    pub fn priority_alpha(&self) -> Option<f64> {
        self.prioritized.as_ref().map(|p| p.alpha)
    }
}

#[cfg(test)]
mod tests {
    use super::ReplayBuffer;
    use crate::util::rng;

    /// Draws follow the priorities, the largest-weight row gets weight 1 and rarer rows more,
    /// and a saved buffer loads with the same tree.
    #[test]
    fn prioritized_sampling_follows_the_priorities_and_survives_a_save() {
        let mut b = ReplayBuffer::prioritized(1, 1, 8, 1.0);
        for i in 0..4 {
            b.push(&[i as f32], &[0.0], 0.0, &[0.0], false);
        }
        // Priorities 1, 1, 1, 1 -> |td| + floor: 0.1, 0.1, 0.1, 2.7 (about 90% of the mass on row 3).
        b.update_priorities(&[0, 1, 2, 3], &[0.1, -0.1, 0.1, 2.7], 0.0);
        let mut r = rng(0, 0);
        let (mut on3, mut draws) = (0, 0);
        for _ in 0..200 {
            let s = b.sample_prioritized(10, 0.5, &mut r);
            assert_eq!((s.indices.len(), s.weights.len()), (10, 10));
            for (&i, &w) in s.indices.iter().zip(&s.weights) {
                assert_eq!(s.obs[s.indices.iter().position(|&j| j == i).unwrap()], i as f32);
                assert!(w > 0.0 && w <= 1.0);
                if i == 3 {
                    assert_eq!(
                        w,
                        s.weights.iter().cloned().fold(f32::INFINITY, f32::min),
                        "the likeliest row weighs least"
                    );
                }
            }
            on3 += s.indices.iter().filter(|&&i| i == 3).count();
            draws += 10;
        }
        let share = on3 as f64 / draws as f64;
        assert!(
            (share - 0.9).abs() < 0.03,
            "row 3 drawn {share:.3} of the time, its share of the mass 0.9"
        );
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("replay.safetensors");
        b.save(&path).unwrap();
        let back = ReplayBuffer::load(&path, 1, 1).unwrap();
        assert_eq!(back.prioritized, b.prioritized);
        assert_eq!(ReplayBuffer::load(&path, 1, 1).unwrap().priority_alpha(), Some(1.0));
    }
}
