//! A PPO agent: separate actor and critic MLPs (CleanRL's, orthogonal-free: PyTorch's default
//! init with a small actor output layer), the Gaussian head's learned log standard deviation,
//! one Adam over all of them, and the running observation normalisation it acts through.

use super::{PolicyHead, PpoConfig};
use crate::env::ActionSpace;
use crate::nn::io::{load_tensors, save_tensors};
use crate::nn::{Adam, AdamConfig, Head, Mlp, MlpConfig};
use crate::util::Rng;
use anyhow::{Context, Result, bail};
use candle_core::{Device, Tensor, Var};
use std::collections::HashMap;
use std::path::Path;

/// Running mean and variance of observations (Chan et al.'s parallel update, as SB3's
/// `RunningMeanStd`), started at count 1e-4.
#[derive(Debug, Clone, PartialEq)]
pub struct ObsNorm {
    /// Per entry.
    pub mean: Vec<f64>,
    /// Per entry.
    pub var: Vec<f64>,
    /// Samples seen.
    pub count: f64,
    /// Clip of the normalised values.
    pub clip: f64,
}

impl ObsNorm {
    /// Zero mean, unit variance.
    pub fn new(n: usize, clip: f64) -> Self {
        Self {
            mean: vec![0.0; n],
            var: vec![1.0; n],
            count: 1e-4,
            clip,
        }
    }

    /// Fold in a batch of rows (`rows` of `n` values each).
    pub fn update(&mut self, batch: &[f32]) {
        let n = self.mean.len();
        let rows = batch.len() / n;
        if rows == 0 {
            return;
        }
        for j in 0..n {
            let col = (0..rows).map(|r| f64::from(batch[r * n + j]));
            let m = col.clone().sum::<f64>() / rows as f64;
            let v = col.map(|x| (x - m).powi(2)).sum::<f64>() / rows as f64;
            let delta = m - self.mean[j];
            let total = self.count + rows as f64;
            self.mean[j] += delta * rows as f64 / total;
            let m2 = self.var[j] * self.count + v * rows as f64 + delta * delta * self.count * rows as f64 / total;
            self.var[j] = m2 / total;
        }
        self.count += rows as f64;
    }

    /// Normalised and clipped rows.
    pub fn apply(&self, batch: &[f32]) -> Vec<f32> {
        let n = self.mean.len();
        batch
            .iter()
            .enumerate()
            .map(|(i, &x)| {
                let j = i % n;
                ((f64::from(x) - self.mean[j]) / (self.var[j] + 1e-8).sqrt()).clamp(-self.clip, self.clip) as f32
            })
            .collect()
    }
}

/// Actor, critic, the Gaussian's log std, Adam, and the observation normalisation.
pub struct PpoAgent {
    /// The resolved head.
    pub head: PolicyHead,
    /// The env's action space.
    pub space: ActionSpace,
    actor: Mlp,
    critic: Mlp,
    log_std: Option<Var>,
    /// Adam over actor, critic and log std, in that order.
    pub opt: Adam,
    /// `None` unless `ppo.norm_obs`.
    pub obs_norm: Option<ObsNorm>,
    obs_dim: usize,
}

impl PpoAgent {
    /// Fresh networks for an env of `obs_dim` observations and action space `space`.
    pub fn new(obs_dim: usize, space: &ActionSpace, cfg: &PpoConfig, rng: &mut Rng) -> Result<Self> {
        let head = cfg.head.resolve(space)?;
        let mlp = |final_init: f32| MlpConfig {
            hidden: cfg.hidden.clone(),
            activation: cfg.activation,
            layer_norm: false,
            layer_norm_primitives: false,
            head: Head::Linear,
            final_init,
        };
        // CleanRL's orthogonal init gives the actor's last layer gain 0.01 and the critic's 1.
        let actor = Mlp::new(obs_dim, head.outputs(space), &mlp(0.01), rng)?;
        let critic = Mlp::new(
            obs_dim,
            1,
            &mlp(1.0 / (cfg.hidden.last().copied().unwrap_or(obs_dim) as f32).sqrt()),
            rng,
        )?;
        let log_std = match head {
            PolicyHead::Gaussian => {
                let d = space.size();
                Some(Var::from_tensor(&Tensor::from_vec(
                    vec![cfg.log_std_init as f32; d],
                    (1, d),
                    &Device::Cpu,
                )?)?)
            }
            _ => None,
        };
        let mut agent = Self {
            head,
            space: space.clone(),
            actor,
            critic,
            log_std,
            opt: Adam::new(&[], AdamConfig::with_lr(cfg.learning_rate)),
            obs_norm: cfg.norm_obs.then(|| ObsNorm::new(obs_dim, cfg.clip_obs)),
            obs_dim,
        };
        let mut adam = AdamConfig::with_lr(cfg.learning_rate);
        adam.eps = 1e-5; // CleanRL's and SB3's PPO
        agent.opt = Adam::new(&agent.vars(), adam);
        Ok(agent)
    }

    /// Every trained parameter, in Adam's order.
    pub fn vars(&self) -> Vec<&Var> {
        let mut v = self.actor.vars();
        v.extend(self.critic.vars());
        v.extend(self.log_std.iter());
        v
    }

