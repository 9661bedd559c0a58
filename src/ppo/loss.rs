//! The PPO loss of one minibatch part and its gradients: the clipped surrogate, the
//! (optionally clipped) value loss and the entropy bonus, with CleanRL's diagnostics.

use super::PpoAgent;
use anyhow::Result;
use candle_core::{Device, Tensor};

/// Gather rows `idx` of a row-major `[_, width]` buffer.
fn rows(buf: &[f32], width: usize, idx: &[usize]) -> Vec<f32> {
    idx.iter().flat_map(|&i| buf[i * width..(i + 1) * width].iter().copied()).collect()
}

/// Parts each minibatch's gradient is computed in (on as many threads as there are).
pub(super) const GRAD_CHUNKS: usize = 2;

/// A rollout's buffers and what one minibatch's loss needs of them.
pub(super) struct Minibatch<'a> {
    pub(super) obs: &'a [f32],
    pub(super) act: &'a [f32],
    pub(super) logp: &'a [f32],
    pub(super) val: &'a [f32],
    pub(super) ret: &'a [f32],
    pub(super) obs_dim: usize,
    pub(super) aw: usize,
    /// The whole minibatch's size: each part's loss is its share of the minibatch mean.
    pub(super) total: usize,
    pub(super) clip: f64,
}

/// One part's gradients of the PPO loss and its share of the minibatch's scalars.
pub(super) struct ChunkGrads {
    pub(super) grads: candle_core::backprop::GradStore,
    pub(super) vars: Vec<Tensor>,
    pub(super) v_loss: f64,
    pub(super) pg_loss: f64,
    pub(super) entropy: f64,
    pub(super) old_kl: f64,
    pub(super) kl: f64,
    pub(super) clipfrac: f64,
}

impl ChunkGrads {
    /// Sum another part in (gradients and scalars; each is already its share of the mean).
    pub(super) fn add(&mut self, other: ChunkGrads) -> Result<()> {
        for v in &self.vars {
            if let Some(g) = other.grads.get(v) {
                let sum = match self.grads.get(v) {
                    Some(mine) => (mine + g)?,
                    None => g.clone(),
                };
                self.grads.insert(v, sum);
            }
        }
        self.v_loss += other.v_loss;
        self.pg_loss += other.pg_loss;
        self.entropy += other.entropy;
        self.old_kl += other.old_kl;
        self.kl += other.kl;
        self.clipfrac += other.clipfrac;
        Ok(())
    }
}

impl Minibatch<'_> {
    /// The clipped surrogate, the (optionally clipped) value loss and the entropy bonus over
    /// samples `idx` (normalised advantages `adv`), each summed and divided by the whole
    /// minibatch's size, and their gradients.
    pub(super) fn gradients(&self, agent: &PpoAgent, p: &super::PpoConfig, idx: &[usize], adv: &[f32]) -> Result<ChunkGrads> {
        let k = idx.len();
        let scale = 1.0 / self.total as f64;
        let x = Tensor::from_vec(rows(self.obs, self.obs_dim, idx), (k, self.obs_dim), &Device::Cpu)?;
        let a = Tensor::from_vec(rows(self.act, self.aw, idx), (k, self.aw), &Device::Cpu)?;
        let pick = |v: &[f32]| Tensor::from_vec(idx.iter().map(|&i| v[i]).collect::<Vec<f32>>(), k, &Device::Cpu);
        let (old_lp, old_v, ret) = (pick(self.logp)?, pick(self.val)?, pick(self.ret)?);
        let adv = Tensor::from_slice(adv, k, &Device::Cpu)?;
        let (new_lp, ent, new_v) = agent.evaluate(&x, &a)?;
        let log_ratio = (&new_lp - &old_lp)?;
        let ratio = log_ratio.exp()?;
        // Diagnostics, off the tape (CleanRL's old_approx_kl, approx_kl, clipfracs).
        let (lr_v, r_v): (Vec<f32>, Vec<f32>) = (log_ratio.detach().to_vec1()?, ratio.detach().to_vec1()?);
        let sum = |f: &dyn Fn(f32, f32) -> f64| lr_v.iter().zip(&r_v).map(|(&l, &r)| f(l, r)).sum::<f64>() * scale;
        let old_kl = sum(&|l, _| -f64::from(l));
        let kl = sum(&|l, r| f64::from(r - 1.0 - l));
        let clipfrac = sum(&|_, r| f64::from(u8::from((r - 1.0).abs() > self.clip as f32)));
        // The clipped surrogate.
        let pg1 = (adv.neg()? * &ratio)?;
        let pg2 = (adv.neg()? * ratio.clamp(1.0 - self.clip, 1.0 + self.clip)?)?;
        let pg_loss = (pg1.maximum(&pg2)?.sum_all()? * scale)?;
        // The value loss, clipped around the rollout's values.
        let v_loss = if p.clip_vloss {
            let unclipped = (&new_v - &ret)?.sqr()?;
            let clipped_v = (&old_v + (&new_v - &old_v)?.clamp(-self.clip, self.clip)?)?;
            let clipped = (clipped_v - &ret)?.sqr()?;
            (unclipped.maximum(&clipped)?.sum_all()? * (0.5 * scale))?
        } else {
            ((&new_v - &ret)?.sqr()?.sum_all()? * (0.5 * scale))?
        };
        let ent_sum = (ent.sum_all()? * scale)?;
        let loss = ((&pg_loss - (&ent_sum * p.ent_coef)?)? + (&v_loss * p.vf_coef)?)?;
        let grads = loss.backward()?;
        Ok(ChunkGrads {
            grads,
            vars: agent.vars().iter().map(|v| v.as_tensor().clone()).collect(),
            v_loss: f64::from(v_loss.to_scalar::<f32>()?),
            pg_loss: f64::from(pg_loss.to_scalar::<f32>()?),
            entropy: f64::from(ent_sum.to_scalar::<f32>()?),
            old_kl,
            kl,
            clipfrac,
        })
    }
}
