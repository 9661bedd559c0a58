//! PPO's policy heads: what the actor's outputs mean, how an action is drawn from them, and
//! the log-probability and entropy the loss differentiates (on candle tensors).
//!
//! | head | actor outputs per action entry | action | greedy |
//! |---|---|---|---|
//! | categorical | one logit per choice | an index | the argmax |
//! | Bernoulli | a logit `l`, `P(high) = sigmoid(l)` | the entry's low or high bound | high where `l > 0` |
//! | Gaussian | a mean (plus a learned, state-free log std) | the sample, clipped to the box by the env | the mean |
//! | Beta | `a, b = 1 + softplus(.)` | `low + x (high - low)`, `x ~ Beta(a, b)` | the mean `a / (a + b)` |
//!
//! The stored action is the head's own (the Bernoulli's 0/1, the Gaussian's unclipped sample,
//! the Beta's `x`); [`PolicyHead::env_action`] maps it onto the env's.

use crate::env::ActionSpace;
use anyhow::{Result, bail};
use candle_core::{D, Tensor};
use rand::Rng as _;
use rand_distr::{Beta, Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// A PPO policy head (`ppo.head`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PolicyHead {
    /// Categorical for a discrete env, Gaussian for a box.
    #[default]
    Auto,
    /// A softmax over a discrete env's choices.
    Categorical,
    /// Each entry of a box at its low or high bound, on with probability `sigmoid(logit)`:
    /// the 2017 winner's muscles.
    Bernoulli,
    /// A diagonal Gaussian with a state-independent log standard deviation (CleanRL's).
    Gaussian,
    /// A Beta distribution on each entry's interval (Chou et al. 2017).
    Beta,
}

impl PolicyHead {
    /// The head for an action space (`auto` resolved), or an error naming the mismatch.
    pub fn resolve(self, space: &ActionSpace) -> Result<Self> {
        Ok(match (self, space) {
            (Self::Auto, ActionSpace::Discrete(_)) => Self::Categorical,
            (Self::Auto, ActionSpace::Box { .. }) => Self::Gaussian,
            (Self::Categorical, ActionSpace::Box { .. }) => {
                bail!("ppo.head = \"categorical\" needs discrete actions; this env's are a box")
            }
            (h, ActionSpace::Discrete(_)) if h != Self::Categorical => {
                bail!(
                    "ppo.head = {:?} needs a box of actions; this env's are discrete (use \"categorical\")",
                    h
                )
            }
            (h, _) => h,
        })
    }

    /// Actor outputs for `space`.
    pub fn outputs(self, space: &ActionSpace) -> usize {
        match (self, space) {
            (Self::Beta, ActionSpace::Box { low, .. }) => 2 * low.len(),
            (_, s) => s.size(),
        }
    }

    /// Entries of a stored action.
    pub fn action_width(self, space: &ActionSpace) -> usize {
        match space {
            ActionSpace::Discrete(_) => 1,
            ActionSpace::Box { low, .. } => low.len(),
        }
    }

    /// Draw one action from row `out` of the actor's outputs (`log_std` for the Gaussian).
    pub fn sample(self, out: &[f32], log_std: &[f32], rng: &mut crate::util::Rng) -> Vec<f32> {
        match self {
            Self::Categorical | Self::Auto => {
                let max = out.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
                let w: Vec<f64> = out.iter().map(|&l| f64::from(l - max).exp()).collect();
                let mut u = rng.random::<f64>() * w.iter().sum::<f64>();
                for (i, wi) in w.iter().enumerate() {
                    if u < *wi {
                        return vec![i as f32];
                    }
                    u -= wi;
                }
                vec![(w.len() - 1) as f32]
            }
            Self::Bernoulli => out
                .iter()
                .map(|&l| f32::from(rng.random::<f64>() < 1.0 / (1.0 + f64::from(-l).exp())))
                .collect(),
            Self::Gaussian => out
                .iter()
                .zip(log_std)
                .map(|(&m, &s)| {
                    let n: f64 = StandardNormal.sample(rng);
                    (f64::from(m) + f64::from(s).exp() * n) as f32
                })
                .collect(),
            Self::Beta => {
                let d = out.len() / 2;
                (0..d)
                    .map(|i| {
                        let (a, b) = (1.0 + softplus(f64::from(out[i])), 1.0 + softplus(f64::from(out[d + i])));
                        let x: f64 = Beta::new(a, b).expect("a, b >= 1").sample(rng);
                        x.clamp(1e-6, 1.0 - 1e-6) as f32
                    })
                    .collect()
            }
        }
    }

