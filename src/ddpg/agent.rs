//! The DDPG agent: actor, critic, their targets and optimizers.

use super::{ActorHead, DdpgConfig};
use crate::env::{ActionSpace, MirrorMap};
use crate::nn::dense::{self, Shape, cat_columns, soft_update, with_params};
use crate::nn::{Adam, AdamConfig, Head, Mlp, MlpConfig};
use crate::run::Batch;
use crate::util::Rng;
use anyhow::{Result, bail};
use candle_core::{Device, Tensor};
use rand_distr::{Distribution, Normal};

mod file;
mod heads;

/// Losses of one update.
#[derive(Debug, Clone, Default)]
pub struct Losses {
    /// Critic mean-squared TD error (importance-weighted for a prioritized batch).
    pub qf_loss: f32,
    /// Actor loss (-Q); NaN when the actor was not updated this step.
    pub actor_loss: f32,
    /// A prioritized batch's TD errors `Q(s, a) - target`, one per sampled row (before any
    /// mirror rows); empty for a uniform batch.
    pub td: Vec<f32>,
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
    /// TD3's second critic, its target and optimizer (`twin_critics`).
    twin: Option<(Mlp, Mlp, Adam)>,
    cfg: DdpgConfig,
    obs_dim: usize,
    act_dim: usize,
    /// Action bounds.
    pub low: Vec<f32>,
    /// Action bounds.
    pub high: Vec<f32>,
    updates: u64,
    /// Bootstrapped heads 1.. (`heads`; this agent is head 0): single-head agents of their own.
    extra_heads: Vec<Agent>,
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
        layer_norm_primitives: cfg.layer_norm_primitives,
        head,
        final_init: 3e-3,
    }
}

