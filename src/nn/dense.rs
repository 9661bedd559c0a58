//! Plain MLPs (ReLU hidden layers, no layer norm) run forward and backward on `gemm` directly,
//! bit for bit as candle's autograd computes them.
//!
//! A [64, 64] update through candle is ~100 tensor ops, each with its own allocation, graph
//! node and dispatch; at batch 64 that bookkeeping costs more than the arithmetic. Here each
//! product is the `gemm` call candle's CPU matmul makes (same sizes, strides and parallelism)
//! and each elementwise step is candle's formula in candle's order, so a training run gives
//! the same bytes either way (`tests/ddpg.rs` pins it).

use super::{Activation, Head, Mlp, flat};
use anyhow::{Result, bail};
use candle_core::{CpuStorage, Device, Storage, Tensor};

/// `dst[m, n] = lhs[m, k] rhs[k, n]`, with (column, row) strides for each operand: the call
/// candle's CPU matmul makes for a contiguous `[m, n]` result.
fn matmul(
    par: gemm::Parallelism,
    dst: &mut [f32],
    (m, n, k): (usize, usize, usize),
    lhs: &[f32],
    (lhs_cs, lhs_rs): (usize, usize),
    rhs: &[f32],
    (rhs_cs, rhs_rs): (usize, usize),
) {
    let last = |rows: usize, cols: usize, cs: usize, rs: usize| (rows - 1) * rs + (cols - 1) * cs;
    assert!(m > 0 && n > 0 && k > 0, "empty matmul {m}x{k}x{n}");
    assert!(dst.len() >= m * n, "matmul destination too short");
    assert!(last(m, k, lhs_cs, lhs_rs) < lhs.len(), "matmul lhs too short");
    assert!(last(k, n, rhs_cs, rhs_rs) < rhs.len(), "matmul rhs too short");
    // SAFETY: the asserts above keep every index gemm reads or writes inside the slices.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            false,
            lhs.as_ptr(),
            lhs_cs as isize,
            lhs_rs as isize,
            rhs.as_ptr(),
            rhs_cs as isize,
            rhs_rs as isize,
            0.0,
            1.0,
            false,
            false,
            false,
            par,
        )
    }
}

/// The parallelism candle's matmul would use now.
fn parallelism() -> gemm::Parallelism {
    let threads = candle_core::utils::get_num_threads();
    if threads > 1 {
        gemm::Parallelism::Rayon(threads)
    } else {
        gemm::Parallelism::None
    }
}

/// Output head of a [`Dense`] network.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum DenseHead {
    Linear,
    Sigmoid,
}

/// Layer widths and head of a network the dense path runs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Shape {
    dims: Vec<usize>,
    head: DenseHead,
}

/// An MLP's parameters as plain vectors, in [`Mlp::named_vars`] order (`l0.w`, `l0.b`, ...).
pub(crate) struct Dense {
    /// `[w0, b0, w1, b1, ...]`, each `w` row-major `[in, out]`.
    pub params: Vec<Vec<f32>>,
    shape: Shape,
}

/// What a forward pass keeps for its backward pass.
pub(crate) struct Tape {
    /// Rows in the batch.
    n: usize,
    /// The input of every layer, `[n, dims[i]]`.
    inputs: Vec<Vec<f32>>,
    /// Pre-activations of the hidden layers.
    pre: Vec<Vec<f32>>,
    /// The network's output `[n, out]`, after the head.
    pub out: Vec<f32>,
}

/// Gradients from [`Dense::backward`].
pub(crate) struct Grads {
    /// Per parameter, in [`Dense::params`] order (empty when not asked for).
    pub params: Vec<Vec<f32>>,
    /// With respect to the input, `[n, in]` (empty when not asked for).
    pub input: Vec<f32>,
}

