//! DecQN (Seyde et al., ICLR 2023, "Solving continuous control via Q-learning"): one Q-value
//! per muscle and per bang-bang choice (off, on), `Q(s, a) = mean_i Q_i(s, a_i)`, so the action
//! space is every one of the 2^18 patterns and the greedy pattern is each muscle's own argmax.
//! On another continuous env each action entry is bang-bang between its bounds (Pendulum:
//! torque -2 or +2).
//! A `dqn` config with `dqn.decoupled = true` and no library trains one; it runs in the shared
//! off-policy loop with DQN's settings (epsilon, n-step, Double DQN, Huber, Polyak target).

use super::shared::{LossState, NStepWindow, epsilon_at, run_loop, update_at};
use super::{DqnSummary, DqnTrainConfig, build_env};
use crate::env::{ActionSpace, Env, Step};
use crate::nn::io::{load_tensors, save_tensors};
use crate::nn::trio::{counter_tensor, load_trio, read_counter, trio_tensors};
use crate::nn::{Adam, AdamConfig, Mlp};
use crate::run::offpolicy::Learner;
use crate::run::{Batch, ReplayBuffer};
use crate::run::{EvalEnv, EvalStats, best_weights, ckpt_dir, evaluate_policy, recover_agent_folder};
use crate::util::{Rng, rng, write_atomic};
use anyhow::{Context, Result, bail};
use candle_core::{D, DType, Device, Tensor};
use rand::Rng as _;
use std::collections::HashMap;
use std::path::Path;

/// Online and target decoupled Q-networks (`[n, 2 M]` outputs: muscle `i` off at `2 i`, on at
/// `2 i + 1`), with Adam.
pub struct DecqnAgent {
    q: Mlp,
    target: Mlp,
    opt: Adam,
    muscles: usize,
    obs_dim: usize,
    updates: u64,
    cfg: super::DqnConfig,
}

impl DecqnAgent {
    /// Fresh networks for `obs_dim` inputs and `muscles` binary sub-actions.
    pub fn new(obs_dim: usize, muscles: usize, cfg: &super::DqnConfig, rng: &mut Rng) -> Result<Self> {
        let mc = super::agent::q_mlp(cfg);
        let q = Mlp::new(obs_dim, 2 * muscles, &mc, rng)?;
        let target = Mlp::new(obs_dim, 2 * muscles, &mc, rng)?;
        target.copy_from(&q)?;
        Ok(Self {
            opt: Adam::new(&q.vars(), AdamConfig::with_lr(cfg.lr)),
            q,
            target,
            muscles,
            obs_dim,
            updates: 0,
            cfg: cfg.clone(),
        })
    }

    /// Each muscle's greedy choice for `n` states (`[n, M]` of 0.0 / 1.0), under the online or
    /// `target` network. Ties go to off.
    pub fn greedy(&self, obs: &[f32], n: usize, target: bool) -> Result<Vec<f32>> {
        let net = if target { &self.target } else { &self.q };
        let out = net.forward_detached(&Tensor::from_slice(obs, (n, self.obs_dim), &Device::Cpu)?)?;
        let v: Vec<f32> = out.flatten_all()?.to_vec1()?;
        Ok(v.chunks(2).map(|c| if c[1] > c[0] { 1.0 } else { 0.0 }).collect())
    }

    /// The greedy pattern of one state, as excitations.
    pub fn act(&self, obs: &[f32]) -> Result<Vec<f32>> {
        self.greedy(obs, 1, false)
    }

    /// `mean_i Q_i(s, a_i)` of `net` at sub-actions `bits` (`[n, M]`), with gradients.
    fn q_of(&self, net: &Mlp, obs: &Tensor, bits: &Tensor) -> Result<Tensor> {
        let n = obs.dim(0)?;
        let out = net.forward(obs)?.reshape((n, self.muscles, 2))?;
        let idx = bits.to_dtype(DType::U32)?.reshape((n, self.muscles, 1))?;
        Ok(out.gather(&idx, D::Minus1)?.squeeze(D::Minus1)?.mean(1)?)
    }

