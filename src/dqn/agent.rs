//! A DQN agent whose actions are a fixed set of critic inputs (library patterns, or one-hot
//! codes of a discrete env's actions): `Q(s, a)` is a critic network like DDPG's, evaluated
//! for the whole set at once through [`LibraryQ`].

use super::DqnConfig;
use super::q_library::LibraryQ;
use crate::ddpg::replay::{Batch, load_tensors, save_tensors};
use crate::nn::trio::{counter_tensor, load_trio, read_counter, trio_tensors};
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

/// The per-muscle advantage of `branch_advantage`: `u(s)`, an actor-shaped network with a
/// linear head, its target and optimizer, and the action set's codes `2 p - 1`.
struct Branch {
    u: Mlp,
    target: Mlp,
    opt: Adam,
    /// `[a, P]`: column `p` is pattern `p`'s code.
    codes_t: Tensor,
    /// `[P, a]`.
    codes: Tensor,
}

impl Branch {
    /// `u(s) . (2 p - 1)` for every pattern: `[n, P]` values, row-major.
    fn values(&self, net: &Mlp, obs: &Tensor) -> Result<Vec<f32>> {
        Ok(net.forward_detached(obs)?.matmul(&self.codes_t)?.flatten_all()?.to_vec1()?)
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
    branch: Option<Branch>,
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
        // Drawn after the critics, so the critics' initial weights do not depend on it.
        let branch = if cfg.branch_advantage {
            let bc = MlpConfig {
                hidden: cfg.hidden.clone(),
                activation: cfg.activation,
                layer_norm: cfg.layer_norm,
                head: Head::Linear,
                final_init: 3e-3,
            };
            let u = Mlp::new(obs_dim, a0.len(), &bc, rng)?;
            let target = Mlp::new(obs_dim, a0.len(), &bc, rng)?;
            target.copy_from(&u)?;
            let flat: Vec<f32> = actions.iter().flatten().map(|&x| 2.0 * x - 1.0).collect();
            let codes = Tensor::from_vec(flat, (actions.len(), a0.len()), &Device::Cpu)?;
            Some(Branch {
                opt: Adam::new(&u.vars(), AdamConfig::with_lr(cfg.lr)),
                u,
                target,
                codes_t: codes.t()?.contiguous()?,
                codes,
            })
        } else {
            None
        };
        Ok(Self {
            lib: LibraryQ::new(&q, obs_dim, actions)?,
            lib_target: LibraryQ::new(&target, obs_dim, actions)?,
            q,
            target,
            opt,
            cfg: cfg.clone(),
            obs_dim,
            updates: 0,
            branch,
        })
    }

    /// `Q(s, p)` of every pattern for `n` observations, `[n * P]`: the critic's values, plus
    /// the per-muscle advantage where there is one; `target` picks the target networks.
    pub fn q_all(&self, obs: &[f32], n: usize, target: bool) -> Result<Vec<f32>> {
        let (lib, critic) = if target {
            (&self.lib_target, &self.target)
        } else {
            (&self.lib, &self.q)
        };
        let mut q = lib.q_rows(critic, obs, n)?;
        if let Some(br) = &self.branch {
            let x = Tensor::from_slice(obs, (n, self.obs_dim), &Device::Cpu)?;
            let adv = br.values(if target { &br.target } else { &br.u }, &x)?;
            q.iter_mut().zip(&adv).for_each(|(q, a)| *q += a);
        }
        Ok(q)
    }

    /// `Q(s, a)` with gradients, for batch states `obs` and action rows `act` (`[n, a]`,
    /// rows of the set at `idx`).
    fn q_train(&self, obs: &Tensor, act: &Tensor, idx: &Tensor) -> Result<Tensor> {
        let q = self.q.forward(&Tensor::cat(&[obs, act], 1)?)?;
        Ok(match &self.branch {
            Some(br) => {
                let codes = br.codes.index_select(idx, 0)?;
                (q + (br.u.forward(obs)? * codes)?.sum_keepdim(1)?)?
            }
            None => q,
        })
    }