impl Shape {
    /// The shape of `m`; an error for networks [`Dense::supports`] refuses.
    pub fn of(m: &Mlp) -> Result<Self> {
        if !Dense::supports(m) {
            bail!("the dense path runs ReLU networks without layer norm and a linear or sigmoid head");
        }
        let mut dims = vec![m.in_dim()];
        dims.extend(&m.config().hidden);
        dims.push(m.out_dim());
        let head = if m.config().head == Head::Sigmoid {
            DenseHead::Sigmoid
        } else {
            DenseHead::Linear
        };
        Ok(Self { dims, head })
    }

    fn layers(&self) -> usize {
        self.dims.len() - 1
    }

    /// Forward pass of the network with `params` (in [`Dense::params`] order) on `n` rows of
    /// `x` (`[n, in]`), as `Mlp::forward`.
    pub fn forward(&self, params: &[&[f32]], x: &[f32], n: usize) -> Tape {
        let par = parallelism();
        let mut tape = Tape {
            n,
            inputs: Vec::with_capacity(self.layers()),
            pre: Vec::with_capacity(self.layers() - 1),
            out: Vec::new(),
        };
        let mut h = x.to_vec();
        for i in 0..self.layers() {
            let (fi, fo) = (self.dims[i], self.dims[i + 1]);
            let (w, b) = (params[2 * i], params[2 * i + 1]);
            let mut z = vec![0.0f32; n * fo];
            matmul(par, &mut z, (n, fo, fi), &h, (1, fi), w, (1, fo));
            // The bias arrives through `ones.matmul(b)`, whose k = 1 product is `b` exactly.
            for row in z.chunks_exact_mut(fo) {
                row.iter_mut().zip(b).for_each(|(x, b)| *x += b);
            }
            tape.inputs.push(h);
            if i + 1 < self.layers() {
                h = z.iter().map(|&v| v.max(0.0)).collect();
                tape.pre.push(z);
            } else {
                h = match self.head {
                    DenseHead::Linear => z,
                    DenseHead::Sigmoid => z.iter().map(|&v| 1.0 / ((-v).exp() + 1.0)).collect(),
                };
            }
        }
        tape.out = h;
        tape
    }

    /// Backward pass from `grad_out` (`[n, out]`, the loss gradient at the output): parameter
    /// gradients with `want_params`, the input gradient with `want_input`.
    pub fn backward(&self, params: &[&[f32]], tape: &Tape, grad_out: &[f32], want_params: bool, want_input: bool) -> Grads {
        let (n, par) = (tape.n, parallelism());
        let mut g: Vec<f32> = match self.head {
            DenseHead::Linear => grad_out.to_vec(),
            // candle-nn's sigmoid backward: grad * ((1 - s) * s).
            DenseHead::Sigmoid => grad_out.iter().zip(&tape.out).map(|(g, s)| g * ((1.0 - s) * s)).collect(),
        };
        let mut grads = if want_params {
            vec![Vec::new(); 2 * self.layers()]
        } else {
            Vec::new()
        };
        let mut input = Vec::new();
        let ones = vec![1.0f32; n];
        for i in (0..self.layers()).rev() {
            let (fi, fo) = (self.dims[i], self.dims[i + 1]);
            if want_params {
                // x^T g (x^T is a transposed view: column stride fi, row stride 1) and 1^T g.
                let mut gw = vec![0.0f32; fi * fo];
                matmul(par, &mut gw, (fi, fo, n), &tape.inputs[i], (fi, 1), &g, (1, fo));
                let mut gb = vec![0.0f32; fo];
                matmul(par, &mut gb, (1, fo, n), &ones, (1, 1), &g, (1, fo));
                grads[2 * i] = gw;
                grads[2 * i + 1] = gb;
            }
            if i == 0 && !want_input {
                break;
            }
            // g W^T (W^T is a transposed view: column stride fo, row stride 1).
            let mut gx = vec![0.0f32; n * fi];
            matmul(par, &mut gx, (n, fi, fo), &g, (1, fo), params[2 * i], (fo, 1));
            if i == 0 {
                input = gx;
                break;
            }
            // candle's ReLU backward: grad * (x >= 0) as 1.0 / 0.0.
            g = gx
                .iter()
                .zip(&tape.pre[i - 1])
                .map(|(g, z)| g * if *z >= 0.0 { 1.0 } else { 0.0 })
                .collect();
        }
        Grads { params: grads, input }
    }
}