    /// One update on a batch whose action rows are `[bits (M), k]`: the pattern taken and
    /// the rewards summed into the transition. Returns the loss.
    pub fn update(&mut self, b: &Batch) -> Result<f32> {
        let (n, m, dev) = (b.n, self.muscles, &Device::Cpu);
        let row = m + 1;
        let bits: Vec<f32> = (0..n).flat_map(|i| b.act[i * row..i * row + m].iter().copied()).collect();
        let k: Vec<f32> = (0..n).map(|i| b.act[i * row + m]).collect();
        // Double DQN per muscle: the online network picks each next sub-action, the target values it.
        let next = Tensor::from_slice(&b.next_obs, (n, self.obs_dim), dev)?;
        let next_bits = if self.cfg.double_dqn {
            self.greedy(&b.next_obs, n, false)?
        } else {
            self.greedy(&b.next_obs, n, true)?
        };
        let next_bits = Tensor::from_vec(next_bits, (n, m), dev)?;
        let next_q: Vec<f32> = self.q_of(&self.target, &next, &next_bits)?.detach().to_vec1()?;
        let gamma = self.cfg.gamma as f32;
        let y: Vec<f32> = (0..n)
            .map(|i| b.rew[i] + gamma.powi(k[i] as i32) * (1.0 - b.done[i]) * next_q[i])
            .collect();
        let obs = Tensor::from_slice(&b.obs, (n, self.obs_dim), dev)?;
        let q = self.q_of(&self.q, &obs, &Tensor::from_vec(bits, (n, m), dev)?)?;
        let err = (q - Tensor::from_vec(y, n, dev)?)?;
        let loss = super::agent::td_loss(&err, &self.cfg)?;
        let mut grads = loss.backward()?;
        let vars = self.q.vars();
        if self.cfg.max_grad_norm > 0.0 {
            crate::nn::clip_grad_norm(&vars, &mut grads, self.cfg.max_grad_norm)?;
        }
        self.opt.step(&vars, &grads)?;
        self.updates += 1;
        Ok(loss.to_scalar()?)
    }

    /// Move the target toward the online network (Polyak, `tau`; 1: copy).
    pub fn sync_target(&mut self) -> Result<()> {
        if self.cfg.tau >= 1.0 {
            self.target.copy_from(&self.q)
        } else {
            self.target.soft_update_from(&self.q, self.cfg.tau as f32)
        }
    }

    /// Change the learning rate (the schedule of `lr_final`).
    pub fn set_lr(&mut self, lr: f64) {
        self.opt.cfg.lr = lr;
    }

    /// Save networks and optimizer (atomically).
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut t: HashMap<String, Tensor> = HashMap::new();
        t.extend(trio_tensors("decqn", &self.q, &self.target, &self.opt)?);
        t.insert("updates".into(), counter_tensor(self.updates)?);
        save_tensors(&t, path)
    }

    /// Load a checkpoint; shape mismatches name the file and tensor.
    pub fn load(&mut self, path: &Path, with_optimizer: bool) -> Result<()> {
        let t = load_tensors(path)?;
        load_trio(
            "decqn",
            (&self.q, &self.target, &mut self.opt),
            &t,
            &path.display().to_string(),
            with_optimizer,
        )?;
        if with_optimizer && let Some(u) = read_counter(&t, "updates")? {
            self.updates = u;
        }
        Ok(())
    }
}

/// The bang-bang ends of a config's env: each action entry's (low, high); one binary
/// sub-action per entry (a muscle on the runner).
fn bounds(env: &dyn Env, cfg: &DqnTrainConfig) -> Result<Bounds> {
    match env.action_space() {
        ActionSpace::Box { low, high } => Ok(Bounds { low, high }),
        ActionSpace::Discrete(_) => bail!("dqn.decoupled: env {} has discrete actions; DecQN needs continuous ones", cfg.env),
    }
}

