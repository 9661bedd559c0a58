//! Multi-layer perceptrons on candle, initialised from the project's own seeded RNG.
//!
//! candle's CPU RNG cannot be seeded, so every weight is drawn here and copied in: the same
//! seed gives bit-identical networks (and, single-threaded, bit-identical training).

use crate::util::Rng;
use anyhow::{Context, Result, bail};
use candle_core::{DType, Device, Tensor, Var};
use rand::Rng as _;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

mod adam;
mod clip;
pub(crate) mod dense;
mod fused;
pub mod io;
pub mod tanh;
pub mod trio;

pub use adam::{Adam, AdamConfig};
pub use clip::clip_grad_norm;
pub use fused::LN_EPS;

/// Hidden-layer nonlinearity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    /// max(0, x)
    Relu,
    /// exponential linear unit (alpha 1)
    Elu,
    /// scaled ELU (Klambauer et al. 2017)
    Selu,
    /// hyperbolic tangent
    Tanh,
}

/// Output head.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", tag = "kind")]
pub enum Head {
    /// No output nonlinearity (critics, Q-networks).
    Linear,
    /// Logistic sigmoid: outputs in [0, 1] (muscle excitations).
    Sigmoid,
    /// tanh scaled to `[low, high]` per entry.
    Tanh {
        /// Lower bounds.
        low: Vec<f32>,
        /// Upper bounds.
        high: Vec<f32>,
    },
}

/// Shape and kind of an MLP.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MlpConfig {
    /// Hidden widths, e.g. `[64, 64]`.
    pub hidden: Vec<usize>,
    /// Hidden nonlinearity.
    pub activation: Activation,
    /// Layer norm before each hidden nonlinearity (the reason8 / Plappert stabiliser).
    pub layer_norm: bool,
    /// Layer norm and nonlinearity from tensor primitives instead of the fused op (the slow
    /// reference, for benchmarks).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub layer_norm_primitives: bool,
    /// Output head.
    pub head: Head,
    /// Final-layer weights drawn from U(-final_init, final_init) (DDPG: 3e-3).
    pub final_init: f32,
}

struct Linear {
    w: Var, // [in, out]: x.matmul(w) needs no transpose
    b: Var, // [1, out]
}

struct LayerNorm {
    gamma: Var, // [1, d]
    beta: Var,  // [1, d]
}

/// A multi-layer perceptron with named, ordered parameters.
pub struct Mlp {
    cfg: MlpConfig,
    layers: Vec<Linear>,
    norms: Vec<LayerNorm>,
    head_scale: Option<(Tensor, Tensor)>,
    in_dim: usize,
    out_dim: usize,
}

fn var_from(data: Vec<f32>, shape: &[usize]) -> Result<Var> {
    Ok(Var::from_tensor(&Tensor::from_vec(data, shape, &Device::Cpu)?)?)
}

fn uniform(rng: &mut Rng, n: usize, bound: f32) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-bound..=bound)).collect()
}

impl Mlp {
    /// A fresh network: PyTorch's default init (U(+-1/sqrt(fan_in))) for hidden layers,
    /// U(+-final_init) for the output layer, layer-norm gains 1 and biases 0.
    pub fn new(in_dim: usize, out_dim: usize, cfg: &MlpConfig, rng: &mut Rng) -> Result<Self> {
        if let Head::Tanh { low, high } = &cfg.head
            && (low.len() != out_dim || high.len() != out_dim)
        {
            bail!(
                "tanh head bounds have {} / {} entries, network outputs {out_dim}",
                low.len(),
                high.len()
            );
        }
        let mut dims = vec![in_dim];
        dims.extend(&cfg.hidden);
        dims.push(out_dim);
        let mut layers = Vec::new();
        let mut norms = Vec::new();
        for (i, win) in dims.windows(2).enumerate() {
            let (fi, fo) = (win[0], win[1]);
            let last = i == dims.len() - 2;
            let bound = if last { cfg.final_init } else { 1.0 / (fi as f32).sqrt() };
            let w = var_from(uniform(rng, fi * fo, bound), &[fi, fo])?;
            let b = var_from(uniform(rng, fo, if last { cfg.final_init } else { bound }), &[1, fo])?;
            layers.push(Linear { w, b });
            if !last && cfg.layer_norm {
                norms.push(LayerNorm {
                    gamma: var_from(vec![1.0; fo], &[1, fo])?,
                    beta: var_from(vec![0.0; fo], &[1, fo])?,
                });
            }
        }
        let head_scale = match &cfg.head {
            Head::Tanh { low, high } => {
                let mid: Vec<f32> = low.iter().zip(high).map(|(l, h)| 0.5 * (l + h)).collect();
                let half: Vec<f32> = low.iter().zip(high).map(|(l, h)| 0.5 * (h - l)).collect();
                Some((
                    Tensor::from_vec(mid, (1, out_dim), &Device::Cpu)?,
                    Tensor::from_vec(half, (1, out_dim), &Device::Cpu)?,
                ))
            }
            _ => None,
        };
        Ok(Self {
            cfg: cfg.clone(),
            layers,
            norms,
            head_scale,
            in_dim,
            out_dim,
        })
    }

