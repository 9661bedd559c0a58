//! SAC's networks and one update: a categorical actor over `n` actions, twin critics with
//! targets, the temperature, each with its Adam.

use super::SacConfig;
use crate::nn::io::{load_tensors, save_tensors};
use crate::nn::trio::{counter_tensor, read_counter};
use crate::nn::{Activation, Adam, AdamConfig, Head, Mlp, MlpConfig};
use crate::run::Batch;
use crate::util::{Rng, argmax};
use anyhow::Result;
use candle_core::{D, Device, Tensor, Var};
use rand::Rng as _;
use std::collections::HashMap;
use std::path::Path;

/// A discrete SAC agent.
pub struct SacAgent {
    actor: Mlp,
    actor_opt: Adam,
    q1: Mlp,
    q1_target: Mlp,
    q2: Mlp,
    q2_target: Mlp,
    q_opt: Adam,
    log_alpha: Var,
    alpha_opt: Adam,
    cfg: SacConfig,
    obs_dim: usize,
    n: usize,
    target_entropy: f64,
    updates: u64,
}

/// What one update measured.
#[derive(Debug, Clone, Copy)]
pub struct SacLosses {
    /// The two critics' mean squared TD errors, summed.
    pub qf_loss: f32,
    /// The actor's loss, `E[pi (alpha log pi - min Q)]`.
    pub actor_loss: f32,
}

fn mlp(cfg: &SacConfig, final_init: f32) -> MlpConfig {
    MlpConfig {
        hidden: cfg.hidden.clone(),
        activation: Activation::Relu,
        layer_norm: false,
        layer_norm_primitives: false,
        head: Head::Linear,
        final_init,
    }
}

impl SacAgent {
    /// Fresh networks for `obs_dim` observations and `n` actions.
    pub fn new(obs_dim: usize, n: usize, cfg: &SacConfig, rng: &mut Rng) -> Result<Self> {
        let actor = Mlp::new(obs_dim, n, &mlp(cfg, 3e-3), rng)?;
        let q1 = Mlp::new(obs_dim, n, &mlp(cfg, 3e-3), rng)?;
        let q2 = Mlp::new(obs_dim, n, &mlp(cfg, 3e-3), rng)?;
        let (q1_target, q2_target) = (
            Mlp::new(obs_dim, n, &mlp(cfg, 3e-3), rng)?,
            Mlp::new(obs_dim, n, &mlp(cfg, 3e-3), rng)?,
        );
        q1_target.copy_from(&q1)?;
        q2_target.copy_from(&q2)?;
        let q_vars: Vec<&Var> = q1.vars().into_iter().chain(q2.vars()).collect();
        // CleanRL starts a tuned temperature at log alpha = 0.
        let start = if cfg.autotune { 0.0 } else { cfg.alpha.ln() as f32 };
        let log_alpha = Var::from_tensor(&Tensor::from_slice(&[start], 1, &Device::Cpu)?)?;
        Ok(Self {
            actor_opt: Adam::new(&actor.vars(), AdamConfig::with_lr(cfg.policy_lr)),
            q_opt: Adam::new(&q_vars, AdamConfig::with_lr(cfg.q_lr)),
            alpha_opt: Adam::new(&[&log_alpha], AdamConfig::with_lr(cfg.policy_lr)),
            actor,
            q1,
            q1_target,
            q2,
            q2_target,
            log_alpha,
            cfg: cfg.clone(),
            obs_dim,
            n,
            target_entropy: cfg.target_entropy_scale * (n as f64).ln(),
            updates: 0,
        })
    }

    /// The temperature now.
    pub fn alpha(&self) -> Result<f32> {
        Ok(self.log_alpha.as_tensor().exp()?.to_vec1::<f32>()?[0])
    }

    /// The actor's logits for one observation.
    pub fn logits(&self, obs: &[f32]) -> Result<Vec<f32>> {
        self.actor.forward_row(obs)
    }

    /// The greedy action: the most probable one.
    pub fn act(&self, obs: &[f32]) -> Result<usize> {
        Ok(argmax(&self.logits(obs)?))
    }

    /// An action drawn from the policy.
    pub fn act_sampled(&self, obs: &[f32], rng: &mut Rng) -> Result<usize> {
        let logits = self.logits(obs)?;
        let top = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let w: Vec<f64> = logits.iter().map(|&l| f64::from(l - top).exp()).collect();
        let mut x = rng.random::<f64>() * w.iter().sum::<f64>();
        for (i, wi) in w.iter().enumerate() {
            if x < *wi {
                return Ok(i);
            }
            x -= wi;
        }
        Ok(self.n - 1)
    }

    /// `min(Q1, Q2)` of every action at one observation.
    pub fn q_min(&self, obs: &[f32]) -> Result<Vec<f32>> {
        let (a, b) = (self.q1.forward_row(obs)?, self.q2.forward_row(obs)?);
        Ok(a.iter().zip(&b).map(|(x, y)| x.min(*y)).collect())
    }