/// Each action entry's two choices.
struct Bounds {
    low: Vec<f32>,
    high: Vec<f32>,
}

impl Bounds {
    /// The env action of sub-actions `bits` (0: low, 1: high; the runner's 0 and 1).
    fn action(&self, bits: &[f32]) -> Vec<f32> {
        bits.iter()
            .zip(self.low.iter().zip(&self.high))
            .map(|(&b, (&l, &h))| l + b * (h - l))
            .collect()
    }
}

/// Train one DecQN agent into `dir` (see [`super::train_until`]).
pub fn train_until(cfg: &DqnTrainConfig, dir: &Path, resume: bool, progress: bool, stop_after: Option<u64>) -> Result<DqnSummary> {
    if let Some(l) = &cfg.library {
        bail!("{}: dqn.decoupled chooses among every pattern; drop the library", l.display());
    }
    if cfg.init_critic.is_some() || cfg.demo.is_some() {
        bail!("dqn.decoupled trains from scratch: drop init_critic and demo");
    }
    let mut env = build_env(cfg)?;
    let ends = bounds(&env, cfg)?;
    let (obs_dim, m) = (env.observation_size(), ends.low.len());
    let agent = DecqnAgent::new(obs_dim, m, &cfg.dqn, &mut rng(cfg.seed, 0))?;
    let mut learner = Decqn {
        cfg,
        agent,
        replay: ReplayBuffer::new(obs_dim, m + 1, cfg.dqn.buffer_size),
        window: NStepWindow::new(),
        action: vec![0.0; m],
        eps: cfg.dqn.exploration_initial_eps,
        loss: f32::NAN,
        obs_dim,
        muscles: m,
        ends,
    };
    let s = run_loop(&mut learner, &mut env, cfg, dir, (resume, progress, stop_after), Vec::new())?;
    Ok(DqnSummary {
        steps: s.steps,
        episodes: s.episodes,
        recent_return: s.recent_return,
        sps: s.sps,
        // Every pattern of the env's entries.
        actions: 1usize.checked_shl(m as u32).unwrap_or(usize::MAX),
    })
}

/// DecQN's part of the off-policy loop.
struct Decqn<'a> {
    cfg: &'a DqnTrainConfig,
    agent: DecqnAgent,
    replay: ReplayBuffer,
    /// The episode's last steps, for n-step returns.
    window: NStepWindow<Vec<f32>>,
    action: Vec<f32>,
    eps: f64,
    loss: f32,
    obs_dim: usize,
    muscles: usize,
    ends: Bounds,
}