fn critic_mlp(cfg: &DdpgConfig) -> MlpConfig {
    MlpConfig {
        hidden: cfg.critic_hidden.clone(),
        activation: cfg.activation,
        layer_norm: cfg.layer_norm,
        layer_norm_primitives: cfg.layer_norm_primitives,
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
        let critic_adam = AdamConfig {
            weight_decay: cfg.critic_weight_decay,
            ..AdamConfig::with_lr(cfg.critic_lr)
        };
        let critic_opt = Adam::new(&critic.vars(), critic_adam);
        // Drawn after the single-critic networks, so a DDPG run's initial weights do not change.
        let twin = if cfg.twin_critics {
            let c2 = Mlp::new(obs_dim + act_dim, 1, &ccfg, rng)?;
            let t2 = Mlp::new(obs_dim + act_dim, 1, &ccfg, rng)?;
            t2.copy_from(&c2)?;
            let opt = Adam::new(&c2.vars(), critic_adam);
            Some((c2, t2, opt))
        } else {
            None
        };
        // Drawn after head 0, so head 0 starts as the single-head agent of the same seed.
        let single = DdpgConfig { heads: 1, ..cfg.clone() };
        let extra_heads = (1..cfg.heads.max(1))
            .map(|_| Agent::new(obs_dim, space, &single, rng))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            actor,
            critic,
            actor_target,
            critic_target,
            actor_opt,
            critic_opt,
            twin,
            cfg: cfg.clone(),
            obs_dim,
            act_dim,
            low: low.clone(),
            high: high.clone(),
            updates: 0,
            extra_heads,
        })
    }

    /// Gradient updates done.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Deterministic action: the actor's output, binarized with `binary_actions` (the
    /// action the env is given).
    pub fn act(&self, obs: &[f32]) -> Result<Vec<f32>> {
        let a = self.act_continuous(obs)?;
        Ok(if self.cfg.binary_actions { self.binarize(&a) } else { a })
    }

    /// The actor's raw output, never binarized; with bootstrapped heads, the ensemble's
    /// choice among the heads' proposals ([`Self::ensemble_choice`]).
    pub fn act_continuous(&self, obs: &[f32]) -> Result<Vec<f32>> {
        if self.extra_heads.is_empty() {
            return self.actor.forward_row(obs);
        }
        let (k, proposals) = self.ensemble_choice(obs)?;
        Ok(proposals[k * self.act_dim..(k + 1) * self.act_dim].to_vec())
    }

    /// Whether this agent executes binary actions (`binary_actions`).
    pub fn binary_actions(&self) -> bool {
        self.cfg.binary_actions
    }

    /// Each entry to the bound nearer to it (above the midpoint: high), as `binary_actions`
    /// executes it.
    pub fn binarize(&self, a: &[f32]) -> Vec<f32> {
        a.iter()
            .zip(self.low.iter().zip(&self.high))
            .map(|(&x, (&l, &h))| if x > 0.5 * (l + h) { h } else { l })
            .collect()
    }

    /// [`Self::binarize`] on a batch `[n, act]`, with the straight-through gradient:
    /// the forward value is binary, the backward pass treats the threshold as the identity.
    fn binarize_straight_through(&self, a: &Tensor) -> Result<Tensor> {
        let (n, ad) = a.dims2()?;
        let low = t2(&self.low, 1, ad)?.broadcast_as((n, ad))?;
        let high = t2(&self.high, 1, ad)?.broadcast_as((n, ad))?;
        let mid = ((&low + &high)? * 0.5)?;
        let bin = a.gt(&mid)?.where_cond(&high, &low)?;
        Ok((a + (bin - a)?.detach())?)
    }

    /// Make the Polyak-averaged target actor the acting one (weights copied), for evaluating
    /// the smoothed policy: the online actor swings between updates (see `eval --target-actor`).
    pub fn act_with_target_actor(&mut self) -> Result<()> {
        self.actor.copy_from(&self.actor_target)
    }

    /// Q(s, a) for one pair; with bootstrapped heads, the mean of the heads' critics.
    pub fn q(&self, obs: &[f32], act: &[f32]) -> Result<f32> {
        let mut x = obs.to_vec();
        x.extend_from_slice(act);
        if self.extra_heads.is_empty() {
            return Ok(self.critic.forward_row(&x)?[0]);
        }
        let mut sum = 0.0;
        for h in 0..self.head_count() {
            sum += self.head(h).critic.forward_row(&x)?[0];
        }
        Ok(sum / self.head_count() as f32)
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

    /// The bootstrap's discount: `gamma^n_step` (a stored transition spans `n_step` decisions).
    fn discount(&self) -> f64 {
        self.cfg.gamma.powi(self.cfg.n_step.max(1) as i32)
    }

    /// One DDPG (or, with `twin_critics` / `target_noise`, TD3) update on a minibatch (mirrored
    /// copy appended when `mirror` is given), of head 0's networks. `rng` draws the
    /// target-smoothing noise, only when it is on.
    pub fn update(&mut self, batch: &Batch, mirror: Option<&MirrorMap>, rng: &mut Rng) -> Result<Losses> {
        let (od, ad) = (self.obs_dim, self.act_dim);
        let mut b = std::borrow::Cow::Borrowed(batch);
        if let Some(m) = mirror {
            let b = b.to_mut();
            for i in 0..batch.n {
                b.obs.extend(m.obs(&batch.obs[i * od..(i + 1) * od]));
                b.next_obs.extend(m.obs(&batch.next_obs[i * od..(i + 1) * od]));
                b.act.extend(m.act(&batch.act[i * ad..(i + 1) * ad]));
            }
            b.rew.extend_from_slice(&batch.rew);
            b.done.extend_from_slice(&batch.done);
            b.weights.extend_from_slice(&batch.weights);
            b.n *= 2;
        }
        if self.dense_path() {
            return self.update_dense(&b);
        }
        self.update_candle(&b, rng)
    }

    /// Whether updates take the dense path: it applies and `candle_autograd` is off.
    fn dense_path(&self) -> bool {
        self.dense_update_applies() && !self.cfg.candle_autograd
    }

    /// Whether the dense path can compute [`Self::update`]: plain DDPG on ReLU networks without
    /// layer norm (every runner preset), where it gives candle's results bit for bit.
    fn dense_update_applies(&self) -> bool {
        dense::supports(&self.actor)
            && dense::supports(&self.critic)
            && self.twin.is_none()
            && self.cfg.target_noise == 0.0
            && !self.cfg.binary_actions
    }

    /// The update through candle's autograd, for every configuration.
    fn update_candle(&mut self, b: &Batch, rng: &mut Rng) -> Result<Losses> {
        let (od, ad) = (self.obs_dim, self.act_dim);
        let n = b.n;
        let obs = t2(&b.obs, n, od)?;
        let act = t2(&b.act, n, ad)?;
        let next = t2(&b.next_obs, n, od)?;
        let rew = t2(&b.rew, n, 1)?;
        let notdone = t2(&b.done.iter().map(|d| 1.0 - d).collect::<Vec<_>>(), n, 1)?;

        // Target: r + gamma^n (1 - terminated) Q'(s', mu'(s')); timeouts bootstrap.
        let mut next_act = self.actor_target.forward_detached(&next)?;
        if self.cfg.target_noise > 0.0 {
            next_act = self.smoothed(&next_act, rng)?;
        }
        if self.cfg.binary_actions {
            next_act = self.binarize_straight_through(&next_act)?.detach();
        }
        let next_in = Tensor::cat(&[&next, &next_act], 1)?;
        let mut q_next = self.critic_target.forward_detached(&next_in)?;
        if let Some((_, t2, _)) = &self.twin {
            q_next = q_next.minimum(&t2.forward_detached(&next_in)?)?;
        }
        let target = (rew + (q_next * notdone)?.affine(self.discount(), 0.0)?)?.detach();
        let input = Tensor::cat(&[&obs, &act], 1)?;
        let q = self.critic.forward(&input)?;
        // A prioritized batch's importance weights scale each row's squared error.
        let weights = (!b.weights.is_empty()).then(|| t2(&b.weights, n, 1)).transpose()?;
        let weigh = |sq: Tensor| -> Result<Tensor> {
            Ok(match &weights {
                Some(w) => (sq * w)?,
                None => sq,
            })
        };
        let td = if weights.is_some() {
            (&q - &target)?.detach().flatten_all()?.to_vec1::<f32>()?[..b.indices.len().min(n)].to_vec()
        } else {
            Vec::new()
        };
        let qf_loss = weigh((q - &target)?.sqr()?)?.mean_all()?;
        let grads = qf_loss.backward()?;
        self.critic_opt.step(&self.critic.vars(), &grads)?;
        let mut qf = qf_loss.to_scalar::<f32>()?;
        if let Some((c2, _, opt)) = &mut self.twin {
            let loss2 = weigh((c2.forward(&input)? - &target)?.sqr()?)?.mean_all()?;
            opt.step(&c2.vars(), &loss2.backward()?)?;
            // Logged as CleanRL's TD3 does: the mean of the two critics' losses.
            qf = 0.5 * (qf + loss2.to_scalar::<f32>()?);
        }
        self.updates += 1;
        let mut losses = Losses {
            qf_loss: qf,
            actor_loss: f32::NAN,
            td,
        };

        if self.updates.is_multiple_of(self.cfg.policy_delay.max(1) as u64) {
            // The critic's weights are detached: only the actor's gradients are computed.
            // `forward` as two halves: the same graph, with the head's input at hand.
            let (pre_head, mut a) = self.actor.forward_with_pre_head(&obs)?;
            if self.cfg.binary_actions {
                a = self.binarize_straight_through(&a)?;
            }
            let q_pi = self.critic.forward_detached(&Tensor::cat(&[&obs, &a], 1)?)?;
            let mut actor_loss = q_pi.mean_all()?.neg()?;
            if self.cfg.actor_preact_l2 > 0.0 {
                actor_loss = (actor_loss + (pre_head.sqr()?.mean_all()? * self.cfg.actor_preact_l2)?)?;
            }
            let grads = actor_loss.backward()?;
            self.actor_opt.step(&self.actor.vars(), &grads)?;
            losses.actor_loss = actor_loss.to_scalar()?;
            let tau = self.cfg.tau as f32;
            self.actor_target.soft_update_from(&self.actor, tau)?;
            self.critic_target.soft_update_from(&self.critic, tau)?;
            if let Some((c2, t2, _)) = &self.twin {
                t2.soft_update_from(c2, tau)?;
            }
        }
        Ok(losses)
    }

    /// The same update as [`Self::update_candle`] on plain vectors and `gemm` (see
    /// [`crate::nn::dense`]): each product and elementwise step as candle computes it.
    fn update_dense(&mut self, b: &Batch) -> Result<Losses> {
        let (od, ad, n) = (self.obs_dim, self.act_dim, b.n);
        let (actor_shape, critic_shape) = (Shape::of(&self.actor)?, Shape::of(&self.critic)?);
        // Every network is read and written in its own `Var` buffers: no copies per update.
        let forward = |m: &Mlp, shape: &Shape, x: &[f32]| with_params(m, |p| shape.forward(p, x, n));
        // The mean's gradient, 1/n, as candle's `affine(1 / n)` rounds it.
        let inv_n = (1.0 / n as f64) as f32;

        // Target: r + gamma^n (1 - terminated) Q'(s', mu'(s')); timeouts bootstrap.
        let next_act = forward(&self.actor_target, &actor_shape, &b.next_obs)?.out;
        let next_in = cat_columns(&b.next_obs, od, &next_act, ad, n);
        let q_next = forward(&self.critic_target, &critic_shape, &next_in)?.out;
        let gamma = self.discount() as f32;
        let target: Vec<f32> = (0..n).map(|i| b.rew[i] + ((q_next[i] * (1.0 - b.done[i])) * gamma + 0.0)).collect();
        let tape = forward(&self.critic, &critic_shape, &cat_columns(&b.obs, od, &b.act, ad, n))?;
        let diff: Vec<f32> = tape.out.iter().zip(&target).map(|(q, t)| q - t).collect();
        // d mean((q - t)^2) / dq, in candle's order: (d * (1/n)) * 2; a prioritized batch
        // weighs each row's square, (w d^2)' = (d * w) * 2.
        let (grad_q, squares): (Vec<f32>, Vec<f32>) = if b.weights.is_empty() {
            (
                diff.iter().map(|d| (d * inv_n) * 2.0 + 0.0).collect(),
                diff.iter().map(|d| d * d).collect(),
            )
        } else {
            diff.iter()
                .zip(&b.weights)
                .map(|(d, w)| (((d * w) * inv_n) * 2.0 + 0.0, d * d * w))
                .unzip()
        };
        let grads = with_params(&self.critic, |p| critic_shape.backward(p, &tape, &grad_q, None, true, None))?;
        self.critic_opt.step_in_place(&self.critic.vars(), &grads.params)?;
        let qf_loss = Tensor::from_vec(squares, (n, 1), &Device::Cpu)?.mean_all()?.to_scalar::<f32>()?;
        self.updates += 1;
        let td = if b.weights.is_empty() {
            Vec::new()
        } else {
            diff[..b.indices.len().min(n)].to_vec()
        };
        let mut losses = Losses {
            qf_loss,
            actor_loss: f32::NAN,
            td,
        };

        if self.updates.is_multiple_of(self.cfg.policy_delay.max(1) as u64) {
            // The actor climbs the updated critic.
            let actor_tape = forward(&self.actor, &actor_shape, &b.obs)?;
            let q_tape = forward(&self.critic, &critic_shape, &cat_columns(&b.obs, od, &actor_tape.out, ad, n))?;
            // d (-mean q) / dq = -(1/n); only the action columns of the input gradient.
            let grad_act = with_params(&self.critic, |p| {
                critic_shape.backward(p, &q_tape, &vec![-inv_n; n], None, false, Some(od..od + ad))
            })?
            .input;
            // d (l2 mean(z^2)) / dz in candle's order: (z * ((l2 * (1/(n ad))) + 0)) * 2 + 0.
            let l2 = self.cfg.actor_preact_l2;
            let penalty = (l2 > 0.0).then(|| {
                let k = (l2 as f32 * (1.0 / (n * ad) as f64) as f32) + 0.0;
                actor_tape.head_input().iter().map(|z| (z * k) * 2.0 + 0.0).collect::<Vec<f32>>()
            });
            let grads = with_params(&self.actor, |p| {
                actor_shape.backward(p, &actor_tape, &grad_act, penalty.as_deref(), true, None)
            })?;
            self.actor_opt.step_in_place(&self.actor.vars(), &grads.params)?;
            let q_pi = Tensor::from_vec(q_tape.out, (n, 1), &Device::Cpu)?;
            let mut actor_loss = q_pi.mean_all()?.neg()?;
            if l2 > 0.0 {
                let z = Tensor::from_slice(actor_tape.head_input(), (n, ad), &Device::Cpu)?;
                actor_loss = (actor_loss + (z.sqr()?.mean_all()? * l2)?)?;
            }
            losses.actor_loss = actor_loss.to_scalar()?;
            let tau = self.cfg.tau as f32;
            soft_update(&self.actor_target, &self.actor, tau)?;
            soft_update(&self.critic_target, &self.critic, tau)?;
        }
        Ok(losses)
    }

    /// TD3's target-policy smoothing: clipped Gaussian noise (in half-ranges of each action)
    /// on the target actions, which are then clipped to the action box.
    fn smoothed(&self, act: &Tensor, rng: &mut Rng) -> Result<Tensor> {
        let (n, ad) = act.dims2()?;
        let (std, clip) = (self.cfg.target_noise as f32, self.cfg.target_noise_clip as f32);
        let normal = Normal::new(0.0f32, std)?;
        let mut a = crate::nn::flat(act)?;
        for (k, v) in a.iter_mut().enumerate() {
            let (lo, hi) = (self.low[k % ad], self.high[k % ad]);
            let half = 0.5 * (hi - lo);
            *v = (*v + normal.sample(rng).clamp(-clip, clip) * half).clamp(lo, hi);
        }
        t2(&a, n, ad)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::ReplayBuffer;
    use crate::util::rng;
    use rand::Rng as _;

    /// Every weight and optimizer value of an agent, as bits (f32 widened to f64 exactly).
    fn state_bits(a: &Agent) -> Vec<Vec<u64>> {
        let nets = [&a.actor, &a.critic, &a.actor_target, &a.critic_target];
        let mut tensors: Vec<Tensor> = nets.iter().flat_map(|m| m.tensors("n")).map(|(_, t)| t).collect();
        for opt in [&a.actor_opt, &a.critic_opt] {
            tensors.extend(opt.tensors("o").unwrap().into_iter().map(|(_, t)| t));
        }
        tensors
            .iter()
            .map(|t| {
                let v = t.flatten_all().unwrap().to_dtype(candle_core::DType::F64).unwrap();
                v.to_vec1::<f64>().unwrap().iter().map(|x| x.to_bits()).collect()
            })
            .collect()
    }

    /// A buffer of random transitions on a 49-input, 18-muscle box.
    fn random_buffer() -> ReplayBuffer {
        let mut r = rng(4, 0);
        let mut buf = ReplayBuffer::new(49, 18, 2000);
        for _ in 0..2000 {
            let o: Vec<f32> = (0..49).map(|_| r.random_range(-3.0..3.0)).collect();
            let n: Vec<f32> = (0..49).map(|_| r.random_range(-3.0..3.0)).collect();
            let a: Vec<f32> = (0..18).map(|_| r.random()).collect();
            buf.push(&o, &a, r.random_range(-1.0..10.0), &n, r.random_bool(0.05));
        }
        buf
    }

    pub(super) fn unit_box() -> ActionSpace {
        ActionSpace::Box {
            low: vec![0.0; 18],
            high: vec![1.0; 18],
        }
    }

    #[test]
    fn preact_penalty_keeps_the_actor_off_its_saturated_ends() {
        let buf = random_buffer();
        let probe = buf.sample(256, &mut rng(7, 0));
        let x = Tensor::from_slice(&probe.obs, (probe.n, 49), &Device::Cpu).unwrap();
        // Mean |z| of the actor's output pre-activations, and the share of saturated outputs.
        let trained = |l2: f64| {
            let cfg = DdpgConfig {
                actor_preact_l2: l2,
                actor_lr: 1e-2,
                ..DdpgConfig::default()
            };
            let mut agent = Agent::new(49, &unit_box(), &cfg, &mut rng(1, 0)).unwrap();
            let mut sample_rng = rng(2, 0);
            for _ in 0..300 {
                agent.update(&buf.sample(64, &mut sample_rng), None, &mut rng(3, 0)).unwrap();
            }
            let (z, a) = agent.actor.forward_with_pre_head(&x).unwrap();
            let z = crate::nn::flat(&z).unwrap();
            let a = crate::nn::flat(&a).unwrap();
            let mean_abs = z.iter().map(|v| v.abs()).sum::<f32>() / z.len() as f32;
            let saturated = a.iter().filter(|&&v| !(0.05..=0.95).contains(&v)).count() as f32 / a.len() as f32;
            (mean_abs, saturated)
        };
        let (plain, penalised) = (trained(0.0), trained(1.0));
        assert!(plain.1 > 0.5, "the plain actor saturates on this buffer: {plain:?}");
        assert!(penalised.0 < 0.5 * plain.0, "|z| {penalised:?} against {plain:?}");
        assert!(penalised.1 < 0.5 * plain.1, "saturated share {penalised:?} against {plain:?}");
    }

    #[test]
    fn dense_update_gives_candles_bits() {
        let space = unit_box();
        let variants = [
            DdpgConfig::default(),
            DdpgConfig {
                policy_delay: 2,
                critic_weight_decay: 1e-2,
                gamma: 0.9,
                ..DdpgConfig::default()
            },
            DdpgConfig {
                actor_preact_l2: 1e-2,
                ..DdpgConfig::default()
            },
        ];
        for cfg in variants {
            let buf = random_buffer();
            let mut dense = Agent::new(49, &space, &cfg, &mut rng(1, 0)).unwrap();
            // `ddpg.candle_autograd` sends the same config's updates through candle.
            let candle = DdpgConfig {
                candle_autograd: true,
                ..cfg.clone()
            };
            let mut reference = Agent::new(49, &space, &candle, &mut rng(1, 0)).unwrap();
            assert!(dense.dense_path() && !reference.dense_path());
            let mut sample_rng = rng(2, 0);
            for step in 0..300 {
                let batch = buf.sample(64, &mut sample_rng);
                let a = dense.update(&batch, None, &mut rng(3, 0)).unwrap();
                let b = reference.update(&batch, None, &mut rng(3, 0)).unwrap();
                assert_eq!(a.qf_loss.to_bits(), b.qf_loss.to_bits(), "critic loss at update {step}");
                assert_eq!(a.actor_loss.to_bits(), b.actor_loss.to_bits(), "actor loss at update {step}");
            }
            assert_eq!(dense.updates(), reference.updates());
            assert!(state_bits(&dense) == state_bits(&reference), "weights or optimizer state differ");
        }
    }
}
