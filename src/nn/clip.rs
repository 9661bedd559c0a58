//! Global-norm gradient clipping, over candle's gradient store or plain arrays.

use anyhow::Result;
use candle_core::Var;
use candle_core::backprop::GradStore;

/// Scale the gradients of `vars` so their global L2 norm is at most `max` (as
/// `torch.nn.utils.clip_grad_norm_`); returns the norm before clipping.
pub fn clip_grad_norm(vars: &[&Var], grads: &mut GradStore, max: f64) -> Result<f64> {
    let mut sq = 0.0f64;
    for v in vars {
        if let Some(g) = grads.get(v.as_tensor()) {
            sq += f64::from(g.sqr()?.sum_all()?.to_scalar::<f32>()?);
        }
    }
    let norm = sq.sqrt();
    if norm > max {
        let s = max / (norm + 1e-6);
        for v in vars {
            if let Some(g) = grads.get(v.as_tensor()) {
                let scaled = (g * s)?;
                grads.insert(v.as_tensor(), scaled);
            }
        }
    }
    Ok(norm)
}

/// Scale plain gradient arrays (every array of every set) so their global L2 norm is at most
/// `max`, by `max / (norm + 1e-6)` as [`clip_grad_norm`]; the norm's squares are summed in
/// `f64`, in order.
///
/// A sum in eight lanes first decides the common case, a norm clearly below `max` (its
/// relative error is ~1e-12 against the 1e-6 margin), without the in-order sum's serial chain
/// of additions: the same result, bit for bit, at a fraction of the time.
pub fn clip_in_place(sets: &mut [&mut Vec<Vec<f32>>], max: f64) {
    let mut lanes = [0.0f64; 8];
    for g in sets.iter().flat_map(|s| s.iter()) {
        let mut chunks = g.chunks_exact(8);
        for c in &mut chunks {
            for (l, &x) in lanes.iter_mut().zip(c) {
                *l += f64::from(x) * f64::from(x);
            }
        }
        for (l, &x) in lanes.iter_mut().zip(chunks.remainder()) {
            *l += f64::from(x) * f64::from(x);
        }
    }
    if lanes.iter().sum::<f64>() < max * max * (1.0 - 1e-6) {
        return;
    }
    clip_in_order(sets, max);
}

/// [`clip_in_place`] without the eight-lane decision.
fn clip_in_order(sets: &mut [&mut Vec<Vec<f32>>], max: f64) {
    let sq: f64 = sets
        .iter()
        .flat_map(|s| s.iter())
        .flatten()
        .map(|&g| f64::from(g) * f64::from(g))
        .sum();
    let norm = sq.sqrt();
    if norm > max {
        let s = (max / (norm + 1e-6)) as f32;
        sets.iter_mut().flat_map(|s| s.iter_mut()).flatten().for_each(|g| *g *= s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_in_place_has_the_in_order_sums_bits() {
        let mut r = crate::util::rng(1, 0);
        use rand::Rng;
        for (len, scale) in [(5usize, 1.0f32), (1000, 0.1), (4099, 0.3), (17, 50.0)] {
            let a: Vec<Vec<f32>> = vec![(0..len).map(|_| r.random_range(-scale..scale)).collect(), vec![0.5; 3]];
            let b: Vec<Vec<f32>> = vec![(0..len / 2 + 1).map(|_| r.random_range(-scale..scale)).collect()];
            let norm = a
                .iter()
                .chain(&b)
                .flatten()
                .map(|&g| f64::from(g) * f64::from(g))
                .sum::<f64>()
                .sqrt();
            // Below, at and above the norm, and just around it.
            for max in [norm * 2.0, norm, norm * (1.0 - 1e-7), norm * 0.5, norm * (1.0 + 1e-7)] {
                let (mut a1, mut b1, mut a2, mut b2) = (a.clone(), b.clone(), a.clone(), b.clone());
                clip_in_place(&mut [&mut a1, &mut b1], max);
                clip_in_order(&mut [&mut a2, &mut b2], max);
                let bits = |v: &[Vec<f32>]| -> Vec<u32> { v.iter().flatten().map(|x| x.to_bits()).collect() };
                assert_eq!((bits(&a1), bits(&b1)), (bits(&a2), bits(&b2)), "len {len}, max {max} (norm {norm})");
            }
        }
    }
}