    /// One update on a batch whose action column holds action indices.
    pub fn update(&mut self, b: &Batch) -> Result<SacLosses> {
        let (n, cpu) = (b.n, &Device::Cpu);
        let obs = Tensor::from_slice(&b.obs, (n, self.obs_dim), cpu)?;
        let next = Tensor::from_slice(&b.next_obs, (n, self.obs_dim), cpu)?;
        let one_hot: Vec<f32> = (0..n)
            .flat_map(|i| {
                let a = b.act[i] as usize;
                (0..self.n).map(move |j| f32::from(u8::from(j == a)))
            })
            .collect();
        let one_hot = Tensor::from_vec(one_hot, (n, self.n), cpu)?;
        let rew = (Tensor::from_slice(&b.rew, n, cpu)? * self.cfg.reward_scale)?;
        let not_done = Tensor::from_slice(&b.done, n, cpu)?.affine(-1.0, 1.0)?;
        let alpha = f64::from(self.alpha()?);
        // The soft target: E_{a'~pi}[min Q_target(s', a') - alpha log pi(a'|s')].
        let next_logp = candle_nn::ops::log_softmax(&self.actor.forward_detached(&next)?, D::Minus1)?;
        let next_q = self
            .q1_target
            .forward_detached(&next)?
            .minimum(&self.q2_target.forward_detached(&next)?)?;
        let soft = (next_logp.exp()? * (next_q - (&next_logp * alpha)?)?)?.sum(1)?;
        let y = (rew + (not_done * soft)?.affine(self.cfg.gamma, 0.0)?)?;
        let q_a = |q: &Mlp| -> Result<Tensor> { Ok((q.forward(&obs)? * &one_hot)?.sum(1)?) };
        let qf_loss = ((q_a(&self.q1)? - &y)?.sqr()?.mean_all()? + (q_a(&self.q2)? - &y)?.sqr()?.mean_all()?)?;
        let grads = qf_loss.backward()?;
        let q_vars: Vec<&Var> = self.q1.vars().into_iter().chain(self.q2.vars()).collect();
        self.q_opt.step(&q_vars, &grads)?;
        // The actor: E_s sum_a pi(a|s) (alpha log pi(a|s) - min Q(s, a)), the critics fixed.
        let logp = candle_nn::ops::log_softmax(&self.actor.forward(&obs)?, D::Minus1)?;
        let probs = logp.exp()?;
        let q_min = self.q1.forward_detached(&obs)?.minimum(&self.q2.forward_detached(&obs)?)?;
        let actor_loss = (&probs * ((&logp * alpha)? - q_min)?)?.sum(1)?.mean_all()?;
        let grads = actor_loss.backward()?;
        self.actor_opt.step(&self.actor.vars(), &grads)?;
        if self.cfg.autotune {
            // CleanRL's: E[pi (-alpha (log pi + target entropy))], pi and log pi fixed.
            let gap = (logp.detach() + self.target_entropy)?;
            let weighted = (probs.detach() * gap)?;
            let alpha_loss = weighted.broadcast_mul(&self.log_alpha.as_tensor().exp()?.neg()?)?.mean_all()?;
            let grads = alpha_loss.backward()?;
            self.alpha_opt.step(&[&self.log_alpha], &grads)?;
        }
        self.updates += 1;
        Ok(SacLosses {
            qf_loss: qf_loss.to_scalar()?,
            actor_loss: actor_loss.to_scalar()?,
        })
    }

    /// Move the targets toward the critics (`tau`; 1 copies them).
    pub fn update_targets(&mut self) -> Result<()> {
        for (t, q) in [(&self.q1_target, &self.q1), (&self.q2_target, &self.q2)] {
            if self.cfg.tau >= 1.0 {
                t.copy_from(q)?;
            } else {
                t.soft_update_from(q, self.cfg.tau as f32)?;
            }
        }
        Ok(())
    }

    /// Save networks, targets, optimizers and the temperature.
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut m: HashMap<String, Tensor> = HashMap::new();
        m.extend(self.actor.tensors("actor"));
        m.extend(self.actor_opt.tensors("actor_opt")?);
        for (name, net) in [
            ("q1", &self.q1),
            ("q1_target", &self.q1_target),
            ("q2", &self.q2),
            ("q2_target", &self.q2_target),
        ] {
            m.extend(net.tensors(name));
        }
        m.extend(self.q_opt.tensors("q_opt")?);
        m.insert("log_alpha".into(), self.log_alpha.as_tensor().clone());
        m.extend(self.alpha_opt.tensors("alpha_opt")?);
        m.insert("updates".into(), counter_tensor(self.updates)?);
        save_tensors(&m, path)
    }

    /// Load a checkpoint (the optimizers only `with_optimizer`); mismatches name the file.
    pub fn load(&mut self, path: &Path, with_optimizer: bool) -> Result<()> {
        let m = load_tensors(path)?;
        let src = path.display().to_string();
        self.actor.load("actor", &m, &src)?;
        for (name, net) in [
            ("q1", &self.q1),
            ("q1_target", &self.q1_target),
            ("q2", &self.q2),
            ("q2_target", &self.q2_target),
        ] {
            net.load(name, &m, &src)?;
        }
        let log_alpha = m.get("log_alpha").ok_or_else(|| anyhow::anyhow!("{src}: no tensor log_alpha"))?;
        if log_alpha.dims() != [1] {
            anyhow::bail!("{src}: tensor log_alpha has shape {:?}, expected [1]", log_alpha.dims());
        }
        self.log_alpha.set(&log_alpha.to_dtype(candle_core::DType::F32)?)?;
        if with_optimizer {
            self.actor_opt.load("actor_opt", &m, &src)?;
            self.q_opt.load("q_opt", &m, &src)?;
            self.alpha_opt.load("alpha_opt", &m, &src)?;
            if let Some(u) = read_counter(&m, "updates")? {
                self.updates = u;
            }
        }
        Ok(())
    }
}