    /// Start the per-muscle advantage from a DDPG actor (`actor.*` tensors of its
    /// `model.safetensors`, the same hidden widths): `u(s)` is its pre-sigmoid output times
    /// `scale`, so the greedy pattern starts as the library pattern that best matches the
    /// actor's binarized output, each muscle weighted by how far the actor is from 0.5.
    pub fn init_branch_from_actor(&mut self, model: &Path, scale: f64) -> Result<()> {
        let Some(br) = &mut self.branch else {
            bail!("init_branch_from_actor needs dqn.branch_advantage = true");
        };
        let m = load_tensors(model)?;
        br.u.load("actor", &m, &model.display().to_string())?;
        let last = br.u.config().hidden.len();
        for (name, v) in br.u.named_vars() {
            if name == format!("l{last}.w") || name == format!("l{last}.b") {
                v.set(&(v.as_tensor() * scale)?)?;
            }
        }
        br.target.copy_from(&br.u)?;
        Ok(())
    }

    /// Gradient updates done.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Greedy action index for one observation.
    pub fn act(&self, obs: &[f32]) -> Result<usize> {
        if self.branch.is_none() {
            return Ok(self.lib.best(&self.q, obs)?.0);
        }
        Ok(super::q_library::argmax(&self.q_all(obs, 1, false)?))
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
        if let Some(br) = &self.branch {
            if self.cfg.tau >= 1.0 {
                br.target.copy_from(&br.u)?;
            } else {
                br.target.soft_update_from(&br.u, self.cfg.tau as f32)?;
            }
        }
        self.lib_target.refresh(&self.target)
    }

    /// Set the critic's Adam learning rate (a schedule's value for this update); the
    /// per-muscle advantage's optimizer keeps its own.
    pub fn set_lr(&mut self, lr: f64) {
        self.opt.cfg.lr = lr;
    }

    /// One update on a batch whose action rows are `[index, k]`: the action's index in the set
    /// and the number of rewards summed into the transition (n-step). With `labels` (a
    /// demonstrator's action index per batch state), DQfD's large-margin loss is added:
    /// `max_a [Q(s, a) + margin (a != a_E)] - Q(s, a_E)`, weighted by `margin_weight`.
    /// Returns the loss.
    ///
    /// With `next_labels` (the demonstrator's choice at each next state), the Bellman target
    /// values that choice instead of the greedy one: a conservative target that never
    /// bootstraps from patterns the demonstrator does not take.
    pub fn update(&mut self, b: &Batch, labels: Option<&[usize]>, next_labels: Option<&[usize]>) -> Result<f32> {
        let n = b.n;
        let dev = &Device::Cpu;
        let obs = Tensor::from_slice(&b.obs, (n, self.obs_dim), dev)?;
        let idx: Vec<u32> = (0..n).map(|i| b.act[2 * i] as u32).collect();
        let disc: Vec<f32> = (0..n)
            .map(|i| (1.0 - b.done[i]) * (self.cfg.gamma as f32).powi(b.act[2 * i + 1] as i32))
            .collect();
        // Double DQN: the online critic picks a', the target critic values it.
        let p = self.lib.len();
        let q_next_t = self.q_all(&b.next_obs, n, true)?; // [n * P]
        let q_pick = if self.cfg.double_dqn && next_labels.is_none() {
            self.q_all(&b.next_obs, n, false)?
        } else {
            q_next_t.clone()
        };
        let y: Vec<f32> = (0..n)
            .map(|i| {
                let a = match next_labels {
                    Some(l) => l[i],
                    None => super::q_library::argmax(&q_pick[i * p..(i + 1) * p]),
                };
                b.rew[i] + disc[i] * q_next_t[i * p + a]
            })
            .collect();
        let y = Tensor::from_vec(y, (n, 1), dev)?;
        let idx = Tensor::from_vec(idx, n, dev)?;
        let act = self.lib.actions().index_select(&idx, 0)?;
        let q = self.q_train(&obs, &act, &idx)?;
        let err = (q - y)?;
        let loss = if self.cfg.huber {
            // Huber (delta 1): quadratic inside |e| < 1, linear outside.
            let a = err.abs()?;
            let quad = a.minimum(1.0)?;
            ((quad.sqr()? * 0.5)? + (a - quad)?)?.mean_all()?
        } else {
            (err.sqr()? * 0.5)?.mean_all()?
        };
        let loss = match labels {
            Some(l) if self.cfg.margin_weight > 0.0 => (loss + (self.margin_loss(&b.obs, &obs, l)? * self.cfg.margin_weight)?)?,
            _ => loss,
        };
        let mut grads = loss.backward()?;
        let vars = self.q.vars();
        let branch_vars = self.branch.as_ref().map(|br| br.u.vars()).unwrap_or_default();
        if self.cfg.max_grad_norm > 0.0 {
            let all: Vec<&Var> = vars.iter().chain(&branch_vars).copied().collect();
            clip_grad_norm(&all, &mut grads, self.cfg.max_grad_norm)?;
        }
        self.opt.step(&vars, &grads)?;
        if let Some(br) = &mut self.branch {
            br.opt.step(&br.u.vars(), &grads)?;
        }
        self.lib.refresh(&self.q)?;
        self.updates += 1;
        Ok(loss.to_scalar()?)
    }

