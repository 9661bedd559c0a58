//! The fused Q path's layers after the first on AVX-512, without a general matmul, and the
//! small products around it ([`product`]).
//!
//! Activations are feature-major with 16 rows to a vector (`x[k * stride + r]`). Each output
//! is one FMA chain over the inputs in order from zero, as matrixmultiply's kernels compute
//! it for up to 256 inputs (its `kc`), so the values are the sgemm path's bit for bit; what
//! goes is the packing of both operands on every call, the separate bias + ReLU pass and the
//! store and reload of the last hidden layer (the value head is summed in registers).

/// A layer after the first: `(w [in, out], b [out], in, out)`.
pub(super) type Layer = (Vec<f32>, Vec<f32>, usize, usize);

/// Rows to a vector: activation buffers are laid out with a stride that is a multiple of it.
pub(super) const LANES: usize = 16;

/// matrixmultiply's `kc` for f32: a product over more inputs sums in blocks, other bits.
const MAX_INPUTS: usize = 256;

/// Whether [`after_first`] runs these layers on this machine: AVX-512F, hidden layers of a
/// multiple of 16 outputs and at most 256 inputs, a one-value linear head.
pub(super) fn applies(rest: &[Layer]) -> bool {
    let Some(((_, _, _, head_out), hidden)) = rest.split_last() else {
        return false;
    };
    !hidden.is_empty() && *head_out == 1 && hidden.iter().all(|l| l.3.is_multiple_of(LANES) && l.2 <= MAX_INPUTS) && avx512()
}

/// Whether this CPU has AVX-512F (read once).
#[cfg(target_arch = "x86_64")]
pub(super) fn avx512() -> bool {
    static HAS: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *HAS.get_or_init(|| std::arch::is_x86_feature_detected!("avx512f"))
}

#[cfg(not(target_arch = "x86_64"))]
pub(super) fn avx512() -> bool {
    false
}

