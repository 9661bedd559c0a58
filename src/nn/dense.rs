//! Plain MLPs (ReLU hidden layers, no layer norm) run forward and backward on `gemm` directly,
//! bit for bit as candle's autograd computes them.
//!
//! A [64, 64] update through candle is ~100 tensor ops, each with its own allocation, graph
//! node and dispatch; at batch 64 that bookkeeping costs more than the arithmetic. Here each
//! product is the `gemm` call candle's CPU matmul makes (same sizes, strides and parallelism)
//! and each elementwise step is candle's formula in candle's order, so a training run gives
//! the same bytes either way (`tests/ddpg.rs` pins it).

use super::{Activation, Head, Mlp, wide};
use anyhow::{Result, bail};
use candle_core::{CpuStorage, InplaceOp1, Layout, Storage, Var};
use std::cell::RefCell;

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

/// The parallelism candle's matmul uses, read once: candle reads `RAYON_NUM_THREADS` at every
/// product, and the process sets it at start-up (`init_threads`).
fn parallelism() -> gemm::Parallelism {
    static THREADS: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    let threads = *THREADS.get_or_init(candle_core::utils::get_num_threads);
    if threads > 1 {
        gemm::Parallelism::Rayon(threads)
    } else {
        gemm::Parallelism::None
    }
}

/// Output head of a network the dense path runs.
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
    /// The head's input (the output layer's pre-activation) for a sigmoid head; empty for a
    /// linear head, whose input is `out`.
    head_in: Vec<f32>,
}

impl Tape {
    /// The head's input, `[n, out]`: the output layer's pre-activation.
    pub fn head_input(&self) -> &[f32] {
        if self.head_in.is_empty() { &self.out } else { &self.head_in }
    }
}

/// Gradients from [`Shape::backward`].
pub(crate) struct Grads {
    /// Per parameter, in [`Mlp::vars`] order (empty when not asked for).
    pub params: Vec<Vec<f32>>,
    /// With respect to the input columns asked for, `[n, cols]` (empty when none were).
    pub input: Vec<f32>,
}

