//! Rarefaction: what a smaller sample drawn from a library's counts would show, so that
//! libraries of different sizes compare at one sample size (the paper's: one 1000-step
//! episode).

use crate::util::rng;
use anyhow::{Result, bail};
use rand::Rng as _;

/// Expected number of distinct patterns in `n` steps drawn without replacement from steps
/// with these per-pattern `counts` (Hurlbert 1971, exact):
/// `sum_i 1 - C(N - N_i, n) / C(N, n)`.
///
/// ```
/// use musclepat::harvest::rarefaction::expected_unique;
/// // Two patterns, 1 and 1 steps: one step shows one pattern, two show both.
/// assert_eq!(expected_unique(&[1, 1], 1), 1.0);
/// assert_eq!(expected_unique(&[1, 1], 2), 2.0);
/// ```
pub fn expected_unique(counts: &[u64], n: u64) -> f64 {
    let total: u64 = counts.iter().sum();
    if n >= total {
        return counts.iter().filter(|&&c| c > 0).count() as f64;
    }
    counts
        .iter()
        .filter(|&&c| c > 0)
        .map(|&c| {
            // P(pattern absent) = C(N - c, n) / C(N, n), zero once n > N - c; as a product of
            // min(c, n) ratios: prod_{k < n} (N - c - k) / (N - k) = prod_{j < c} (N - n - j) / (N - j).
            if total - c < n {
                return 1.0;
            }
            let (m, shift) = if c < n { (c, n) } else { (n, c) };
            let mut absent = 1.0f64;
            for j in 0..m {
                absent *= (total - shift - j) as f64 / (total - j) as f64;
                if absent < 1e-300 {
                    absent = 0.0;
                    break;
                }
            }
            1.0 - absent
        })
        .sum()
}

/// Expected share of a sample's `k` most frequent patterns in `n` steps drawn without
/// replacement, over `draws` samples from a seeded generator (no closed form: the top `k`
/// of a sample are not the library's).
pub fn expected_top_share(counts: &[u64], n: u64, k: usize, draws: usize) -> Result<f64> {
    let total: u64 = counts.iter().sum();
    if n == 0 || total == 0 || draws == 0 {
        bail!("a sample needs at least one step and one draw");
    }
    let n = n.min(total) as usize;
    let mut steps: Vec<u32> = counts
        .iter()
        .enumerate()
        .flat_map(|(i, &c)| std::iter::repeat_n(i as u32, c as usize))
        .collect();
    let mut r = rng(0x7a11, 0);
    let mut tally = vec![0u64; counts.len()];
    let mut sum = 0.0;
    for _ in 0..draws {
        // A partial Fisher-Yates shuffle draws n steps without replacement.
        for i in 0..n {
            let j = r.random_range(i..steps.len());
            steps.swap(i, j);
        }
        tally.iter_mut().for_each(|t| *t = 0);
        for &s in &steps[..n] {
            tally[s as usize] += 1;
        }
        let mut seen: Vec<u64> = tally.iter().copied().filter(|&t| t > 0).collect();
        seen.sort_unstable_by(|a, b| b.cmp(a));
        sum += seen.iter().take(k).sum::<u64>() as f64 / n as f64;
    }
    Ok(sum / draws as f64)
}
