//! `Q(s, p)` for every pattern `p` of a library at once: the hot path of the DQN stage.
//!
//! A critic's first layer is `[s, a] W + b = s W_s + (a W_a + b)`. The action half does not
//! depend on the state, so for a fixed action set `P` it is computed once per weight change
//! (`P W_a + b`, `[P, h]`) and each batch of `B` states costs one `[B, s] x [s, h]` product,
//! a broadcast add to `[B, P, h]`, and the remaining layers on `B * P` rows. The naive way
//! concatenates every (state, pattern) pair and multiplies `[B P, s + a] x [s + a, h]`.

use crate::nn::{Activation, Head, Mlp};
use anyhow::{Result, bail};
use candle_core::{Device, Tensor};

/// The critic's weights as plain arrays, for the fused path (ReLU, no layer norm, linear head).
#[derive(Debug, Clone)]
struct Fused {
    w_s: Vec<f32>,                                 // [obs, h1]
    pre_t: Vec<f32>,                               // [h1, P] = (P W_a + b1)^T
    rest: Vec<(Vec<f32>, Vec<f32>, usize, usize)>, // (w [in, out], b, in, out) of layers 2..
}

/// A critic's view of an action set, with the action half of its first layer precomputed.
#[derive(Debug)]
pub struct LibraryQ {
    obs_dim: usize,
    actions: Tensor, // [P, a]
    pre: Tensor,     // [P, h] = P W_a + b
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
            obs_dim,
            pre: actions.clone(),
            actions,
            n,
            fused: None,
        };
        q.refresh(critic)?;
        Ok(q)
    }

    /// Recompute the action half after the critic's weights changed.
    pub fn refresh(&mut self, critic: &Mlp) -> Result<()> {
        let (_, w_a, b) = critic.first_layer_split(self.obs_dim)?;
        self.pre = self.actions.matmul(&w_a)?.broadcast_add(&b)?;
        let c = critic.config();
        // The fused path needs a hidden layer (its first product feeds the rest).
        self.fused = if c.activation == Activation::Relu && !c.layer_norm && c.head == Head::Linear && !c.hidden.is_empty() {
            let mut layers = critic.layer_params()?;
            let h1 = layers[0].1.len();
            let (w0, _) = layers.remove(0);
            let rest = layers
                .into_iter()
                .map(|(w, b)| {
                    let out = b.len();
                    let inp = w.len() / out;
                    (w, b, inp, out)
                })
                .collect();
            Some(Fused {
                w_s: w0[..self.obs_dim * h1].to_vec(),
                pre_t: crate::nn::flat(&self.pre.t()?.contiguous()?)?,
                rest,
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
        let h1 = f.pre_t.len() / self.n;
        // Blocks of whole states, ~1024 rows each: intermediates stay in L2 (256 KB per buffer) and
        // the weight packing of each product is amortised (256-row blocks were ~20% slower).
        let per_block = (1024 / self.n).max(1);
        let widest = f.rest.iter().map(|l| l.3).max().unwrap_or(1).max(h1);
        // Scratch reused across calls (per thread): allocating and zeroing ~110 KB per call
        // cost ~10% at one state.
        SCRATCH.with_borrow_mut(|(s, cur, nxt)| {
            for (v, n) in [
                (&mut *s, b * h1),
                (&mut *cur, per_block * self.n * widest),
                (&mut *nxt, per_block * self.n * widest),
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
        let s = &mut s[..b * h1];
        sgemm(b, self.obs_dim, h1, obs, (self.obs_dim, 1), &f.w_s, (h1, 1), s);
        let mut q = Vec::with_capacity(b * p);
        for states in s.chunks(per_block * h1) {
            let rows = states.len() / h1 * p;
            // First layer, feature j of row (state i, pattern k): ReLU(pre[k, j] + (s W_s)[i, j]).
            for (j, pre_j) in f.pre_t.chunks_exact(p).enumerate() {
                let dst_j = &mut cur[j * rows..(j + 1) * rows];
                for (dst, srow) in dst_j.chunks_exact_mut(p).zip(states.chunks_exact(h1)) {
                    let x = srow[j];
                    for (d, pre) in dst.iter_mut().zip(pre_j) {
                        *d = (pre + x).max(0.0);
                    }
                }
            }
            let mut width = h1;
            for (w, bias, inp, out) in &f.rest[..f.rest.len() - 1] {
                debug_assert_eq!(*inp, width);
                // [out, rows] = W^T [out, in] x [in, rows]; W is stored [in, out].
                sgemm(
                    *out,
                    *inp,
                    rows,
                    w,
                    (1, *out),
                    &cur[..inp * rows],
                    (rows, 1),
                    &mut nxt[..out * rows],
                );
                for (row, bb) in nxt[..out * rows].chunks_exact_mut(rows).zip(bias) {
                    for v in row {
                        *v += bb;
                        *v = v.max(0.0);
                    }
                }
                std::mem::swap(cur, nxt);
                width = *out;
            }
            // The value head: a dot product per row, over the features in order, starting from
            // -0.0 as `Iterator::sum` does.
            let (w, bias, inp, _) = f.rest.last().expect("a critic has an output layer");
            debug_assert_eq!(*inp, width);
            let start = q.len();
            q.resize(start + rows, -0.0);
            let acc = &mut q[start..];
            for (feature, wk) in cur[..width * rows].chunks_exact(rows).zip(w) {
                for (a, x) in acc.iter_mut().zip(feature) {
                    *a += x * wk;
                }
            }
            acc.iter_mut().for_each(|a| *a += bias[0]);
        }
        q
    }

    /// Number of actions.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether the set is empty (never: construction refuses it).
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The actions as a `[P, a]` tensor.
    pub fn actions(&self) -> &Tensor {
        &self.actions
    }

    /// `Q(s, p)` for a `[B, obs]` batch: `[B, P]` (no gradient).
    pub fn q(&self, critic: &Mlp, obs: &Tensor) -> Result<Tensor> {
        let (b, _) = obs.dims2()?;
        let (w_s, _, _) = critic.first_layer_split(self.obs_dim)?;
        let s = obs.matmul(&w_s.detach())?; // [B, h]
        let h = s.dim(1)?;
        let pre = s.unsqueeze(1)?.broadcast_add(&self.pre.unsqueeze(0)?)?.reshape((b * self.n, h))?;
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
        Ok(q.iter()
            .fold((f32::NEG_INFINITY, f32::INFINITY), |(hi, lo), &v| (hi.max(v), lo.min(v))))
    }
}

/// Index of the largest value (the first of equals); NaN never wins.
pub fn argmax(v: &[f32]) -> usize {
    let mut best = 0;
    for (i, &x) in v.iter().enumerate() {
        if x > v[best] || v[best].is_nan() {
            best = i;
        }
    }
    best
}

type Scratch = (Vec<f32>, Vec<f32>, Vec<f32>);

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = const { std::cell::RefCell::new((Vec::new(), Vec::new(), Vec::new())) };
}

/// `out[m, n] = a[m, k] x b[k, n]`, `out` row-major, `a` and `b` with the given (row, column)
/// strides; single-threaded (one agent per core).
#[allow(clippy::too_many_arguments)]
fn sgemm(m: usize, k: usize, n: usize, a: &[f32], (rsa, csa): (usize, usize), b: &[f32], (rsb, csb): (usize, usize), out: &mut [f32]) {
    let span = |rows: usize, cols: usize, rs: usize, cs: usize| (rows - 1) * rs + (cols - 1) * cs + 1;
    assert!(
        m > 0 && k > 0 && n > 0 && a.len() >= span(m, k, rsa, csa) && b.len() >= span(k, n, rsb, csb) && out.len() >= m * n,
        "matmul operand sizes"
    );
    // SAFETY: the assert bounds every index touched: the strides address at most the spans
    // checked above; out is a distinct &mut, so it does not alias.
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            1.0,
            a.as_ptr(),
            rsa as isize,
            csa as isize,
            b.as_ptr(),
            rsb as isize,
            csb as isize,
            0.0,
            out.as_mut_ptr(),
            n as isize,
            1,
        );
    }
}