impl Shape {
    /// The shape of `m`; an error for networks [`supports`] refuses.
    pub fn of(m: &Mlp) -> Result<Self> {
        if !supports(m) {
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

    /// Forward pass of the network with `params` (in [`Mlp::vars`] order) on `n` rows of
    /// `x` (`[n, in]`), as `Mlp::forward`.
    pub fn forward(&self, params: &[&[f32]], x: &[f32], n: usize) -> Tape {
        let par = parallelism();
        let mut tape = Tape {
            n,
            inputs: Vec::with_capacity(self.layers()),
            pre: Vec::with_capacity(self.layers() - 1),
            out: Vec::new(),
            head_in: Vec::new(),
        };
        let mut h = x.to_vec();
        for i in 0..self.layers() {
            let (fi, fo) = (self.dims[i], self.dims[i + 1]);
            let (w, b) = (params[2 * i], params[2 * i + 1]);
            let mut z = vec![0.0f32; n * fo];
            matmul(par, &mut z, (n, fo, fi), &h, (1, fi), w, (1, fo));
            // The bias arrives through `ones.matmul(b)`, whose k = 1 product is `b` exactly.
            wide(|| {
                for row in z.chunks_exact_mut(fo) {
                    row.iter_mut().zip(b).for_each(|(x, b)| *x += b);
                }
            });
            tape.inputs.push(h);
            if i + 1 < self.layers() {
                h = wide(|| z.iter().map(|&v| v.max(0.0)).collect());
                tape.pre.push(z);
            } else {
                h = match self.head {
                    DenseHead::Linear => z,
                    DenseHead::Sigmoid => {
                        let s = z.iter().map(|&v| 1.0 / ((-v).exp() + 1.0)).collect();
                        tape.head_in = z;
                        s
                    }
                };
            }
        }
        tape.out = h;
        tape
    }

    /// Backward pass from `grad_out` (`[n, out]`, the loss gradient at the output) and
    /// `head_grad` (a loss gradient at the head's input, if any): parameter gradients with
    /// `want_params`, the gradient with respect to the input columns `input_cols`, if any.
    ///
    /// Each input column's gradient is its own dot products over the first layer's outputs,
    /// so a range of columns has the same bits as those columns of the whole gradient.
    pub fn backward(
        &self,
        params: &[&[f32]],
        tape: &Tape,
        grad_out: &[f32],
        head_grad: Option<&[f32]>,
        want_params: bool,
        input_cols: Option<std::ops::Range<usize>>,
    ) -> Grads {
        let (n, par) = (tape.n, parallelism());
        let mut g: Vec<f32> = match self.head {
            DenseHead::Linear => grad_out.to_vec(),
            // candle-nn's sigmoid backward: grad * ((1 - s) * s).
            DenseHead::Sigmoid => grad_out.iter().zip(&tape.out).map(|(g, s)| g * ((1.0 - s) * s)).collect(),
        };
        if let Some(extra) = head_grad {
            // Two gradients meet at one node: candle adds them to a zero, hence the `+ 0.0`.
            g.iter_mut().zip(extra).for_each(|(g, e)| *g = (*g + e) + 0.0);
        }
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
            if i == 0 {
                let Some(cols) = &input_cols else { break };
                assert!(cols.start < cols.end && cols.end <= fi, "input columns {cols:?} of {fi}");
                // gemm's tiled path sums each entry over k in one block for k <= 512, in the same
                // order whatever the width; its gemv, k <= 2 and small-output (m n <= 256) paths
                // sum differently, so a width that would change path gets the whole product.
                let tiled = |width: usize| width >= 2 && n * width > 256;
                if tiled(cols.len()) && tiled(fi) && (3..=512).contains(&fo) {
                    // g W[cols]^T: the rows `cols` of W, seen transposed.
                    input = vec![0.0f32; n * cols.len()];
                    let w = &params[0][cols.start * fo..];
                    matmul(par, &mut input, (n, cols.len(), fo), &g, (1, fo), w, (fo, 1));
                    break;
                }
            }
            // g W^T (W^T is a transposed view: column stride fo, row stride 1).
            let mut gx = vec![0.0f32; n * fi];
            matmul(par, &mut gx, (n, fi, fo), &g, (1, fo), params[2 * i], (fo, 1));
            if let (0, Some(cols)) = (i, &input_cols) {
                input = gx.chunks_exact(fi).flat_map(|row| row[cols.clone()].iter().copied()).collect();
                break;
            }
            // candle's ReLU backward: grad * (x >= 0) as 1.0 / 0.0.
            g = wide(|| {
                gx.iter()
                    .zip(&tape.pre[i - 1])
                    .map(|(g, z)| g * if *z >= 0.0 { 1.0 } else { 0.0 })
                    .collect()
            });
        }
        Grads { params: grads, input }
    }
}

/// Run `f` on `m`'s parameters in place (read-locked, in [`Mlp::vars`] order), without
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

/// Whether `m` is a network this module computes exactly as candle does.
pub(crate) fn supports(m: &Mlp) -> bool {
    let c = m.config();
    c.activation == Activation::Relu && !c.layer_norm && matches!(c.head, Head::Linear | Head::Sigmoid)
}

/// `f` run on a `Var`'s f32 buffer in place, through candle's in-place op hook.
struct InPlace<F>(RefCell<F>);

impl<F: FnMut(&mut [f32])> InplaceOp1 for InPlace<F> {
    fn name(&self) -> &'static str {
        "musclepat-dense-in-place"
    }

    fn cpu_fwd(&self, storage: &mut CpuStorage, layout: &Layout) -> candle_core::Result<()> {
        let (CpuStorage::F32(data), Some((start, end))) = (storage, layout.contiguous_offsets()) else {
            return Err(candle_core::Error::Msg("the dense path writes contiguous f32 parameters".into()));
        };
        (self.0.borrow_mut())(&mut data[start..end]);
        Ok(())
    }
}

/// Run `f` on the buffer of `v` in place (write-locked): no copy out and back.
pub(crate) fn update_in_place(v: &Var, f: impl FnMut(&mut [f32])) -> Result<()> {
    Ok(v.as_tensor().inplace_op1(&InPlace(RefCell::new(f)))?)
}