/// Run `f` on `m`'s parameters in place (read-locked, in [`Dense::params`] order), without
/// copying them out.
pub(crate) fn with_params<R>(m: &Mlp, f: impl FnOnce(&[&[f32]]) -> R) -> Result<R> {
    let vars = m.vars();
    let guards: Vec<_> = vars.iter().map(|v| v.as_tensor().storage_and_layout()).collect();
    let mut slices = Vec::with_capacity(guards.len());
    for (storage, layout) in &guards {
        let (Storage::Cpu(CpuStorage::F32(data)), Some((start, end))) = (&**storage, layout.contiguous_offsets()) else {
            bail!("the dense path reads contiguous f32 parameters on the CPU");
        };
        slices.push(&data[start..end]);
    }
    Ok(f(&slices))
}

impl Dense {
    /// Whether `m` is a network this module computes exactly as candle does.
    pub fn supports(m: &Mlp) -> bool {
        let c = m.config();
        c.activation == Activation::Relu && !c.layer_norm && matches!(c.head, Head::Linear | Head::Sigmoid)
    }

    /// A copy of `m`'s parameters; an error for networks [`Self::supports`] refuses.
    pub fn from_mlp(m: &Mlp) -> Result<Self> {
        let shape = Shape::of(m)?;
        let params = m.vars().iter().map(|v| flat(v.as_tensor())).collect::<Result<_>>()?;
        Ok(Self { params, shape })
    }

    /// Move the parameters back into `m` (the network they were copied from).
    pub fn write_to(self, m: &Mlp) -> Result<()> {
        write_params(m, self.params)
    }

    fn slices(&self) -> Vec<&[f32]> {
        self.params.iter().map(|p| p.as_slice()).collect()
    }

    /// [`Shape::forward`] with these parameters.
    pub fn forward(&self, x: &[f32], n: usize) -> Tape {
        self.shape.forward(&self.slices(), x, n)
    }

    /// [`Shape::backward`] with these parameters.
    pub fn backward(&self, tape: &Tape, grad_out: &[f32], want_params: bool, want_input: bool) -> Grads {
        self.shape.backward(&self.slices(), tape, grad_out, want_params, want_input)
    }
}

/// Set `m`'s parameters (in [`Dense::params`] order) to `values`.
pub(crate) fn write_params(m: &Mlp, values: Vec<Vec<f32>>) -> Result<()> {
    for (v, p) in m.vars().into_iter().zip(values) {
        v.set(&Tensor::from_vec(p, v.shape(), &Device::Cpu)?)?;
    }
    Ok(())
}

/// Polyak averaging of `target` towards `online` (the same architecture), `t + tau (o - t)`
/// per parameter, as `Mlp::soft_update_from`, reading both in place.
pub(crate) fn soft_update(target: &Mlp, online: &[Vec<f32>], tau: f32) -> Result<()> {
    let averaged = with_params(target, |t| {
        t.iter()
            .zip(online)
            .map(|(t, o)| t.iter().zip(o).map(|(x, y)| x + tau * (y - x)).collect::<Vec<f32>>())
            .collect::<Vec<_>>()
    })?;
    write_params(target, averaged)
}

