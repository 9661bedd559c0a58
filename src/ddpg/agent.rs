//! The DDPG agent: actor, critic, their targets and optimizers.

use super::replay::{Batch, load_tensors, save_tensors};
use super::{ActorHead, DdpgConfig};
use crate::env::{ActionSpace, MirrorMap};
use crate::nn::{Adam, AdamConfig, Head, Mlp, MlpConfig};
use crate::util::Rng;
use anyhow::{Result, bail};
use candle_core::{Device, Tensor};
use rand_distr::{Distribution, Normal};
use std::collections::HashMap;
use std::path::Path;

/// Losses of one update.
#[derive(Debug, Clone, Copy, Default)]
pub struct Losses {
    /// Critic mean-squared TD error.
    pub qf_loss: f32,
    /// Actor loss (-Q); NaN when the actor was not updated this step.
    pub actor_loss: f32,
}

/// Actor, critic, targets and optimizers.
pub struct Agent {
    /// Policy network: observation -> action.
    pub actor: Mlp,
    /// Q network: (observation, action) -> value.
    pub critic: Mlp,
    actor_target: Mlp,
    critic_target: Mlp,
    actor_opt: Adam,
    critic_opt: Adam,
    cfg: DdpgConfig,
    obs_dim: usize,
    act_dim: usize,
    /// Action bounds.
    pub low: Vec<f32>,
    /// Action bounds.
    pub high: Vec<f32>,
    updates: u64,
}

fn actor_mlp(cfg: &DdpgConfig, low: &[f32], high: &[f32]) -> MlpConfig {
    let unit_box = low.iter().all(|&l| l == 0.0) && high.iter().all(|&h| h == 1.0);
    let head = match cfg.actor_head {
        ActorHead::Sigmoid => Head::Sigmoid,
        ActorHead::Auto if unit_box => Head::Sigmoid,
        _ => Head::Tanh {
            low: low.to_vec(),
            high: high.to_vec(),
        },
    };
    MlpConfig {
        hidden: cfg.actor_hidden.clone(),
        activation: cfg.activation,
        layer_norm: cfg.layer_norm,
        head,
        final_init: 3e-3,
    }
}

fn critic_mlp(cfg: &DdpgConfig) -> MlpConfig {
    MlpConfig {
        hidden: cfg.critic_hidden.clone(),
        activation: cfg.activation,
        layer_norm: cfg.layer_norm,
        head: Head::Linear,
        final_init: 3e-3,
    }
}

fn t2(v: &[f32], rows: usize, cols: usize) -> Result<Tensor> {
    Ok(Tensor::from_slice(v, (rows, cols), &Device::Cpu)?)
}

impl Agent {
    /// A fresh agent for an observation size and a continuous action box.
    pub fn new(obs_dim: usize, space: &ActionSpace, cfg: &DdpgConfig, rng: &mut Rng) -> Result<Self> {
        let ActionSpace::Box { low, high } = space else {
            bail!("DDPG needs a continuous action space")
        };
        let act_dim = low.len();
        let acfg = actor_mlp(cfg, low, high);
        let ccfg = critic_mlp(cfg);
        let actor = Mlp::new(obs_dim, act_dim, &acfg, rng)?;
        let critic = Mlp::new(obs_dim + act_dim, 1, &ccfg, rng)?;
        let actor_target = Mlp::new(obs_dim, act_dim, &acfg, rng)?;
        let critic_target = Mlp::new(obs_dim + act_dim, 1, &ccfg, rng)?;
        actor_target.copy_from(&actor)?;
        critic_target.copy_from(&critic)?;
        let actor_opt = Adam::new(&actor.vars(), AdamConfig::with_lr(cfg.actor_lr));
        let critic_opt = Adam::new(
            &critic.vars(),
            AdamConfig {
                weight_decay: cfg.critic_weight_decay,
                ..AdamConfig::with_lr(cfg.critic_lr)
            },
        );
        Ok(Self {
            actor,
            critic,
            actor_target,
            critic_target,
            actor_opt,
            critic_opt,
            cfg: cfg.clone(),
            obs_dim,
            act_dim,
            low: low.clone(),
            high: high.clone(),
            updates: 0,
        })
    }

    /// Gradient updates done.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Deterministic action.
    pub fn act(&self, obs: &[f32]) -> Result<Vec<f32>> {
        self.actor.forward_row(obs)
    }

    /// Q(s, a) for one pair.
    pub fn q(&self, obs: &[f32], act: &[f32]) -> Result<f32> {
        let mut x = obs.to_vec();
        x.extend_from_slice(act);
        Ok(self.critic.forward_row(&x)?[0])
    }

