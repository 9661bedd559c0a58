//! The per-muscle advantage `u(s) . (2 p - 1)` added to Q (`dqn.branch_advantage`).

use crate::nn::{Adam, Mlp};
use anyhow::Result;
use candle_core::Tensor;

/// The per-muscle advantage of `branch_advantage`: `u(s)`, an actor-shaped network with a
/// linear head, its target and optimizer, and the action set's codes `2 p - 1`.
pub(super) struct Branch {
    pub(super) u: Mlp,
    pub(super) target: Mlp,
    pub(super) opt: Adam,
    /// `[a, P]`: column `p` is pattern `p`'s code.
    pub(super) codes_t: Tensor,
    /// `[P, a]`.
    pub(super) codes: Tensor,
    /// `[a, P]` as a plain array (the dense path's product).
    pub(super) codes_flat_t: Vec<f32>,
    /// `[P, a]` as a plain array.
    pub(super) codes_flat: Vec<f32>,
    /// `dqn.branch_centered`: the term less `|u|_1`.
    pub(super) centered: bool,
}

impl Branch {
    /// `u(s) . (2 p - 1)` for every pattern: `[n, P]` values, row-major.
    pub(super) fn values(&self, net: &Mlp, obs: &Tensor) -> Result<Vec<f32>> {
        let u = net.forward_detached(obs)?;
        let v = u.matmul(&self.codes_t)?;
        let v = if self.centered {
            v.broadcast_sub(&u.abs()?.sum_keepdim(1)?)?
        } else {
            v
        };
        Ok(v.flatten_all()?.to_vec1()?)
    }

    /// `u . (2 p_a - 1)` (centred: less `|u|_1`) for one state's advantage `u` and pattern `a`.
    pub(super) fn term(&self, u: &[f32], a: usize) -> f32 {
        let ad = u.len();
        let t: f32 = u.iter().zip(&self.codes_flat[a * ad..(a + 1) * ad]).map(|(u, c)| u * c).sum();
        if self.centered { t - self.offset(u) } else { t }
    }

    /// What centring subtracts from one state's terms: `|u|_1`.
    pub(super) fn offset(&self, u: &[f32]) -> f32 {
        u.iter().map(|x| x.abs()).sum()
    }

    /// `d term / d u_j` for pattern `a`'s code `c`: `c_j`, centred `c_j - sign(u_j)`.
    pub(super) fn grad(&self, u: f32, c: f32) -> f32 {
        if self.centered {
            c - if u > 0.0 {
                1.0
            } else if u < 0.0 {
                -1.0
            } else {
                0.0
            }
        } else {
            c
        }
    }
}