/// Rows `[a_i, b_i]` of two row-major matrices with `n` rows, as `Tensor::cat(.., 1)`.
pub(crate) fn cat_columns(a: &[f32], a_cols: usize, b: &[f32], b_cols: usize, n: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(n * (a_cols + b_cols));
    for i in 0..n {
        out.extend_from_slice(&a[i * a_cols..(i + 1) * a_cols]);
        out.extend_from_slice(&b[i * b_cols..(i + 1) * b_cols]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::MlpConfig;
    use crate::util::rng;
    use rand::Rng;

    fn mlp(head: Head, seed: u64) -> Mlp {
        let cfg = MlpConfig {
            hidden: vec![16, 8],
            activation: Activation::Relu,
            layer_norm: false,
            head,
            final_init: 0.3,
        };
        Mlp::new(7, 3, &cfg, &mut rng(seed, 0)).unwrap()
    }

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn forward_and_backward_match_candle_bit_for_bit() {
        for head in [Head::Linear, Head::Sigmoid] {
            let m = mlp(head.clone(), 3);
            let n = 5;
            let mut r = rng(9, 0);
            let x: Vec<f32> = (0..n * 7).map(|_| r.random_range(-2.0..2.0)).collect();
            let w: Vec<f32> = (0..n * 3).map(|_| r.random_range(-1.0..1.0)).collect();
            // candle: loss = sum(out * w), so d loss / d out = w.
            let xt = candle_core::Var::from_tensor(&Tensor::from_slice(&x, (n, 7), &Device::Cpu).unwrap()).unwrap();
            let wt = Tensor::from_slice(&w, (n, 3), &Device::Cpu).unwrap();
            let out = m.forward(xt.as_tensor()).unwrap();
            let grads = (&out * &wt).unwrap().sum_all().unwrap().backward().unwrap();

            let d = Dense::from_mlp(&m).unwrap();
            let tape = d.forward(&x, n);
            assert_eq!(bits(&tape.out), bits(&flat(&out).unwrap()), "{head:?} forward");
            let g = d.backward(&tape, &w, true, true);
            for (i, v) in m.vars().iter().enumerate() {
                let want = flat(grads.get(v.as_tensor()).unwrap()).unwrap();
                assert_eq!(bits(&g.params[i]), bits(&want), "{head:?} parameter {i}");
            }
            let want = flat(grads.get(xt.as_tensor()).unwrap()).unwrap();
            assert_eq!(bits(&g.input), bits(&want), "{head:?} input gradient");
            // `Mlp::forward_row` takes this path for one row.
            let row = m.forward(&Tensor::from_slice(&x[..7], (1, 7), &Device::Cpu).unwrap()).unwrap();
            assert_eq!(
                bits(&m.forward_row(&x[..7]).unwrap()),
                bits(&flat(&row).unwrap()),
                "{head:?} one row"
            );
        }
    }

    #[test]
    fn refuses_networks_it_does_not_compute_exactly() {
        let cfg = MlpConfig {
            hidden: vec![4],
            activation: Activation::Elu,
            layer_norm: false,
            head: Head::Linear,
            final_init: 0.3,
        };
        let m = Mlp::new(2, 1, &cfg, &mut rng(0, 0)).unwrap();
        assert!(!Dense::supports(&m));
        assert!(Dense::from_mlp(&m).is_err());
    }

    #[test]
    fn write_to_round_trips_and_soft_update_matches_mlp() {
        let (a, b) = (mlp(Head::Sigmoid, 1), mlp(Head::Sigmoid, 2));
        let c = mlp(Head::Sigmoid, 1);
        soft_update(&c, &Dense::from_mlp(&b).unwrap().params, 0.01).unwrap();
        a.soft_update_from(&b, 0.01).unwrap();
        let bits_of = |m: &Mlp| Dense::from_mlp(m).unwrap().params.iter().map(|p| bits(p)).collect::<Vec<_>>();
        assert_eq!(bits_of(&c), bits_of(&a));
        let d = mlp(Head::Sigmoid, 5);
        Dense::from_mlp(&b).unwrap().write_to(&d).unwrap();
        assert_eq!(bits_of(&d), bits_of(&b));
        let in_place = with_params(&b, |p| p.iter().map(|p| p.to_vec()).collect::<Vec<_>>()).unwrap();
        assert_eq!(in_place, Dense::from_mlp(&b).unwrap().params);
    }
}