    /// The greedy action of row `out`.
    pub fn greedy(self, out: &[f32]) -> Vec<f32> {
        match self {
            Self::Categorical | Self::Auto => vec![crate::util::argmax(out) as f32],
            Self::Bernoulli => out.iter().map(|&l| f32::from(l > 0.0)).collect(),
            Self::Gaussian => out.to_vec(),
            Self::Beta => {
                let d = out.len() / 2;
                (0..d)
                    .map(|i| {
                        let (a, b) = (1.0 + softplus(f64::from(out[i])), 1.0 + softplus(f64::from(out[d + i])));
                        (a / (a + b)) as f32
                    })
                    .collect()
            }
        }
    }

    /// The env's action for a stored one.
    pub fn env_action(self, a: &[f32], space: &ActionSpace) -> Vec<f32> {
        match (self, space) {
            (Self::Bernoulli | Self::Beta, ActionSpace::Box { low, high }) => {
                a.iter().zip(low.iter().zip(high)).map(|(&x, (&l, &h))| l + x * (h - l)).collect()
            }
            (Self::Gaussian, ActionSpace::Box { low, high }) => {
                a.iter().zip(low.iter().zip(high)).map(|(&x, (&l, &h))| x.clamp(l, h)).collect()
            }
            _ => a.to_vec(),
        }
    }

    /// `(log_prob [n], entropy [n])` of actions `act` (`[n, width]`) under actor outputs `out`
    /// (`[n, outputs]`); `log_std` `[1, d]` for the Gaussian.
    pub fn log_prob_entropy(self, out: &Tensor, act: &Tensor, log_std: Option<&Tensor>) -> Result<(Tensor, Tensor)> {
        Ok(match self {
            Self::Categorical | Self::Auto => {
                let logp_all = candle_nn::ops::log_softmax(out, D::Minus1)?;
                let idx = act.to_dtype(candle_core::DType::U32)?;
                let logp = logp_all.gather(&idx, D::Minus1)?.squeeze(D::Minus1)?;
                let ent = (logp_all.exp()? * &logp_all)?.sum(D::Minus1)?.neg()?;
                (logp, ent)
            }
            Self::Bernoulli => {
                // log P(1) = -softplus(-l), log P(0) = -softplus(l); H = softplus(l) - l sigmoid(l).
                let (sp_pos, sp_neg) = (softplus_t(out)?, softplus_t(&out.neg()?)?);
                let one_minus = act.affine(-1.0, 1.0)?;
                let logp = ((act * &sp_neg)? + (one_minus * &sp_pos)?)?.neg()?.sum(D::Minus1)?;
                let ent = (&sp_pos - (out * candle_nn::ops::sigmoid(out)?)?)?.sum(D::Minus1)?;
                (logp, ent)
            }
            Self::Gaussian => {
                let Some(ls) = log_std else {
                    bail!("the Gaussian head needs its log std")
                };
                let var = ls.affine(2.0, 0.0)?.exp()?;
                let z = (act - out)?.sqr()?.broadcast_div(&var)?;
                let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
                let logp = ((z * -0.5)?.broadcast_sub(ls)? - half_log_2pi)?.sum(D::Minus1)?;
                let ent_row = (ls + (0.5 + half_log_2pi))?.sum(D::Minus1)?;
                let n = out.dim(0)?;
                (logp, ent_row.broadcast_as(n)?.contiguous()?)
            }
            Self::Beta => {
                let d = out.dim(1)? / 2;
                let a = (softplus_t(&out.narrow(1, 0, d)?)? + 1.0)?;
                let b = (softplus_t(&out.narrow(1, d, d)?)? + 1.0)?;
                let lbeta = ((lgamma_t(&a)? + lgamma_t(&b)?)? - lgamma_t(&(&a + &b)?)?)?;
                let (ln_x, ln_1mx) = (act.log()?, act.affine(-1.0, 1.0)?.log()?);
                let logp = ((((&a - 1.0)? * ln_x)? + ((&b - 1.0)? * ln_1mx)?)? - &lbeta)?.sum(D::Minus1)?;
                let ab = (&a + &b)?;
                let ent = (((&lbeta - ((&a - 1.0)? * digamma_t(&a)?)?)? - ((&b - 1.0)? * digamma_t(&b)?)?)?
                    + ((&ab - 2.0)? * digamma_t(&ab)?)?)?
                .sum(D::Minus1)?;
                (logp, ent)
            }
        })
    }
}