/// The layers `rest` and the value head on `rows` first-layer activations in
/// `cur[k * stride + r]` (`stride` a multiple of [`LANES`], at least `rows`); appends one
/// value per row to `q`. `cur` and `nxt` are scratch of `widest * stride` values each; their
/// entries past `rows` in each feature are computed on and discarded. Panics unless
/// [`applies`] holds.
pub(super) fn after_first(rest: &[Layer], rows: usize, stride: usize, cur: &mut Vec<f32>, nxt: &mut Vec<f32>, q: &mut Vec<f32>) {
    assert!(applies(rest), "the AVX-512 layers do not apply here");
    let widest = rest.iter().map(|l| l.2.max(l.3)).max().unwrap_or(1);
    assert!(
        stride.is_multiple_of(LANES) && stride >= rows && cur.len() >= widest * stride && nxt.len() >= widest * stride,
        "activation buffers of {} and {} for {rows} rows at stride {stride}",
        cur.len(),
        nxt.len()
    );
    let start = q.len();
    q.resize(start + stride, 0.0);
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `applies` checked AVX-512F; the asserts bound every row block (`stride`
    // values per feature, up to `widest` features) and the head's `stride` outputs.
    unsafe {
        layers_avx512(rest, stride, cur, nxt, &mut q[start..])
    };
    q.truncate(start + rows);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn layers_avx512(rest: &[Layer], stride: usize, cur: &mut Vec<f32>, nxt: &mut Vec<f32>, q: &mut [f32]) {
    use std::arch::x86_64::*;
    let (head, hidden) = rest.split_last().expect("a head");
    let (w_head, b_head) = (&head.0, head.1[0]);
    let zero = _mm512_setzero_ps();
    for (li, (w, b, inp, out)) in hidden.iter().enumerate() {
        let last = li + 1 == hidden.len();
        let (x, y) = (cur.as_ptr(), nxt.as_mut_ptr());
        for r0 in (0..stride).step_by(LANES) {
            // The value head starts from -0.0, as `Iterator::sum` and the sgemm path's do.
            let mut value = _mm512_set1_ps(-0.0);
            for c0 in (0..*out).step_by(LANES) {
                let mut acc = [zero; LANES];
                for k in 0..*inp {
                    // SAFETY (all pointer reads and writes): k < inp and c0 + 15 < out index
                    // w [inp, out]; rows r0..r0 + 16 <= stride of features < widest.
                    let xv = unsafe { _mm512_loadu_ps(x.add(k * stride + r0)) };
                    let wk = unsafe { w.as_ptr().add(k * out + c0) };
                    for (j, a) in acc.iter_mut().enumerate() {
                        *a = _mm512_fmadd_ps(xv, _mm512_set1_ps(unsafe { *wk.add(j) }), *a);
                    }
                }
                for (j, a) in acc.iter().enumerate() {
                    let h = _mm512_max_ps(_mm512_add_ps(*a, _mm512_set1_ps(b[c0 + j])), zero);
                    if last {
                        // A product, then a sum, features in order: the scalar head's rounding.
                        value = _mm512_add_ps(value, _mm512_mul_ps(h, _mm512_set1_ps(w_head[c0 + j])));
                    } else {
                        unsafe { _mm512_storeu_ps(y.add((c0 + j) * stride + r0), h) };
                    }
                }
            }
            if last {
                let v = _mm512_add_ps(value, _mm512_set1_ps(b_head));
                unsafe { _mm512_storeu_ps(q.as_mut_ptr().add(r0), v) };
            }
        }
        if !last {
            std::mem::swap(cur, nxt);
        }
    }
}

/// Whether [`product`] computes a product over `k` inputs on this machine (AVX-512F, `k` at
/// most matrixmultiply's `kc`).
pub(super) fn product_applies(k: usize) -> bool {
    k <= MAX_INPUTS && avx512()
}

/// `out[m, n] = a[m, k] x b[k, n]`: `a` at strides `(rsa, csa)`, `b`'s rows `rsb` apart with
/// contiguous columns, `out` row-major. Each output is one FMA chain over `k` in order from
/// zero, so the values are matrixmultiply's sgemm's bit for bit (`k` <= 256); without its
/// packing of both operands, which is most of a product this small. Panics unless
/// [`product_applies`] holds and the operands hold the spans.
#[allow(clippy::too_many_arguments)]
pub(super) fn product(m: usize, k: usize, n: usize, a: &[f32], (rsa, csa): (usize, usize), b: &[f32], rsb: usize, out: &mut [f32]) {
    assert!(product_applies(k), "the AVX-512 product does not apply here");
    if m == 0 || n == 0 {
        return;
    }
    assert!(
        k > 0 && a.len() > (m - 1) * rsa + (k - 1) * csa && b.len() >= (k - 1) * rsb + n && out.len() >= m * n,
        "product operands of {}, {} and {} values for [{m}, {k}] x [{k}, {n}]",
        a.len(),
        b.len(),
        out.len()
    );
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `product_applies` checked AVX-512F; the assert bounds every read of `a` and `b`
    // and every write of `out`.
    unsafe {
        product_avx512(m, k, n, a.as_ptr(), (rsa, csa), b.as_ptr(), rsb, out.as_mut_ptr())
    };
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[allow(clippy::too_many_arguments)]
unsafe fn product_avx512(
    m: usize,
    k: usize,
    n: usize,
    a: *const f32,
    (rsa, csa): (usize, usize),
    b: *const f32,
    rsb: usize,
    out: *mut f32,
) {
    use std::arch::x86_64::*;
    // Column blocks of up to 4 vectors (the last one masked where partial), 4 rows at a time:
    // 16 independent FMA chains, each B vector loaded once for the 4 rows.
    let mut c0 = 0;
    while c0 < n {
        let width = (n - c0).min(4 * LANES);
        let vectors = width.div_ceil(LANES);
        let tail = width - (vectors - 1) * LANES;
        let last_mask: __mmask16 = if tail == LANES { 0xffff } else { (1u16 << tail) - 1 };
        let masks: [__mmask16; 4] = std::array::from_fn(|v| if v + 1 == vectors { last_mask } else { 0xffff });
        let mut i0 = 0;
        while i0 < m {
            let rows = (m - i0).min(4);
            let mut acc = [[_mm512_setzero_ps(); 4]; 4];
            for kk in 0..k {
                // SAFETY (all pointer reads and writes): rows i0 + r < m, kk < k, and columns
                // c0 + 16 v + lane < n under the masks, inside the spans `product` checked.
                let brow = unsafe { b.add(kk * rsb + c0) };
                let bv: [__m512; 4] = std::array::from_fn(|v| {
                    if v < vectors {
                        unsafe { _mm512_maskz_loadu_ps(masks[v], brow.add(v * LANES)) }
                    } else {
                        _mm512_setzero_ps()
                    }
                });
                for (r, acc) in acc.iter_mut().enumerate().take(rows) {
                    let av = _mm512_set1_ps(unsafe { *a.add((i0 + r) * rsa + kk * csa) });
                    for (v, acc) in acc.iter_mut().enumerate().take(vectors) {
                        *acc = _mm512_fmadd_ps(av, bv[v], *acc);
                    }
                }
            }
            for (r, acc) in acc.iter().enumerate().take(rows) {
                let orow = unsafe { out.add((i0 + r) * n + c0) };
                for (v, acc) in acc.iter().enumerate().take(vectors) {
                    unsafe { _mm512_mask_storeu_ps(orow.add(v * LANES), masks[v], *acc) };
                }
            }
            i0 += rows;
        }
        c0 += width;
    }
}