    /// Input width.
    pub fn in_dim(&self) -> usize {
        self.in_dim
    }
    /// Output width.
    pub fn out_dim(&self) -> usize {
        self.out_dim
    }
    /// The configuration it was built with.
    pub fn config(&self) -> &MlpConfig {
        &self.cfg
    }

    /// Forward pass on a `[batch, in]` tensor.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.forward_impl(x, false)
    }

    /// Forward with parameters detached from the graph: gradients flow to the input only.
    /// The actor loss uses this on the critic, which saves the critic's weight gradients.
    pub fn forward_detached(&self, x: &Tensor) -> Result<Tensor> {
        self.forward_impl(x, true)
    }

    fn forward_impl(&self, x: &Tensor, detach: bool) -> Result<Tensor> {
        self.layers_from(x, false, detach)
    }

    /// The layers, then the head, from `h`: the input, or (`after_first`) the first layer's
    /// pre-activation.
    fn layers_from(&self, h: &Tensor, after_first: bool, detach: bool) -> Result<Tensor> {
        self.head(&self.pre_head(h, after_first, detach)?)
    }

    /// The output layer's pre-activation (the head's input) and the output, for a loss on
    /// both (`ddpg.actor_preact_l2`).
    pub fn forward_with_pre_head(&self, x: &Tensor) -> Result<(Tensor, Tensor)> {
        let z = self.pre_head(x, false, false)?;
        let out = self.head(&z)?;
        Ok((z, out))
    }

    /// [`Self::layers_from`] up to the head.
    fn pre_head(&self, h: &Tensor, after_first: bool, detach: bool) -> Result<Tensor> {
        let t = |v: &Var| if detach { v.as_tensor().detach() } else { v.as_tensor().clone() };
        let n = self.layers.len();
        let mut h = h.clone();
        // Bias through a matmul with a ones column: its backward is one more matmul instead of
        // broadcast_add's reduction (the faster of the two in `benches/ddpg_update.rs`).
        let ones = Tensor::ones((h.dim(0)?, 1), DType::F32, h.device())?;
        for (i, l) in self.layers.iter().enumerate() {
            if i > 0 || !after_first {
                h = (h.matmul(&t(&l.w))? + ones.matmul(&t(&l.b))?)?;
            }
            if i + 1 < n {
                h = if self.cfg.layer_norm {
                    // One fused op instead of ~14 primitives each way (see `fused`).
                    let ln = &self.norms[i];
                    if self.cfg.layer_norm_primitives {
                        activate(&fused::layer_norm_primitives(&h, &t(&ln.gamma), &t(&ln.beta))?, self.cfg.activation)?
                    } else {
                        h.apply_op3(&t(&ln.gamma), &t(&ln.beta), fused::LayerNormAct(self.cfg.activation))?
                    }
                } else {
                    activate(&h, self.cfg.activation)?
                };
            }
        }
        Ok(h)
    }

    /// The output head on the output layer's pre-activation `h`.
    fn head(&self, h: &Tensor) -> Result<Tensor> {
        Ok(match &self.cfg.head {
            Head::Linear => h.clone(),
            Head::Sigmoid => candle_nn::ops::sigmoid(h)?,
            Head::Tanh { .. } => {
                let (mid, half) = self.head_scale.as_ref().expect("tanh head has its scale");
                h.tanh()?.broadcast_mul(half)?.broadcast_add(mid)?
            }
        })
    }

    /// The first layer split by input rows: `(W[..k], W[k..], b)` with shapes `[k, h]`,
    /// `[in - k, h]`, `[1, h]`. A critic `Q(s, a)` evaluated for many actions per state uses it
    /// to compute `a W_a + b` once per action instead of once per (state, action) row.
    pub fn first_layer_split(&self, k: usize) -> Result<(Tensor, Tensor, Tensor)> {
        if k > self.in_dim {
            bail!("cannot split a {}-input layer at {k}", self.in_dim);
        }
        let w = self.layers[0].w.as_tensor();
        Ok((
            w.narrow(0, 0, k)?,
            w.narrow(0, k, self.in_dim - k)?,
            self.layers[0].b.as_tensor().clone(),
        ))
    }

    /// The rest of a forward pass from the first layer's pre-activation `[rows, h]` (see
    /// [`Self::first_layer_split`]); parameters detached.
    pub fn forward_from_first(&self, pre: &Tensor) -> Result<Tensor> {
        self.layers_from(pre, true, true)
    }

    /// Every linear layer's weights `[in, out]` (row-major) and bias `[out]`, copied out.
    pub fn layer_params(&self) -> Result<Vec<(Vec<f32>, Vec<f32>)>> {
        self.layers
            .iter()
            .map(|l| Ok((flat(l.w.as_tensor())?, flat(l.b.as_tensor())?)))
            .collect()
    }

    /// Convenience: forward one input row, return the output row.
    pub fn forward_row(&self, x: &[f32]) -> Result<Vec<f32>> {
        self.forward_rows(x, 1)
    }

    /// Forward `n` input rows (row-major), return the `n` output rows.
    pub fn forward_rows(&self, x: &[f32], n: usize) -> Result<Vec<f32>> {
        if x.len() != n * self.in_dim {
            bail!(
                "network input has {} values, expected {} ({n} rows of {})",
                x.len(),
                n * self.in_dim,
                self.in_dim
            );
        }
        if dense::supports(self) {
            // The same bits as the tensor path below, without a graph.
            let shape = dense::Shape::of(self)?;
            return dense::with_params(self, |p| shape.forward(p, x, n).out);
        }
        let t = Tensor::from_slice(x, (n, self.in_dim), &Device::Cpu)?;
        Ok(self.forward(&t)?.flatten_all()?.to_vec1()?)
    }

    /// Parameters in a fixed order with stable names (`l0.w`, `l0.b`, `ln0.gamma`, ...).
    pub fn named_vars(&self) -> Vec<(String, &Var)> {
        let linear = (0..self.layers.len()).flat_map(|i| [format!("l{i}.w"), format!("l{i}.b")]);
        let norms = (0..self.norms.len()).flat_map(|i| [format!("ln{i}.gamma"), format!("ln{i}.beta")]);
        linear.chain(norms).zip(self.vars()).collect()
    }

    /// Parameters in a fixed order (the order of [`Self::named_vars`]).
    pub fn vars(&self) -> Vec<&Var> {
        let linear = self.layers.iter().flat_map(|l| [&l.w, &l.b]);
        linear.chain(self.norms.iter().flat_map(|n| [&n.gamma, &n.beta])).collect()
    }

    /// Names of the weights that parameter noise perturbs (all but layer-norm parameters).
    pub fn is_perturbable(name: &str) -> bool {
        name.starts_with('l') && !name.starts_with("ln")
    }

    /// Copy every parameter from `other` (same architecture).
    pub fn copy_from(&self, other: &Mlp) -> Result<()> {
        for ((_, a), (_, b)) in self.named_vars().into_iter().zip(other.named_vars()) {
            a.set(b.as_tensor())?;
        }
        Ok(())
    }

    /// Polyak averaging: `self = (1 - tau) self + tau other`, in place on the f32 buffers.
    pub fn soft_update_from(&self, other: &Mlp, tau: f32) -> Result<()> {
        for ((_, a), (_, b)) in self.named_vars().into_iter().zip(other.named_vars()) {
            let mut av = flat(a.as_tensor())?;
            let bv = flat(b.as_tensor())?;
            for (x, y) in av.iter_mut().zip(&bv) {
                *x += tau * (y - *x);
            }
            a.set(&Tensor::from_vec(av, a.shape(), &Device::Cpu)?)?;
        }
        Ok(())
    }

    /// Tensors for a checkpoint, each name prefixed.
    pub fn tensors(&self, prefix: &str) -> Vec<(String, Tensor)> {
        self.named_vars()
            .into_iter()
            .map(|(n, v)| (format!("{prefix}.{n}"), v.as_tensor().clone()))
            .collect()
    }

    /// Load parameters from a checkpoint map; a missing name or a shape mismatch is an error
    /// naming the tensor and both shapes.
    pub fn load(&self, prefix: &str, map: &HashMap<String, Tensor>, source: &str) -> Result<()> {
        for (n, v) in self.named_vars() {
            let key = format!("{prefix}.{n}");
            let t = map.get(&key).with_context(|| format!("{source}: tensor {key:?} is missing"))?;
            if t.dims() != v.dims() {
                bail!(
                    "{source}: tensor {key:?} has shape {:?}, the network expects {:?}",
                    t.dims(),
                    v.dims()
                );
            }
            v.set(&t.to_dtype(DType::F32)?)?;
        }
        Ok(())
    }
}

/// A tensor's values as a flat `Vec<f32>`.
pub fn flat(t: &Tensor) -> Result<Vec<f32>> {
    Ok(t.flatten_all()?.to_vec1::<f32>()?)
}

/// Runs `f` compiled for the widest vector instructions this CPU has (pulp's dispatch; AVX2
/// on most x86-64), so that its loops vectorise wider. Rust never fuses a multiply and an
/// add unasked, so the results are the bits of the baseline build.
#[inline(always)]
pub(crate) fn wide<R>(f: impl FnOnce() -> R) -> R {
    pulp::Arch::new().dispatch(f)
}

pub(crate) fn activate(x: &Tensor, a: Activation) -> Result<Tensor> {
    Ok(match a {
        Activation::Relu => x.relu()?,
        Activation::Tanh => tanh::tanh_tensor(x)?,
        Activation::Elu => x.elu(1.0)?,
        Activation::Selu => (x.elu(1.673_263_2)? * 1.050_701)?,
    })
}
