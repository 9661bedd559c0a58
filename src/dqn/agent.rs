//! A DQN agent whose actions are a fixed set of critic inputs (library patterns, or one-hot
//! codes of a discrete env's actions): `Q(s, a)` is a critic network like DDPG's, evaluated
//! for the whole set at once through [`LibraryQ`].

use super::DqnConfig;
use super::q_library::LibraryQ;
use crate::ddpg::replay::{Batch, load_tensors, save_tensors};
use crate::nn::{Adam, AdamConfig, Head, Mlp, MlpConfig};
use crate::util::Rng;
use anyhow::{Result, bail};
use candle_core::backprop::GradStore;
use candle_core::{Device, Tensor, Var};
use std::collections::HashMap;
use std::path::Path;

/// The Q-network's shape for a config.
pub fn q_mlp(cfg: &DqnConfig) -> MlpConfig {
    MlpConfig {
        hidden: cfg.hidden.clone(),
        activation: cfg.activation,
        layer_norm: cfg.layer_norm,
        head: Head::Linear,
        // A critic's output layer is initialised small, as DDPG's (so a DDPG critic and a
        // fresh one start alike).
        final_init: 3e-3,
    }
}

/// Online and target critics over an action set, with Adam.
pub struct DqnAgent {
    /// Online critic `Q(s, a)`.
    pub q: Mlp,
    target: Mlp,
    opt: Adam,
    cfg: DqnConfig,
    obs_dim: usize,
    /// The action set as seen by the online critic.
    pub lib: LibraryQ,
    lib_target: LibraryQ,
    updates: u64,
}

impl DqnAgent {
    /// A fresh agent for observations of `obs_dim` and these critic action inputs.
    pub fn new(obs_dim: usize, actions: &[Vec<f32>], cfg: &DqnConfig, rng: &mut Rng) -> Result<Self> {
        let Some(a0) = actions.first() else {
            bail!("DQN needs at least one action");
        };
        let mc = q_mlp(cfg);
        let q = Mlp::new(obs_dim + a0.len(), 1, &mc, rng)?;
        let target = Mlp::new(obs_dim + a0.len(), 1, &mc, rng)?;
        target.copy_from(&q)?;
        let opt = Adam::new(&q.vars(), AdamConfig::with_lr(cfg.lr));
        Ok(Self {
            lib: LibraryQ::new(&q, obs_dim, actions)?,
            lib_target: LibraryQ::new(&target, obs_dim, actions)?,
            q,
            target,
            opt,
            cfg: cfg.clone(),
            obs_dim,
            updates: 0,
        })
    }

    /// Gradient updates done.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Greedy action index for one observation.
    pub fn act(&self, obs: &[f32]) -> Result<usize> {
        Ok(self.lib.best(&self.q, obs)?.0)
    }

    /// Start from a DDPG run's critic (`critic.*` tensors of its `model.safetensors`); the
    /// shapes must match, else the error names the tensor. The target is synced to it.
    pub fn init_critic_from(&mut self, model: &Path) -> Result<()> {
        let m = load_tensors(model)?;
        self.q.load("critic", &m, &model.display().to_string())?;
        self.lib.refresh(&self.q)?;
        self.target.copy_from(&self.q)?;
        self.lib_target.refresh(&self.target)
    }

    /// Copy the online critic into the target (`tau = 1`) or Polyak-average it.
    pub fn sync_target(&mut self) -> Result<()> {
        if self.cfg.tau >= 1.0 {
            self.target.copy_from(&self.q)?;
        } else {
            self.target.soft_update_from(&self.q, self.cfg.tau as f32)?;
        }
        self.lib_target.refresh(&self.target)
    }

    /// One update on a batch whose action rows are `[index, k]`: the action's index in the set
    /// and the number of rewards summed into the transition (n-step). Returns the loss.
    pub fn update(&mut self, b: &Batch) -> Result<f32> {
        let n = b.n;
        let dev = &Device::Cpu;
        let obs = Tensor::from_slice(&b.obs, (n, self.obs_dim), dev)?;
        let idx: Vec<u32> = (0..n).map(|i| b.act[2 * i] as u32).collect();
        let disc: Vec<f32> = (0..n)
            .map(|i| (1.0 - b.done[i]) * (self.cfg.gamma as f32).powi(b.act[2 * i + 1] as i32))
            .collect();
        // Double DQN: the online critic picks a', the target critic values it.
        let p = self.lib.len();
        let q_next_t = self.lib_target.q_rows(&self.target, &b.next_obs, n)?; // [n * P]
        let q_pick = if self.cfg.double_dqn {
            self.lib.q_rows(&self.q, &b.next_obs, n)?
        } else {
            q_next_t.clone()
        };
        let y: Vec<f32> = (0..n)
            .map(|i| {
                let a = super::q_library::argmax(&q_pick[i * p..(i + 1) * p]);
                b.rew[i] + disc[i] * q_next_t[i * p + a]
            })
            .collect();
        let y = Tensor::from_vec(y, (n, 1), dev)?;
        let act = self.lib.actions().index_select(&Tensor::from_vec(idx, n, dev)?, 0)?;
        let q = self.q.forward(&Tensor::cat(&[&obs, &act], 1)?)?;
        let err = (q - y)?;
        let loss = if self.cfg.huber {
            // Huber (delta 1): quadratic inside |e| < 1, linear outside.
            let a = err.abs()?;
            let quad = a.minimum(1.0)?;
            ((quad.sqr()? * 0.5)? + (a - quad)?)?.mean_all()?
        } else {
            (err.sqr()? * 0.5)?.mean_all()?
        };
        let mut grads = loss.backward()?;
        let vars = self.q.vars();
        if self.cfg.max_grad_norm > 0.0 {
            clip_grad_norm(&vars, &mut grads, self.cfg.max_grad_norm)?;
        }
        self.opt.step(&vars, &grads)?;
        self.lib.refresh(&self.q)?;
        self.updates += 1;
        Ok(loss.to_scalar()?)
    }

    /// Save critics and optimizer (atomically).
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut m: HashMap<String, Tensor> = HashMap::new();
        for (k, v) in self.q.tensors("critic").into_iter().chain(self.target.tensors("critic_target")) {
            m.insert(k, v);
        }
        for (k, v) in self.opt.tensors("critic_opt")? {
            m.insert(k, v);
        }
        m.insert("updates".into(), Tensor::from_slice(&[self.updates as f64], 1, &Device::Cpu)?);
        save_tensors(&m, path)
    }

    /// Load a checkpoint; shape mismatches name the file and tensor.
    pub fn load(&mut self, path: &Path, with_optimizer: bool) -> Result<()> {
        let m = load_tensors(path)?;
        let src = path.display().to_string();
        self.q.load("critic", &m, &src)?;
        self.target.load("critic_target", &m, &src)?;
        if with_optimizer {
            self.opt.load("critic_opt", &m, &src)?;
            if let Some(u) = m.get("updates") {
                self.updates = u.to_vec1::<f64>()?[0] as u64;
            }
        }
        self.lib.refresh(&self.q)?;
        self.lib_target.refresh(&self.target)
    }
}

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