impl Learner for Decqn<'_> {
    type State = LossState;
    const COLUMNS: &'static str = ",qf_loss,epsilon";

    fn begin_episode(&mut self, _step: u64, _rng: &mut Rng) -> Result<()> {
        self.window.clear();
        Ok(())
    }

    fn act(&mut self, obs: &[f32], step: u64, rng: &mut Rng) -> Result<Vec<f32>> {
        // Uniform patterns before learning starts, then epsilon-greedy: with probability
        // epsilon a uniform pattern (each muscle a fair coin), else each muscle's argmax.
        let d = &self.cfg.dqn;
        self.eps = epsilon_at(self.cfg, step);
        self.action = if step < d.learning_starts || rng.random::<f64>() < self.eps {
            (0..self.muscles).map(|_| if rng.random::<bool>() { 1.0 } else { 0.0 }).collect()
        } else {
            self.agent.act(obs)?
        };
        Ok(self.ends.action(&self.action))
    }

    fn observe(&mut self, obs: &[f32], _action: &[f32], s: &Step, _step: u64, done: bool) -> Result<()> {
        let d = &self.cfg.dqn;
        let reward = ((s.reward + s.info.shaping) * d.reward_scale) as f32;
        let replay = &mut self.replay;
        // Replay action rows are [bits (M), k].
        self.window.push(
            (obs.to_vec(), self.action.clone(), reward),
            d.n_step,
            d.gamma as f32,
            done,
            |o0, mut a0, k, ret| {
                a0.push(k as f32);
                replay.push(&o0, &a0, ret, &s.observation, s.terminated)
            },
        );
        Ok(())
    }

    fn learn(&mut self, step: u64, rng: &mut Rng) -> Result<()> {
        let d = &self.cfg.dqn;
        if let Some(lr) = update_at(self.cfg, step, self.replay.len()) {
            if let Some(lr) = lr {
                self.agent.set_lr(lr);
            }
            for _ in 0..d.gradient_steps {
                let batch = self.replay.sample(d.batch_size, rng);
                self.loss = self.agent.update(&batch)?;
                if !self.loss.is_finite() {
                    bail!(
                        "step {step}: the DecQN loss is {} (training diverged; lower dqn.lr = {})",
                        self.loss,
                        d.lr
                    );
                }
            }
        }
        if step.is_multiple_of(d.target_update_interval) {
            self.agent.sync_target()?;
        }
        Ok(())
    }

    fn policy(&mut self, obs: &[f32]) -> Result<Vec<f32>> {
        Ok(self.ends.action(&self.agent.act(obs)?))
    }

    fn log_values(&self) -> String {
        format!(",{},{:.4}", self.loss, self.eps)
    }

    fn progress_message(&self) -> String {
        format!("qf_loss {:.3} eps {:.2}", self.loss, self.eps)
    }

    fn log_line(&self) -> String {
        format!(" charts/epsilon {:.3}", self.eps)
    }

    fn save_checkpoint(&self, tmp: &Path) -> Result<()> {
        self.agent.save(&tmp.join("model.safetensors"))?;
        self.replay.save(&tmp.join("replay.safetensors"))
    }

    fn load_checkpoint(&mut self, ck: &Path) -> Result<()> {
        self.agent.load(&ck.join("model.safetensors"), true)?;
        self.replay = ReplayBuffer::load(&ck.join("replay.safetensors"), self.obs_dim, self.muscles + 1)?;
        Ok(())
    }

    fn save_best(&self, best: &Path) -> Result<()> {
        self.agent.save(&ckpt_dir(best).join("model.safetensors"))?;
        write_atomic(&best.join("config.toml"), toml::to_string_pretty(self.cfg)?.as_bytes())
    }

    fn state(&self) -> LossState {
        LossState::of(self.loss)
    }

    fn restore(&mut self, state: LossState) {
        self.loss = state.loss();
    }
}

/// A trained DecQN agent (final weights, or `best`'s) and its config.
pub fn load_agent(dir: &Path, best: bool) -> Result<(DecqnAgent, DqnTrainConfig)> {
    let cfg = DqnTrainConfig::load_saved(&dir.join("config.toml"))?;
    let env = build_env(&cfg)?;
    let m = bounds(&env, &cfg)?.low.len();
    let mut agent = DecqnAgent::new(env.observation_size(), m, &cfg.dqn, &mut rng(cfg.seed, 0))?;
    recover_agent_folder(dir, false)?;
    let weights = if best {
        best_weights(dir).with_context(|| format!("{}: no best weights (train with eval_every > 0)", dir.display()))?
    } else {
        ckpt_dir(dir).join("model.safetensors")
    };
    agent.load(&weights, false)?;
    Ok((agent, cfg))
}

/// Evaluate a DecQN agent (greedy; final weights or, with `best`, the kept ones) on its env
/// changed by `changes`.
pub fn evaluate(dir: &Path, episodes: usize, changes: &EvalEnv, best: bool) -> Result<EvalStats> {
    let (agent, mut cfg) = load_agent(dir, best)?;
    cfg.runner = changes.apply(&cfg.runner)?;
    let mut env = build_env(&cfg)?;
    let ends = bounds(&env, &cfg)?;
    evaluate_policy(&mut env, episodes, |o| Ok(ends.action(&agent.act(o)?)))
}