    /// The large-margin loss of a batch's states toward `labels`. The maximising pattern is
    /// found on the fused path without gradients; the gradient flows through it and the label
    /// (the max's subgradient), so its cost is two critic rows per state, not the library's.
    fn margin_loss(&self, obs_flat: &[f32], obs: &Tensor, labels: &[usize]) -> Result<Tensor> {
        let n = labels.len();
        let p = self.lib.len();
        let q_all = self.q_all(obs_flat, n, false)?;
        let m = self.cfg.margin as f32;
        let star: Vec<u32> = (0..n)
            .map(|i| {
                let row = &q_all[i * p..(i + 1) * p];
                let shifted: Vec<f32> = row
                    .iter()
                    .enumerate()
                    .map(|(a, &q)| if a == labels[i] { q } else { q + m })
                    .collect();
                super::q_library::argmax(&shifted) as u32
            })
            .collect();
        let margins: Vec<f32> = (0..n).map(|i| if star[i] as usize == labels[i] { 0.0 } else { m }).collect();
        let dev = &Device::Cpu;
        let lab: Vec<u32> = labels.iter().map(|&a| a as u32).collect();
        let (star, lab) = (Tensor::from_vec(star, n, dev)?, Tensor::from_vec(lab, n, dev)?);
        let q_star = self.q_train(obs, &self.lib.actions().index_select(&star, 0)?, &star)?;
        let q_e = self.q_train(obs, &self.lib.actions().index_select(&lab, 0)?, &lab)?;
        let margins = Tensor::from_vec(margins, (n, 1), dev)?;
        Ok(((q_star + margins)? - q_e)?.mean_all()?)
    }

    /// Save critics and optimizer (atomically).
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut m: HashMap<String, Tensor> = HashMap::new();
        m.extend(trio_tensors("critic", &self.q, &self.target, &self.opt)?);
        if let Some(br) = &self.branch {
            m.extend(trio_tensors("branch", &br.u, &br.target, &br.opt)?);
        }
        m.insert("updates".into(), counter_tensor(self.updates)?);
        save_tensors(&m, path)
    }

    /// Load a checkpoint; shape mismatches name the file and tensor.
    pub fn load(&mut self, path: &Path, with_optimizer: bool) -> Result<()> {
        let m = load_tensors(path)?;
        let src = path.display().to_string();
        load_trio("critic", (&self.q, &self.target, &mut self.opt), &m, &src, with_optimizer)?;
        if let Some(br) = &mut self.branch {
            load_trio("branch", (&br.u, &br.target, &mut br.opt), &m, &src, with_optimizer)?;
        }
        if with_optimizer && let Some(u) = read_counter(&m, "updates")? {
            self.updates = u;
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
