//! `Q(s, p)` for every pattern `p` of a library at once: the hot path of the DQN stage.
//!
//! A critic's first layer is `[s, a] W + b = s W_s + (a W_a + b)`. The action half does not
//! depend on the state, so for a fixed action set `P` it is computed once per weight change,
//! on first use (`P W_a + b`, `[P, h]`), and each batch of `B` states costs one
//! `[B, s] x [s, h]` product, a broadcast add to `[B, P, h]`, and the remaining layers on
//! `B * P` rows. The naive way
//! concatenates every (state, pattern) pair and multiplies `[B P, s + a] x [s + a, h]`.

use super::fused::{Fused, SCRATCH, sgemm};
use super::kernel;
use crate::nn::{Activation, Head, Mlp};
use crate::util::argmax;
use anyhow::{Result, bail};
use candle_core::{Device, Tensor};
use std::sync::OnceLock;

/// A critic's view of an action set, with the action half of its first layer precomputed.
#[derive(Debug)]
pub struct LibraryQ {
    obs_dim: usize,
    actions: Tensor,        // [P, a]
    actions_t: Vec<f32>,    // [a, P]
    actions_flat: Vec<f32>, // [P, a]
    n: usize,
    fused: Option<Fused>,
}

impl LibraryQ {
    /// Prepare `actions` (each `act_dim` long: the critic's action input) for `critic`, whose
    /// input is `obs_dim + act_dim` wide.
    pub fn new(critic: &Mlp, obs_dim: usize, actions: &[Vec<f32>]) -> Result<Self> {
        let Some(first) = actions.first() else {
            bail!("an empty action set has no Q-values");
        };
        let a = first.len();
        if obs_dim + a != critic.in_dim() {
            bail!(
                "actions of {a} entries and observations of {obs_dim} do not match the critic's {} inputs",
                critic.in_dim()
            );
        }
        if critic.out_dim() != 1 {
            bail!("a critic outputs one value, this network {}", critic.out_dim());
        }
        if let Some(i) = actions.iter().position(|x| x.len() != a) {
            bail!("action {i} has {} entries, action 0 has {a}", actions[i].len());
        }
        let flat: Vec<f32> = actions.iter().flatten().copied().collect();
        let actions = Tensor::from_vec(flat, (actions.len(), a), &Device::Cpu)?;
        let n = actions.dim(0)?;
        let mut q = Self {
            actions_t: crate::nn::flat(&actions.t()?.contiguous()?)?,
            actions_flat: crate::nn::flat(&actions)?,
            obs_dim,
            actions,
            n,
            fused: None,
        };
        q.refresh(critic)?;
        Ok(q)
    }

    /// Take the critic's changed weights; the action half is remade on first use.
    pub fn refresh(&mut self, critic: &Mlp) -> Result<()> {
        let c = critic.config();
        // The fused path needs a hidden layer (its first product feeds the rest).
        self.fused = if c.activation == Activation::Relu && !c.layer_norm && c.head == Head::Linear && !c.hidden.is_empty() {
            let mut layers = critic.layer_params()?;
            let h1 = layers[0].1.len();
            let (w0, b0) = layers.remove(0);
            let rest: Vec<kernel::Layer> = layers
                .into_iter()
                .map(|(w, b)| {
                    let out = b.len();
                    let inp = w.len() / out;
                    (w, b, inp, out)
                })
                .collect();
            Some(Fused {
                simd: kernel::applies(&rest),
                w_s: w0[..self.obs_dim * h1].to_vec(),
                w_a: w0[self.obs_dim * h1..].to_vec(),
                b1: b0,
                rest,
                pre_t: OnceLock::new(),
                pre_rows: OnceLock::new(),
                transposed: OnceLock::new(),
            })
        } else {
            None
        };
        Ok(())
    }