fn softplus(x: f64) -> f64 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}

/// `max(x, 0) + ln(1 + exp(-|x|))`, differentiable everywhere it matters.
fn softplus_t(x: &Tensor) -> Result<Tensor> {
    Ok((x.relu()? + (x.abs()?.neg()?.exp()? + 1.0)?.log()?)?)
}

/// `ln Gamma(x)` for `x >= 1` from differentiable elementary operations: six steps of the
/// recurrence `lnG(x) = lnG(x + 6) - ln(x (x+1) ... (x+5))`, then Stirling's series at `z >= 7`
/// (error below 1e-10).
fn lgamma_t(x: &Tensor) -> Result<Tensor> {
    let mut prod = x.clone();
    for k in 1..6 {
        prod = (prod * (x + k as f64)?)?;
    }
    let z = (x + 6.0)?;
    let inv = z.recip()?;
    let inv2 = inv.sqr()?;
    let series = (&inv * ((&inv2 * ((&inv2 * (1.0 / 1260.0))? - 1.0 / 360.0)?)? + 1.0 / 12.0)?)?;
    let stirling = (((((&z - 0.5)? * z.log()?)? - &z)? + 0.5 * (2.0 * std::f64::consts::PI).ln())? + series)?;
    Ok((stirling - prod.log()?)?)
}