/// Polyak averaging of `target` towards `online` (the same architecture), `t + tau (o - t)`
/// per parameter, as `Mlp::soft_update_from`, in place.
pub(crate) fn soft_update(target: &Mlp, online: &Mlp, tau: f32) -> Result<()> {
    let targets = target.vars();
    with_params(online, |online| {
        if targets.len() != online.len() {
            bail!("soft update between networks of {} and {} parameters", targets.len(), online.len());
        }
        for (t, o) in targets.iter().zip(online) {
            update_in_place(t, |t| wide(|| t.iter_mut().zip(*o).for_each(|(x, y)| *x = *x + tau * (y - *x))))?;
        }
        Ok(())
    })?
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
    use crate::nn::{MlpConfig, flat};
    use crate::util::rng;
    use candle_core::{Device, Tensor};
    use rand::Rng;

    /// A ReLU network the dense path runs: `inputs -> hidden -> outputs`.
    fn relu_mlp(inputs: usize, hidden: Vec<usize>, outputs: usize, head: Head, seed: u64) -> Mlp {
        let cfg = MlpConfig {
            hidden,
            activation: Activation::Relu,
            layer_norm: false,
            layer_norm_primitives: false,
            head,
            final_init: 0.3,
        };
        Mlp::new(inputs, outputs, &cfg, &mut rng(seed, 0)).unwrap()
    }

    fn mlp(head: Head, seed: u64) -> Mlp {
        relu_mlp(7, vec![16, 8], 3, head, seed)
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

            let shape = Shape::of(&m).unwrap();
            let tape = with_params(&m, |p| shape.forward(p, &x, n)).unwrap();
            assert_eq!(bits(&tape.out), bits(&flat(&out).unwrap()), "{head:?} forward");
            let g = with_params(&m, |p| shape.backward(p, &tape, &w, None, true, Some(0..7))).unwrap();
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
    fn input_columns_have_the_bits_of_the_whole_input_gradient() {
        // The runner critic's sizes, [obs 98 + action 18] -> 64 -> 64 -> 1, at batch 64 and 5:
        // every width and gemm path the guard in `backward` chooses between.
        let inputs = 116;
        let m = relu_mlp(inputs, vec![64, 64], 1, Head::Linear, 4);
        let shape = Shape::of(&m).unwrap();
        for n in [64, 5] {
            let mut r = rng(5, n as u64);
            let x: Vec<f32> = (0..n * inputs).map(|_| r.random_range(-2.0..2.0)).collect();
            let tape = with_params(&m, |p| shape.forward(p, &x, n)).unwrap();
            let grad = vec![-1.0 / n as f32; n];
            let input = |cols| with_params(&m, |p| shape.backward(p, &tape, &grad, None, false, cols).input).unwrap();
            let whole = input(Some(0..inputs));
            for width in 1..=inputs {
                for start in [0, 98.min(inputs - width), inputs - width] {
                    let cols = start..start + width;
                    let want: Vec<f32> = whole.chunks_exact(inputs).flat_map(|row| row[cols.clone()].to_vec()).collect();
                    assert_eq!(bits(&input(Some(cols.clone()))), bits(&want), "batch {n}, columns {cols:?}");
                }
            }
            assert!(input(None).is_empty());
        }
    }

    #[test]
    fn refuses_networks_it_does_not_compute_exactly() {
        let cfg = MlpConfig {
            hidden: vec![4],
            activation: Activation::Elu,
            layer_norm: false,
            layer_norm_primitives: false,
            head: Head::Linear,
            final_init: 0.3,
        };
        let m = Mlp::new(2, 1, &cfg, &mut rng(0, 0)).unwrap();
        assert!(!supports(&m));
        assert!(Shape::of(&m).is_err());
    }

    #[test]
    fn in_place_writes_and_soft_update_match_mlp() {
        let (a, b) = (mlp(Head::Sigmoid, 1), mlp(Head::Sigmoid, 2));
        let c = mlp(Head::Sigmoid, 1);
        soft_update(&c, &b, 0.01).unwrap();
        a.soft_update_from(&b, 0.01).unwrap();
        let bits_of = |m: &Mlp| m.vars().iter().map(|v| bits(&flat(v.as_tensor()).unwrap())).collect::<Vec<_>>();
        assert_eq!(bits_of(&c), bits_of(&a));
        // Each parameter of `d` set to `b`'s through its own buffer.
        let d = mlp(Head::Sigmoid, 5);
        let want: Vec<Vec<f32>> = b.vars().iter().map(|v| flat(v.as_tensor()).unwrap()).collect();
        for (v, w) in d.vars().into_iter().zip(&want) {
            update_in_place(v, |p| p.copy_from_slice(w)).unwrap();
        }
        assert_eq!(bits_of(&d), bits_of(&b));
        let in_place = with_params(&b, |p| p.iter().map(|p| p.to_vec()).collect::<Vec<_>>()).unwrap();
        assert_eq!(in_place, want);
    }
}