    /// `Q(s, p)` for `b` observations (row-major `[b, obs]`), as `[b * P]` values, on the
    /// fused path when the critic allows it (ReLU, no layer norm), else through [`Self::q`].
    ///
    /// Why a fused path: at 64 x 214 rows the tensor version spends most of its time writing
    /// and re-reading `[B P, h]` intermediates (broadcast add, then ReLU, then bias), not in
    /// the matrix products. Here each product writes into one buffer and bias + ReLU run over
    /// it in place, while it is still in cache; the products are matrixmultiply's sgemm.
    ///
    /// The activations are kept feature-major (`[h, rows]`, one row per (state, pattern)):
    /// sgemm then packs them by contiguous copies, and the value head and the bias + ReLU
    /// passes run along rows in SIMD lanes. Every value is the row-major computation's, bit
    /// for bit: each output is still one multiply-add chain over the inputs in order.
    pub fn q_rows(&self, critic: &Mlp, obs: &[f32], b: usize) -> Result<Vec<f32>> {
        if obs.len() != b * self.obs_dim {
            bail!("{} observation values for {b} rows of {}", obs.len(), self.obs_dim);
        }
        if b == 0 {
            return Ok(Vec::new());
        }
        let Some(f) = &self.fused else {
            let x = Tensor::from_slice(obs, (b, self.obs_dim), &Device::Cpu)?;
            return Ok(self.q(critic, &x)?.flatten_all()?.to_vec1()?);
        };
        let h1 = f.b1.len();
        // Blocks of whole states, ~1024 rows each: intermediates stay in L2 and the weight
        // packing of each product is amortised over many rows.
        let per_block = (1024 / self.n).max(1);
        let widest = f.rest.iter().map(|l| l.3).max().unwrap_or(1).max(h1);
        // Scratch reused across calls (per thread): allocating and zeroing ~110 KB per call
        // cost ~10% at one state.
        SCRATCH.with_borrow_mut(|(s, cur, nxt)| {
            for (v, n) in [
                (&mut *s, b * h1),
                (&mut *cur, Fused::stride(per_block * self.n) * widest),
                (&mut *nxt, Fused::stride(per_block * self.n) * widest),
            ] {
                if v.len() < n {
                    v.resize(n, 0.0);
                }
            }
            Ok(self.fused_blocks(f, obs, b, h1, per_block, s, cur, nxt))
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn fused_blocks(
        &self,
        f: &Fused,
        obs: &[f32],
        b: usize,
        h1: usize,
        per_block: usize,
        s: &mut [f32],
        cur: &mut Vec<f32>,
        nxt: &mut Vec<f32>,
    ) -> Vec<f32> {
        let p = self.n;
        let pre_t = f.pre_t(&self.actions_t, p);
        let s = &mut s[..b * h1];
        sgemm(b, self.obs_dim, h1, obs, (self.obs_dim, 1), &f.w_s, (h1, 1), s);
        let mut q = Vec::with_capacity(b * p);
        for states in s.chunks(per_block * h1) {
            let rows = states.len() / h1 * p;
            let stride = Fused::stride(rows);
            // First layer, feature j of row (state i, pattern k): ReLU(pre[k, j] + (s W_s)[i, j]).
            for (j, pre_j) in pre_t.chunks_exact(p).enumerate() {
                let dst_j = &mut cur[j * stride..j * stride + rows];
                for (dst, srow) in dst_j.chunks_exact_mut(p).zip(states.chunks_exact(h1)) {
                    let x = srow[j];
                    for (d, pre) in dst.iter_mut().zip(pre_j) {
                        *d = (pre + x).max(0.0);
                    }
                }
            }
            f.after_first(rows, stride, h1, cur, nxt, &mut q);
        }
        q
    }

    /// `Q(s, p)` at chosen (state, action) pairs: `pairs[r] = (i, k)` scores state `i` of `obs`
    /// (row-major `[b, obs]`) with action `k`. Each value equals [`Self::q_rows`]'s entry for
    /// that pair bit for bit on the fused path (the same operations per row, in the same order),
    /// so a caller may score a shortlist instead of the whole set.
    pub fn q_pairs(&self, critic: &Mlp, obs: &[f32], b: usize, pairs: &[(u32, u32)]) -> Result<Vec<f32>> {
        if obs.len() != b * self.obs_dim {
            bail!("{} observation values for {b} rows of {}", obs.len(), self.obs_dim);
        }
        if let Some(&(i, k)) = pairs.iter().find(|&&(i, k)| i as usize >= b || k as usize >= self.n) {
            bail!("pair (state {i}, action {k}) is outside {b} states and {} actions", self.n);
        }
        if pairs.is_empty() {
            return Ok(Vec::new());
        }
        let Some(f) = &self.fused else {
            // The tensor path: score every action of the states asked for, then pick.
            let all = self.q_rows(critic, obs, b)?;
            return Ok(pairs.iter().map(|&(i, k)| all[i as usize * self.n + k as usize]).collect());
        };
        let h1 = f.b1.len();
        // The action half of the pairs' patterns: the library's table where it exists or most
        // of the library is asked for, else only the patterns asked for (the same bits).
        let mut slot = vec![u32::MAX; self.n];
        let mut asked: Vec<u32> = Vec::new();
        for &(_, k) in pairs {
            if slot[k as usize] == u32::MAX {
                slot[k as usize] = asked.len() as u32;
                asked.push(k);
            }
        }
        let gathered;
        let (pre, row_of): (&[f32], &[u32]) = if f.pre_rows.get().is_some() || f.pre_t.get().is_some() || 2 * asked.len() >= self.n {
            slot.iter_mut().enumerate().for_each(|(k, s)| *s = k as u32);
            (f.pre_rows(&self.actions_t, self.n), &slot)
        } else {
            let a = f.w_a.len() / h1;
            let acts: Vec<f32> = asked
                .iter()
                .flat_map(|&k| self.actions_flat[k as usize * a..(k as usize + 1) * a].iter().copied())
                .collect();
            gathered = f.pre_of(&acts, asked.len());
            (&gathered, &slot)
        };
        let per_block = 1024;
        let widest = f.rest.iter().map(|l| l.3).max().unwrap_or(1).max(h1);
        SCRATCH.with_borrow_mut(|(s, cur, nxt)| {
            let block_len = Fused::stride(per_block) * widest;
            for (v, n) in [(&mut *s, b * h1), (&mut *cur, block_len), (&mut *nxt, block_len)] {
                if v.len() < n {
                    v.resize(n, 0.0);
                }
            }
            let s = &mut s[..b * h1];
            sgemm(b, self.obs_dim, h1, obs, (self.obs_dim, 1), &f.w_s, (h1, 1), s);
            let mut q = Vec::with_capacity(pairs.len());
            // Feature-major as `q_rows`' blocks: the same operations per value, in the same order.
            for block in pairs.chunks(per_block) {
                let rows = block.len();
                let stride = Fused::stride(rows);
                for (r, &(i, k)) in block.iter().enumerate() {
                    let at = row_of[k as usize] as usize;
                    let (pre, x) = (&pre[at * h1..(at + 1) * h1], &s[i as usize * h1..(i as usize + 1) * h1]);
                    for (j, (p, x)) in pre.iter().zip(x).enumerate() {
                        cur[j * stride + r] = (p + x).max(0.0);
                    }
                }
                f.after_first(rows, stride, h1, cur, nxt, &mut q);
            }
            Ok(q)
        })
    }

    /// `dQ/da` at `(state i, anchors[i])` for each of `b` states (row-major `[b, obs]`), the
    /// anchors any action vectors (`[b, a]`, not necessarily in the set): `[b, a]`, the
    /// critic's slope in its action input there. A first-order model of the critic around the
    /// anchor ranks the set cheaply (`DqnAgent`'s shortlist). None when the critic is not on
    /// the fused path (ReLU MLP, linear head).
    pub fn action_slopes(&self, obs: &[f32], b: usize, anchors: &[f32]) -> Result<Option<Vec<f32>>> {
        let Some(f) = &self.fused else {
            return Ok(None);
        };
        let h1 = f.b1.len();
        let a = f.w_a.len() / h1;
        if obs.len() != b * self.obs_dim || anchors.len() != b * a {
            bail!(
                "{} observation values and {} anchor values for {b} rows of {} and {a}",
                obs.len(),
                anchors.len(),
                self.obs_dim
            );
        }
        if b == 0 {
            return Ok(Some(Vec::new()));
        }
        let mut z = vec![0.0f32; b * h1];
        sgemm(b, self.obs_dim, h1, obs, (self.obs_dim, 1), &f.w_s, (h1, 1), &mut z);
        let mut za = vec![0.0f32; b * h1];
        sgemm(b, a, h1, anchors, (a, 1), &f.w_a, (h1, 1), &mut za);
        for (row, ra) in z.chunks_exact_mut(h1).zip(za.chunks_exact(h1)) {
            for ((v, x), bb) in row.iter_mut().zip(ra).zip(&f.b1) {
                *v += x + bb;
            }
        }
        // Forward at the anchors, keeping each layer's pre-activation for the ReLU masks.
        let mut zs = vec![z];
        for (w, bias, inp, out) in &f.rest[..f.rest.len() - 1] {
            let x: Vec<f32> = zs.last().expect("a layer").iter().map(|v| v.max(0.0)).collect();
            let mut z = vec![0.0f32; b * out];
            sgemm(b, *inp, *out, &x, (*inp, 1), w, (*out, 1), &mut z);
            for row in z.chunks_exact_mut(*out) {
                row.iter_mut().zip(bias).for_each(|(v, bb)| *v += bb);
            }
            zs.push(z);
        }
        // Backward from the linear head: g is dQ/d(the last hidden layer's output), per state.
        let (w_head, _, _, _) = f.rest.last().expect("a critic has an output layer");
        let mut g: Vec<f32> = (0..b).flat_map(|_| w_head.iter().copied()).collect();
        let (rest_t, w_a_t) = f.transposed();
        for (l, (_, _, inp, out_w)) in f.rest[..f.rest.len() - 1].iter().enumerate().rev() {
            g.iter_mut().zip(&zs[l + 1]).for_each(|(g, z)| *g = if *z > 0.0 { *g } else { 0.0 });
            // [b, in] = [b, out] x W^T (stored [out, in]).
            let mut gi = vec![0.0f32; b * inp];
            sgemm(b, *out_w, *inp, &g, (*out_w, 1), &rest_t[l], (*inp, 1), &mut gi);
            g = gi;
        }
        g.iter_mut().zip(&zs[0]).for_each(|(g, z)| *g = if *z > 0.0 { *g } else { 0.0 });
        // dQ/da = g W_a^T (stored [h1, a]).
        let mut out = vec![0.0f32; b * a];
        sgemm(b, h1, a, &g, (h1, 1), w_a_t, (a, 1), &mut out);
        Ok(Some(out))
    }

    /// `slopes . a` for every action `a` of the set and each of `n` slope rows (`[n, a]`):
    /// `[n * P]`, a first-order model's action term.
    pub fn linear_scores(&self, slopes: &[f32], n: usize) -> Result<Vec<f32>> {
        let a = self.actions.dim(1)?;
        if slopes.len() != n * a {
            bail!("{} slope values for {n} rows of {a}", slopes.len());
        }
        let mut out = vec![0.0f32; n * self.n];
        if n > 0 {
            sgemm(n, a, self.n, slopes, (a, 1), &self.actions_t, (self.n, 1), &mut out);
        }
        Ok(out)
    }

    /// Number of actions.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether the set is empty (never: construction refuses it).
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The actions as a row-major `[P, a]` array.
    pub fn actions_flat(&self) -> &[f32] {
        &self.actions_flat
    }

    /// The actions as a `[P, a]` tensor.
    pub fn actions(&self) -> &Tensor {
        &self.actions
    }

    /// `Q(s, p)` for a `[B, obs]` batch: `[B, P]` (no gradient).
    pub fn q(&self, critic: &Mlp, obs: &Tensor) -> Result<Tensor> {
        let (b, _) = obs.dims2()?;
        let (w_s, w_a, bias) = critic.first_layer_split(self.obs_dim)?;
        let pre_a = self.actions.matmul(&w_a.detach())?.broadcast_add(&bias.detach())?; // [P, h]
        let s = obs.matmul(&w_s.detach())?; // [B, h]
        let h = s.dim(1)?;
        let pre = s.unsqueeze(1)?.broadcast_add(&pre_a.unsqueeze(0)?)?.reshape((b * self.n, h))?;
        Ok(critic.forward_from_first(&pre)?.reshape((b, self.n))?)
    }

    /// The same values by concatenating every (state, action) pair (the baseline).
    pub fn q_naive(&self, critic: &Mlp, obs: &Tensor) -> Result<Tensor> {
        let (b, od) = obs.dims2()?;
        let a = self.actions.dim(1)?;
        let s = obs.unsqueeze(1)?.broadcast_as((b, self.n, od))?;
        let p = self.actions.unsqueeze(0)?.broadcast_as((b, self.n, a))?;
        let x = Tensor::cat(&[&s, &p], 2)?.reshape((b * self.n, od + a))?;
        Ok(critic.forward_detached(&x)?.reshape((b, self.n))?)
    }

    /// For one observation: the best action's index and every Q-value.
    pub fn best(&self, critic: &Mlp, obs: &[f32]) -> Result<(usize, Vec<f32>)> {
        let q = self.q_rows(critic, obs, 1)?;
        Ok((argmax(&q), q))
    }

    /// For one observation: `(max, min)` of Q over the set (the paper's Q-value range).
    pub fn q_range(&self, critic: &Mlp, obs: &[f32]) -> Result<(f32, f32)> {
        let (_, q) = self.best(critic, obs)?;
        Ok(range(&q))
    }
}

/// `(max, min)` of the values (NaN ignored; `(-inf, inf)` when empty).
pub fn range(v: &[f32]) -> (f32, f32) {
    v.iter()
        .fold((f32::NEG_INFINITY, f32::INFINITY), |(hi, lo), &x| (hi.max(x), lo.min(x)))
}

#[cfg(test)]
mod tests {
    use super::LibraryQ;
    use crate::nn::{Activation, Head, Mlp, MlpConfig};
    use rand::Rng;

    /// A critic over 41 observations and 18 muscles on the fused path, and `p` random patterns.
    fn critic_and_patterns(hidden: &[usize], final_init: f32, p: usize, r: &mut crate::util::Rng) -> (Mlp, Vec<Vec<f32>>) {
        let cfg = MlpConfig {
            hidden: hidden.to_vec(),
            activation: Activation::Relu,
            layer_norm: false,
            layer_norm_primitives: false,
            head: Head::Linear,
            final_init,
        };
        let critic = Mlp::new(41 + 18, 1, &cfg, r).unwrap();
        let pats = (0..p)
            .map(|_| (0..18).map(|_| if r.random::<bool>() { 1.0 } else { 0.0 }).collect())
            .collect();
        (critic, pats)
    }

    /// A pair scored before the library's table exists (its few patterns' action half alone)
    /// has the bits of the same pair scored from the table, and of `q_rows`.
    #[test]
    fn pairs_scored_without_the_table_have_its_bits() {
        let mut r = crate::util::rng(3, 0);
        for (hidden, p) in [(vec![64, 64], 2000), (vec![256, 256], 300), (vec![37], 50)] {
            let (critic, pats) = critic_and_patterns(&hidden, 3e-3, p, &mut r);
            let b = 5;
            let obs: Vec<f32> = (0..b * 41).map(|_| r.random_range(-1.0..1.0)).collect();
            let pairs: Vec<(u32, u32)> = (0..12)
                .map(|_| (r.random_range(0..b as u32), r.random_range(0..p as u32)))
                .collect();
            let lq = LibraryQ::new(&critic, 41, &pats).unwrap();
            let few = lq.q_pairs(&critic, &obs, b, &pairs).unwrap();
            assert!(lq.fused.as_ref().unwrap().pre_t.get().is_none(), "a few pairs built the table");
            let all = lq.q_rows(&critic, &obs, b).unwrap();
            let from_table = lq.q_pairs(&critic, &obs, b, &pairs).unwrap();
            for (j, &(i, k)) in pairs.iter().enumerate() {
                let full = all[i as usize * p + k as usize];
                assert_eq!(few[j].to_bits(), full.to_bits(), "pair {j}");
                assert_eq!(from_table[j].to_bits(), full.to_bits(), "pair {j}");
            }
        }
    }

    /// The AVX-512 layers give the sgemm path's bits: every Q-value of a set, and of pairs,
    /// for widths the kernel takes (and one it leaves to sgemm), at row counts off its lanes.
    #[test]
    fn the_kernel_has_the_sgemm_paths_bits() {
        let mut r = crate::util::rng(5, 0);
        for (hidden, p) in [
            (vec![64, 64], 214),
            (vec![256, 256], 37),
            (vec![64, 320], 30),
            (vec![32, 48, 16], 101),
            (vec![64, 40], 20),
        ] {
            let (critic, pats) = critic_and_patterns(&hidden, 3e-1, p, &mut r);
            let mut lq = LibraryQ::new(&critic, 41, &pats).unwrap();
            let simd = lq.fused.as_ref().unwrap().simd;
            let on_lanes = hidden[1..].iter().all(|w| w.is_multiple_of(super::kernel::LANES));
            assert_eq!(simd, on_lanes && super::kernel::avx512(), "{hidden:?}");
            for b in [1, 3, 7] {
                let obs: Vec<f32> = (0..b * 41).map(|_| r.random_range(-1.0..1.0)).collect();
                let pairs: Vec<(u32, u32)> = (0..23)
                    .map(|_| (r.random_range(0..b as u32), r.random_range(0..p as u32)))
                    .collect();
                let rows = lq.q_rows(&critic, &obs, b).unwrap();
                let picked = lq.q_pairs(&critic, &obs, b, &pairs).unwrap();
                lq.fused.as_mut().unwrap().simd = false;
                let rows_sgemm = lq.q_rows(&critic, &obs, b).unwrap();
                let picked_sgemm = lq.q_pairs(&critic, &obs, b, &pairs).unwrap();
                lq.fused.as_mut().unwrap().simd = simd;
                assert!(rows.iter().any(|&q| q != 0.0));
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&rows), bits(&rows_sgemm), "{hidden:?}, {b} states");
                assert_eq!(bits(&picked), bits(&picked_sgemm), "{hidden:?}, {b} states: pairs");
            }
        }
    }
}