/// The digamma function `psi(x)` for `x >= 1`: the recurrence six steps up, then its
/// asymptotic series (error below 1e-10).
fn digamma_t(x: &Tensor) -> Result<Tensor> {
    let mut shift = x.recip()?;
    for k in 1..6 {
        shift = (shift + (x + k as f64)?.recip()?)?;
    }
    let z = (x + 6.0)?;
    let inv = z.recip()?;
    let inv2 = inv.sqr()?;
    let series = (&inv2 * ((&inv2 * ((&inv2 * (-1.0 / 252.0))? + 1.0 / 120.0)?)? - 1.0 / 12.0)?)?;
    Ok((((z.log()? - (inv * 0.5)?)? + series)? - shift)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    fn t(v: &[f32], shape: (usize, usize)) -> Tensor {
        Tensor::from_slice(v, shape, &Device::Cpu).unwrap()
    }

    #[test]
    fn special_functions_match_known_values() {
        let x = t(&[1.0, 1.5, 2.0, 3.7, 10.0], (1, 5));
        let lg: Vec<f32> = lgamma_t(&x).unwrap().flatten_all().unwrap().to_vec1().unwrap();
        // ln Gamma: 0, ln(sqrt(pi)/2), 0, ln(Gamma(3.7)), ln(9!).
        let expect = [0.0, -0.120_782_24, 0.0, 1.428_072_3, 12.801_827];
        for (a, b) in lg.iter().zip(expect) {
            assert!((a - b).abs() < 1e-4, "{lg:?}");
        }
        let dg: Vec<f32> = digamma_t(&x).unwrap().flatten_all().unwrap().to_vec1().unwrap();
        let expect = [-0.577_215_7, 0.036_489_97, 0.422_784_34, 1.167_153_5, 2.251_752_6];
        for (a, b) in dg.iter().zip(expect) {
            assert!((a - b).abs() < 1e-4, "{dg:?}");
        }
    }

    /// Each head's log-probability sums to one over its support (numerically), its entropy is
    /// the expectation of `-log p`, and samples follow the distribution.
    #[test]
    fn heads_are_normalised_distributions() {
        // Bernoulli with logit 0.7: P(1) = sigmoid(0.7).
        let out = t(&[0.7, 0.7], (2, 1));
        let act = t(&[1.0, 0.0], (2, 1));
        let (lp, ent) = PolicyHead::Bernoulli.log_prob_entropy(&out, &act, None).unwrap();
        let lp: Vec<f32> = lp.to_vec1().unwrap();
        let p = 1.0 / (1.0 + (-0.7f32).exp());
        assert!((lp[0].exp() - p).abs() < 1e-6 && (lp[1].exp() - (1.0 - p)).abs() < 1e-6);
        let h: f32 = ent.to_vec1::<f32>().unwrap()[0];
        assert!((h - (-p * p.ln() - (1.0 - p) * (1.0 - p).ln())).abs() < 1e-6);
        // Categorical over three logits.
        let out = t(&[0.1, -1.0, 2.0, 0.1, -1.0, 2.0, 0.1, -1.0, 2.0], (3, 3));
        let act = t(&[0.0, 1.0, 2.0], (3, 1));
        let (lp, ent) = PolicyHead::Categorical.log_prob_entropy(&out, &act, None).unwrap();
        let total: f32 = lp.to_vec1::<f32>().unwrap().iter().map(|l| l.exp()).sum();
        assert!((total - 1.0).abs() < 1e-5);
        let h = ent.to_vec1::<f32>().unwrap()[0];
        let ps: Vec<f32> = lp.to_vec1::<f32>().unwrap().iter().map(|l| l.exp()).collect();
        assert!((h + ps.iter().map(|p| p * p.ln()).sum::<f32>()).abs() < 1e-5);
        // Beta(2, 3) density at 0.3 and its entropy, by a Riemann sum over (0, 1).
        let (sa, sb) = ((2.0f64 - 1.0).exp_m1().ln(), (3.0f64 - 1.0).exp_m1().ln());
        let n = 20_000;
        let xs: Vec<f32> = (0..n).map(|i| ((i as f64 + 0.5) / n as f64) as f32).collect();
        let out = Tensor::from_vec([sa as f32, sb as f32].repeat(n), (n, 2), &Device::Cpu).unwrap();
        let act = Tensor::from_vec(xs.clone(), (n, 1), &Device::Cpu).unwrap();
        let (lp, ent) = PolicyHead::Beta.log_prob_entropy(&out, &act, None).unwrap();
        let lp: Vec<f32> = lp.to_vec1().unwrap();
        let mass: f64 = lp.iter().map(|l| f64::from(l.exp()) / n as f64).sum();
        let h: f64 = -lp.iter().map(|l| f64::from(l.exp() * l) / n as f64).sum::<f64>();
        assert!((mass - 1.0).abs() < 1e-3, "{mass}");
        assert!((h - f64::from(ent.to_vec1::<f32>().unwrap()[0])).abs() < 1e-3, "{h}");
        // Gaussian: N(0.2, e^-0.5) at 0.5.
        let (lp, _) = PolicyHead::Gaussian
            .log_prob_entropy(&t(&[0.2], (1, 1)), &t(&[0.5], (1, 1)), Some(&t(&[-0.5], (1, 1))))
            .unwrap();
        let s = (-0.5f64).exp();
        let want = -(0.3f64 * 0.3) / (2.0 * s * s) - s.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
        assert!((f64::from(lp.to_vec1::<f32>().unwrap()[0]) - want).abs() < 1e-5);
        // Bernoulli samples: the on-frequency of logit 0.7.
        let mut r = crate::util::rng(1, 0);
        let on = (0..20_000)
            .filter(|_| PolicyHead::Bernoulli.sample(&[0.7], &[], &mut r)[0] == 1.0)
            .count();
        assert!((on as f32 / 20_000.0 - p).abs() < 0.01);
    }
}