    /// Clip the gradients' global norm to `max` and take one Adam step; returns the norm.
    pub fn apply_gradients(&mut self, grads: &mut candle_core::backprop::GradStore, max: f64) -> Result<f64> {
        let mut vars = self.actor.vars();
        vars.extend(self.critic.vars());
        vars.extend(self.log_std.iter());
        let norm = crate::nn::clip_grad_norm(&vars, grads, max)?;
        self.opt.step(&vars, grads)?;
        Ok(norm)
    }

    /// Observation size.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Normalised observations (as they are, without normalisation).
    pub fn normalise(&self, obs: &[f32]) -> Vec<f32> {
        match &self.obs_norm {
            Some(n) => n.apply(obs),
            None => obs.to_vec(),
        }
    }

    /// Actor outputs and values of `n` normalised observations (no gradient).
    pub fn outputs_values(&self, obs: &[f32], n: usize) -> Result<(Vec<f32>, Vec<f32>)> {
        let x = Tensor::from_slice(obs, (n, self.obs_dim), &Device::Cpu)?;
        let out = self.actor.forward_detached(&x)?.flatten_all()?.to_vec1::<f32>()?;
        let v = self.critic.forward_detached(&x)?.flatten_all()?.to_vec1::<f32>()?;
        Ok((out, v))
    }

    /// Values of `n` normalised observations (no gradient).
    pub fn values(&self, obs: &[f32], n: usize) -> Result<Vec<f32>> {
        let x = Tensor::from_slice(obs, (n, self.obs_dim), &Device::Cpu)?;
        Ok(self.critic.forward_detached(&x)?.flatten_all()?.to_vec1::<f32>()?)
    }

    /// The Gaussian's log std (empty for the other heads).
    pub fn log_std(&self) -> Result<Vec<f32>> {
        Ok(match &self.log_std {
            Some(v) => v.as_tensor().flatten_all()?.to_vec1()?,
            None => Vec::new(),
        })
    }

    /// The greedy env action for one raw observation (normalised here).
    pub fn act(&self, obs: &[f32]) -> Result<Vec<f32>> {
        let x = self.normalise(obs);
        let out = self.actor.forward_row(&x)?;
        Ok(self.head.env_action(&self.head.greedy(&out), &self.space))
    }

    /// An env action drawn from the policy for one raw observation (normalised here): a
    /// Bernoulli head's muscles each on with probability `sigmoid(logit)`.
    pub fn act_sampled(&self, obs: &[f32], rng: &mut Rng) -> Result<Vec<f32>> {
        let x = self.normalise(obs);
        let out = self.actor.forward_row(&x)?;
        let a = self.head.sample(&out, &self.log_std()?, rng);
        Ok(self.head.env_action(&a, &self.space))
    }

    /// `(log_prob [n], entropy [n], value [n])` of stored actions `act` at normalised `obs`,
    /// on the autograd tape.
    pub fn evaluate(&self, obs: &Tensor, act: &Tensor) -> Result<(Tensor, Tensor, Tensor)> {
        let out = self.actor.forward(obs)?;
        let ls = self.log_std.as_ref().map(|v| v.as_tensor());
        let (lp, ent) = self.head.log_prob_entropy(&out, act, ls)?;
        let v = self.critic.forward(obs)?.flatten_all()?;
        Ok((lp, ent, v))
    }

    /// Save networks, Adam and the normalisation (one safetensors file).
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut m: HashMap<String, Tensor> = HashMap::new();
        m.extend(self.actor.tensors("actor"));
        m.extend(self.critic.tensors("critic"));
        if let Some(v) = &self.log_std {
            m.insert("log_std".into(), v.as_tensor().clone());
        }
        m.extend(self.opt.tensors("adam")?);
        if let Some(n) = &self.obs_norm {
            let f64s = |v: &[f64]| Tensor::from_slice(v, v.len(), &Device::Cpu);
            m.insert("obs_norm.mean".into(), f64s(&n.mean)?);
            m.insert("obs_norm.var".into(), f64s(&n.var)?);
            m.insert("obs_norm.count".into(), f64s(&[n.count])?);
        }
        save_tensors(&m, path)
    }

    /// Load what [`Self::save`] wrote (Adam only with `with_optimizer`).
    pub fn load(&mut self, path: &Path, with_optimizer: bool) -> Result<()> {
        let m = load_tensors(path)?;
        let src = path.display().to_string();
        self.actor.load("actor", &m, &src)?;
        self.critic.load("critic", &m, &src)?;
        if let Some(v) = &self.log_std {
            let t = m.get("log_std").with_context(|| format!("{src}: no log_std"))?;
            if t.dims() != v.as_tensor().dims() {
                bail!("{src}: log_std has shape {:?}, the agent {:?}", t.dims(), v.as_tensor().dims());
            }
            v.set(t)?;
        }
        if with_optimizer {
            self.opt.load("adam", &m, &src)?;
        }
        if let Some(n) = &mut self.obs_norm {
            let get = |k: &str| -> Result<Vec<f64>> { Ok(m.get(k).with_context(|| format!("{src}: no {k}"))?.to_vec1::<f64>()?) };
            let (mean, var) = (get("obs_norm.mean")?, get("obs_norm.var")?);
            if mean.len() != n.mean.len() || var.len() != n.var.len() {
                bail!("{src}: obs_norm has {} entries, the env {}", mean.len(), n.mean.len());
            }
            (n.mean, n.var, n.count) = (mean, var, get("obs_norm.count")?[0]);
        }
        Ok(())
    }
}