    /// A copy of the actor with Gaussian noise of `std` on every weight and bias (layer-norm
    /// parameters excluded), for parameter-space exploration.
    pub fn perturbed_actor(&self, std: f64, rng: &mut Rng) -> Result<Mlp> {
        let p = Mlp::new(self.obs_dim, self.act_dim, self.actor.config(), &mut rng.clone())?;
        p.copy_from(&self.actor)?;
        let normal = Normal::new(0.0f32, std as f32)?;
        for (name, v) in p.named_vars() {
            if Mlp::is_perturbable(&name) {
                let mut w = crate::nn::flat(v.as_tensor())?;
                w.iter_mut().for_each(|x| *x += normal.sample(rng));
                v.set(&Tensor::from_vec(w, v.shape(), &Device::Cpu)?)?;
            }
        }
        Ok(p)
    }

    /// One DDPG update on a minibatch (mirrored copy appended when `mirror` is given).
    pub fn update(&mut self, batch: &Batch, mirror: Option<&MirrorMap>) -> Result<Losses> {
        let (od, ad) = (self.obs_dim, self.act_dim);
        let mut b = batch.clone();
        if let Some(m) = mirror {
            for i in 0..batch.n {
                b.obs.extend(m.obs(&batch.obs[i * od..(i + 1) * od]));
                b.next_obs.extend(m.obs(&batch.next_obs[i * od..(i + 1) * od]));
                b.act.extend(m.act(&batch.act[i * ad..(i + 1) * ad]));
            }
            b.rew.extend_from_slice(&batch.rew);
            b.done.extend_from_slice(&batch.done);
            b.n *= 2;
        }
        let n = b.n;
        let obs = t2(&b.obs, n, od)?;
        let act = t2(&b.act, n, ad)?;
        let next = t2(&b.next_obs, n, od)?;
        let rew = t2(&b.rew, n, 1)?;
        let notdone = t2(&b.done.iter().map(|d| 1.0 - d).collect::<Vec<_>>(), n, 1)?;

        // Target: r + gamma (1 - terminated) Q'(s', mu'(s')); timeouts bootstrap.
        let next_act = self.actor_target.forward_detached(&next)?;
        let q_next = self.critic_target.forward_detached(&Tensor::cat(&[&next, &next_act], 1)?)?;
        let target = (rew + (q_next * notdone)?.affine(self.cfg.gamma, 0.0)?)?.detach();
        let q = self.critic.forward(&Tensor::cat(&[&obs, &act], 1)?)?;
        let qf_loss = (q - target)?.sqr()?.mean_all()?;
        let grads = qf_loss.backward()?;
        self.critic_opt.step(&self.critic.vars(), &grads)?;
        self.updates += 1;
        let mut losses = Losses {
            qf_loss: qf_loss.to_scalar()?,
            actor_loss: f32::NAN,
        };

        if self.updates.is_multiple_of(self.cfg.policy_delay.max(1) as u64) {
            // The critic's weights are detached: only the actor's gradients are computed.
            let a = self.actor.forward(&obs)?;
            let q_pi = self.critic.forward_detached(&Tensor::cat(&[&obs, &a], 1)?)?;
            let actor_loss = q_pi.mean_all()?.neg()?;
            let grads = actor_loss.backward()?;
            self.actor_opt.step(&self.actor.vars(), &grads)?;
            losses.actor_loss = actor_loss.to_scalar()?;
            let tau = self.cfg.tau as f32;
            self.actor_target.soft_update_from(&self.actor, tau)?;
            self.critic_target.soft_update_from(&self.critic, tau)?;
        }
        Ok(losses)
    }

    /// Save networks and optimizer state to one safetensors file (atomically).
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut m: HashMap<String, Tensor> = HashMap::new();
        for (k, v) in self
            .actor
            .tensors("actor")
            .into_iter()
            .chain(self.critic.tensors("critic"))
            .chain(self.actor_target.tensors("actor_target"))
            .chain(self.critic_target.tensors("critic_target"))
        {
            m.insert(k, v);
        }
        for (k, v) in self
            .actor_opt
            .tensors("actor_opt")?
            .into_iter()
            .chain(self.critic_opt.tensors("critic_opt")?)
        {
            m.insert(k, v);
        }
        m.insert("updates".into(), Tensor::from_slice(&[self.updates as f64], 1, &Device::Cpu)?);
        save_tensors(&m, path)
    }

    /// Load a checkpoint into this agent; missing tensors and shape mismatches are errors that
    /// name the file and tensor.
    pub fn load(&mut self, path: &Path, with_optimizer: bool) -> Result<()> {
        let m = load_tensors(path)?;
        let src = path.display().to_string();
        self.actor.load("actor", &m, &src)?;
        self.critic.load("critic", &m, &src)?;
        self.actor_target.load("actor_target", &m, &src)?;
        self.critic_target.load("critic_target", &m, &src)?;
        if with_optimizer {
            self.actor_opt.load("actor_opt", &m, &src)?;
            self.critic_opt.load("critic_opt", &m, &src)?;
            if let Some(u) = m.get("updates") {
                self.updates = u.to_vec1::<f64>()?[0] as u64;
            }
        }
        Ok(())
    }
}
