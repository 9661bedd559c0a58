//! How sure an evaluation is (rliable, Agarwal et al. 2021): the interquartile mean, percentile
//! bootstrap confidence intervals, and the probability that one agent improves on another.
//! Resampling draws from a fixed seed, so the same episodes give the same interval.

use crate::util::rng;
use rand::Rng as _;

/// Bootstrap resamples behind each interval.
pub const BOOTSTRAP_RESAMPLES: usize = 2000;

/// The interquartile mean: the mean of the middle 50% of `x` (rliable's IQM, a 25% trimmed
/// mean; a value on a quartile boundary counts with its fraction). None for no values.
pub fn iqm(x: &[f64]) -> Option<f64> {
    if x.is_empty() {
        return None;
    }
    let mut v = x.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len() as f64;
    let (lo, hi) = (0.25 * n, 0.75 * n);
    // Each sorted value covers [i, i + 1) of [0, n): weigh it by its overlap with [lo, hi).
    let (sum, weight) = v.iter().enumerate().fold((0.0, 0.0), |(s, w), (i, &x)| {
        let overlap = ((i + 1) as f64).min(hi) - (i as f64).max(lo);
        if overlap > 0.0 { (s + overlap * x, w + overlap) } else { (s, w) }
    });
    Some(sum / weight)
}

/// The 95% percentile bootstrap interval of `stat` over `x` (resampled with replacement).
pub fn bootstrap_ci(x: &[f64], stat: impl Fn(&[f64]) -> f64) -> Option<[f64; 2]> {
    if x.is_empty() {
        return None;
    }
    let mut r = rng(0x5eed, 0);
    let mut sample = vec![0.0; x.len()];
    let mut stats: Vec<f64> = (0..BOOTSTRAP_RESAMPLES)
        .map(|_| {
            sample.iter_mut().for_each(|s| *s = x[r.random_range(0..x.len())]);
            stat(&sample)
        })
        .collect();
    stats.sort_by(f64::total_cmp);
    let at = |q: f64| stats[((q * (stats.len() - 1) as f64).round() as usize).min(stats.len() - 1)];
    Some([at(0.025), at(0.975)])
}

/// The mean of `x`.
pub fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len().max(1) as f64
}

/// `P(X > Y)`: the chance that an episode of agent X scores above one of agent Y, ties
/// counting half (the Mann-Whitney statistic over all pairs; rliable's probability of
/// improvement for one task). None if either side is empty.
pub fn probability_of_improvement(x: &[f64], y: &[f64]) -> Option<f64> {
    if x.is_empty() || y.is_empty() {
        return None;
    }
    let wins: f64 = x
        .iter()
        .map(|a| {
            y.iter()
                .map(|b| {
                    if a > b {
                        1.0
                    } else if a == b {
                        0.5
                    } else {
                        0.0
                    }
                })
                .sum::<f64>()
        })
        .sum();
    Some(wins / (x.len() * y.len()) as f64)
}

/// [`probability_of_improvement`] with its 95% bootstrap interval (each side resampled on its
/// own).
pub fn probability_of_improvement_ci(x: &[f64], y: &[f64]) -> Option<(f64, [f64; 2])> {
    let p = probability_of_improvement(x, y)?;
    let mut r = rng(0x5eed, 1);
    let (mut sx, mut sy) = (vec![0.0; x.len()], vec![0.0; y.len()]);
    let mut stats: Vec<f64> = (0..BOOTSTRAP_RESAMPLES)
        .map(|_| {
            sx.iter_mut().for_each(|s| *s = x[r.random_range(0..x.len())]);
            sy.iter_mut().for_each(|s| *s = y[r.random_range(0..y.len())]);
            probability_of_improvement(&sx, &sy).expect("non-empty")
        })
        .collect();
    stats.sort_by(f64::total_cmp);
    let at = |q: f64| stats[((q * (stats.len() - 1) as f64).round() as usize).min(stats.len() - 1)];
    Some((p, [at(0.025), at(0.975)]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iqm_is_the_mean_of_the_middle_half() {
        // 8 values: the middle four are 3, 4, 5, 6.
        assert_eq!(iqm(&[8.0, 1.0, 3.0, 2.0, 7.0, 4.0, 6.0, 5.0]), Some(4.5));
        // 5 values: [1.25, 3.75) covers 3/4 of the 2nd, all of the 3rd, 3/4 of the 4th.
        let v = iqm(&[1.0, 2.0, 3.0, 4.0, 100.0]).unwrap();
        assert!((v - (0.75 * 2.0 + 3.0 + 0.75 * 4.0) / 2.5).abs() < 1e-12, "{v}");
        assert_eq!(iqm(&[]), None);
        assert_eq!(iqm(&[2.5]), Some(2.5));
    }

    #[test]
    fn bootstrap_interval_holds_the_mean_and_narrows_with_more_episodes() {
        let few: Vec<f64> = (0..10).map(|i| i as f64).collect();
        let many: Vec<f64> = (0..1000).map(|i| (i % 10) as f64).collect();
        let [a, b] = bootstrap_ci(&few, mean).unwrap();
        let [c, d] = bootstrap_ci(&many, mean).unwrap();
        assert!(a < 4.5 && 4.5 < b && c < 4.5 && 4.5 < d, "{a} {b} {c} {d}");
        assert!(d - c < (b - a) / 5.0);
        assert_eq!(bootstrap_ci(&few, mean), bootstrap_ci(&few, mean), "seeded");
        assert_eq!(bootstrap_ci(&[3.0; 4], mean), Some([3.0, 3.0]));
    }

    #[test]
    fn probability_of_improvement_counts_pairs_and_ties_half() {
        assert_eq!(probability_of_improvement(&[2.0, 3.0], &[1.0, 2.0]), Some(0.875));
        assert_eq!(probability_of_improvement(&[1.0], &[1.0]), Some(0.5));
        let (p, [lo, hi]) = probability_of_improvement_ci(&[5.0; 20], &[1.0; 20]).unwrap();
        assert_eq!((p, lo, hi), (1.0, 1.0, 1.0));
        let x: Vec<f64> = (0..50).map(|i| i as f64).collect();
        let (p, [lo, hi]) = probability_of_improvement_ci(&x, &x).unwrap();
        assert!((p - 0.5).abs() < 1e-12 && lo < 0.5 && 0.5 < hi, "{p} [{lo}, {hi}]");
    }
}
