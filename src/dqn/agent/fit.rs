//! The per-muscle advantage fitted to a teacher before the first decision
//! (`dqn.advantage_fit`): a regression of `u(s)` on the teacher's pattern codes.

use super::DqnAgent;
use crate::nn::{Adam, AdamConfig};
use crate::util::Rng;
use anyhow::{Result, bail};
use candle_core::{Device, Tensor};
use rand::Rng as _;

impl DqnAgent {
    /// Fit `u` to `targets` (`[n, a]`: each state's wanted advantage) at `obs` (`[n, obs]`)
    /// by `steps` Adam steps of the mean squared error on minibatches of the DQN's batch size
    /// (drawn with `rng`); the target advantage is synced to it. Returns the last loss.
    pub fn fit_advantage(&mut self, obs: &[f32], targets: &[f32], steps: u64, lr: f64, rng: &mut Rng) -> Result<f32> {
        let (obs_dim, batch) = (self.obs_dim, self.cfg.batch_size);
        let Some(br) = &mut self.branch else {
            bail!("dqn.advantage_fit needs dqn.branch_advantage = true");
        };
        let n = obs.len() / obs_dim;
        let a = br.codes.dim(1)?;
        if n == 0 || targets.len() != n * a {
            bail!("dqn.advantage_fit: {n} states and {} target values for {a} muscles", targets.len());
        }
        // Its own Adam: the TD updates' moments start fresh after the fit.
        let mut opt = Adam::new(&br.u.vars(), AdamConfig::with_lr(lr));
        let mut loss = f32::NAN;
        let (mut xb, mut yb) = (Vec::with_capacity(batch * obs_dim), Vec::with_capacity(batch * a));
        for _ in 0..steps {
            xb.clear();
            yb.clear();
            for _ in 0..batch {
                let i = rng.random_range(0..n);
                xb.extend_from_slice(&obs[i * obs_dim..(i + 1) * obs_dim]);
                yb.extend_from_slice(&targets[i * a..(i + 1) * a]);
            }
            let x = Tensor::from_slice(&xb, (batch, obs_dim), &Device::Cpu)?;
            let y = Tensor::from_slice(&yb, (batch, a), &Device::Cpu)?;
            let l = (br.u.forward(&x)? - y)?.sqr()?.mean_all()?;
            opt.step(&br.u.vars(), &l.backward()?)?;
            loss = l.to_scalar()?;
        }
        br.target.copy_from(&br.u)?;
        Ok(loss)
    }
}
