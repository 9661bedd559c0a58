//! DecQN (Seyde et al., ICLR 2023, "Solving continuous control via Q-learning"): one Q-value
//! per muscle and per bang-bang choice (off, on), `Q(s, a) = mean_i Q_i(s, a_i)`, so the action
//! space is every one of the 2^18 patterns and the greedy pattern is each muscle's own argmax.
//! On another continuous env each action entry is bang-bang between its bounds (Pendulum:
//! torque -2 or +2).
//! A `dqn` config with `dqn.decoupled = true` trains one; it runs in the shared off-policy loop
//! with DQN's settings (epsilon, n-step, Double DQN, Huber, Polyak target). With a library it
//! chooses among the library's patterns only (the greedy one by the same per-muscle values, a
//! `[M] x [M, P]` product), and with `dqn.grow_after` the library grows: a pattern outside it
//! that the per-muscle greedy choice keeps preferring joins it.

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
use serde::{Deserialize, Serialize};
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
    /// The patterns it chooses among (None: every pattern).
    set: Option<PatternSet>,
}

/// A DecQN agent's library: its patterns as sub-actions (0.0 / 1.0 per muscle), transposed
/// for scoring, and their bits for membership.
struct PatternSet {
    rows: Vec<Vec<f32>>,
    /// `[M, P]`.
    t: Vec<f32>,
    bits: std::collections::HashSet<u32>,
}

impl PatternSet {
    /// The set of `patterns` (entries above 0.5 on; duplicates dropped), `muscles` wide.
    fn of(patterns: &[Vec<f32>], muscles: usize) -> Result<Self> {
        let mut set = PatternSet {
            rows: Vec::new(),
            t: Vec::new(),
            bits: Default::default(),
        };
        for p in patterns {
            if p.len() != muscles {
                bail!("a library pattern of {} entries for {muscles} muscles", p.len());
            }
            let row: Vec<f32> = p.iter().map(|&x| if x > 0.5 { 1.0 } else { 0.0 }).collect();
            if set.bits.insert(bits_of(&row)) {
                set.rows.push(row);
            }
        }
        if set.rows.is_empty() {
            bail!("an empty library: no patterns to choose among");
        }
        set.transpose();
        Ok(set)
    }

    /// Add a pattern (false: already there).
    fn push(&mut self, row: Vec<f32>) -> bool {
        if !self.bits.insert(bits_of(&row)) {
            return false;
        }
        self.rows.push(row);
        self.transpose();
        true
    }

    /// `t` from `rows`.
    fn transpose(&mut self) {
        let (p, m) = (self.rows.len(), self.rows.first().map_or(0, Vec::len));
        self.t = (0..m).flat_map(|i| self.rows.iter().map(move |r| r[i])).collect();
        debug_assert_eq!(self.t.len(), m * p);
    }
}

/// Each muscle's greedy choice from the network's outputs `v` (`[n, 2 M]`: off, on per
/// muscle); ties go to off.
fn per_muscle(v: &[f32]) -> Vec<f32> {
    v.chunks(2).map(|c| if c[1] > c[0] { 1.0 } else { 0.0 }).collect()
}

/// A pattern's bits (muscle `i` at bit `i`, as [`crate::harvest::Pattern`]).
fn bits_of(row: &[f32]) -> u32 {
    row.iter().enumerate().fold(0, |b, (i, &x)| if x > 0.5 { b | (1 << i) } else { b })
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
            set: None,
        })
    }

    /// Choose among `patterns` only (sub-actions, 0.0 / 1.0 per muscle; duplicates dropped).
    pub fn with_patterns(mut self, patterns: &[Vec<f32>]) -> Result<Self> {
        self.set = Some(PatternSet::of(patterns, self.muscles)?);
        Ok(self)
    }

    /// The patterns it chooses among (None: every pattern), in the order they joined.
    pub fn patterns(&self) -> Option<&[Vec<f32>]> {
        self.set.as_ref().map(|s| s.rows.as_slice())
    }

    /// Each state's greedy pattern, in the library if it has one, from the network's
    /// per-muscle outputs `v` (`[n, 2 M]`).
    fn greedy_of(&self, v: &[f32], n: usize) -> Vec<f32> {
        let Some(set) = &self.set else {
            return per_muscle(v);
        };
        // Q(s, p) = (sum_i off_i + sum_i p_i (on_i - off_i)) / M: only the second sum varies.
        let m = self.muscles;
        let gain: Vec<f32> = v.chunks(2).map(|c| c[1] - c[0]).collect();
        let p = set.rows.len();
        let scores = crate::actions::q::product(n, m, p, &gain, &set.t);
        (0..n)
            .flat_map(|i| set.rows[crate::actions::argmax(&scores[i * p..(i + 1) * p])].iter().copied())
            .collect()
    }

    /// One state's greedy pattern (as [`Self::act`]) and, with a library, the per-muscle
    /// greedy pattern over every pattern where it lies outside the library.
    pub fn act_and_outside(&self, obs: &[f32]) -> Result<(Vec<f32>, Option<Vec<f32>>)> {
        let v: Vec<f32> = self
            .q
            .forward_detached(&Tensor::from_slice(obs, (1, self.obs_dim), &Device::Cpu)?)?
            .flatten_all()?
            .to_vec1()?;
        let chosen = self.greedy_of(&v, 1);
        let outside = self.set.as_ref().and_then(|set| {
            let free = per_muscle(&v);
            (!set.bits.contains(&bits_of(&free))).then_some(free)
        });
        Ok((chosen, outside))
    }

    /// Add a pattern to the library (false: already there, or no library).
    fn grow(&mut self, pattern: Vec<f32>) -> bool {
        self.set.as_mut().is_some_and(|s| s.push(pattern))
    }

    /// Each muscle's greedy choice for `n` states (`[n, M]` of 0.0 / 1.0), under the online or
    /// `target` network (ties go to off); with a library, its pattern of highest Q (ties to
    /// the first).
    pub fn greedy(&self, obs: &[f32], n: usize, target: bool) -> Result<Vec<f32>> {
        let net = if target { &self.target } else { &self.q };
        let out = net.forward_detached(&Tensor::from_slice(obs, (n, self.obs_dim), &Device::Cpu)?)?;
        let v: Vec<f32> = out.flatten_all()?.to_vec1()?;
        Ok(self.greedy_of(&v, n))
    }

    /// The greedy pattern of one state, as excitations.
    pub fn act(&self, obs: &[f32]) -> Result<Vec<f32>> {
        self.greedy(obs, 1, false)
    }

    /// `Q(s, p) = mean_i Q_i(s, p_i)` of one state at each of `patterns` (sub-actions, 0.0 or
    /// 1.0 per muscle), under the online network.
    pub fn q_patterns(&self, obs: &[f32], patterns: &[Vec<f32>]) -> Result<Vec<f32>> {
        let out: Vec<f32> = self
            .q
            .forward_detached(&Tensor::from_slice(obs, (1, self.obs_dim), &Device::Cpu)?)?
            .flatten_all()?
            .to_vec1()?;
        patterns
            .iter()
            .map(|p| {
                if p.len() != self.muscles {
                    bail!("a pattern of {} entries for {} muscles", p.len(), self.muscles);
                }
                let sum: f32 = p.iter().enumerate().map(|(i, &b)| out[2 * i + usize::from(b > 0.5)]).sum();
                Ok(sum / self.muscles as f32)
            })
            .collect()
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
        if let Some(set) = &self.set {
            // The library as it stands (grown patterns included): the weights choose among it.
            let flat: Vec<f32> = set.rows.iter().flatten().copied().collect();
            t.insert(
                "decqn.patterns".into(),
                Tensor::from_vec(flat, (set.rows.len(), self.muscles), &Device::Cpu)?,
            );
        }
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
        match (t.get("decqn.patterns"), &self.set) {
            (Some(p), _) => {
                let rows: Vec<Vec<f32>> = p.to_vec2().with_context(|| format!("{}: decqn.patterns", path.display()))?;
                self.set = Some(PatternSet::of(&rows, self.muscles).with_context(|| format!("{}: decqn.patterns", path.display()))?);
            }
            (None, Some(_)) => bail!("{}: no decqn.patterns for an agent over a library", path.display()),
            (None, None) => {}
        }
        Ok(())
    }
}

/// The bang-bang ends of a config's env: each action entry's (low, high); one binary
/// sub-action per entry (a muscle on the runner).
pub fn bounds(env: &dyn Env, cfg: &DqnTrainConfig) -> Result<Bounds> {
    match env.action_space() {
        ActionSpace::Box { low, high } => Ok(Bounds { low, high }),
        ActionSpace::Discrete(_) => bail!("dqn.decoupled: env {} has discrete actions; DecQN needs continuous ones", cfg.env),
    }
}

/// Each action entry's two choices.
pub struct Bounds {
    low: Vec<f32>,
    high: Vec<f32>,
}

impl Bounds {
    /// The env action of sub-actions `bits` (0: low, 1: high; the runner's 0 and 1).
    pub fn action(&self, bits: &[f32]) -> Vec<f32> {
        bits.iter()
            .zip(self.low.iter().zip(&self.high))
            .map(|(&b, (&l, &h))| l + b * (h - l))
            .collect()
    }
}

/// RNG streams of restarted attempts' initial weights: `RESTART_STREAM + attempt` (as DDPG's).
const RESTART_STREAM: u64 = 1000;

/// Train one DecQN agent into `dir` (see [`super::train_until`]).
pub fn train_until(cfg: &DqnTrainConfig, dir: &Path, resume: bool, progress: bool, stop_after: Option<u64>) -> Result<DqnSummary> {
    if cfg.init_critic.is_some() || cfg.demo.is_some() {
        bail!("dqn.decoupled trains from scratch: drop init_critic and demo");
    }
    let mut env = build_env(cfg)?;
    let ends = bounds(&env, cfg)?;
    let (obs_dim, m) = (env.observation_size(), ends.low.len());
    let mut agent = DecqnAgent::new(obs_dim, m, &cfg.dqn, &mut rng(cfg.seed, 0))?;
    if let Some(l) = &cfg.library {
        let lib = crate::harvest::PatternLibrary::load(l)?;
        let patterns: Vec<Vec<f32>> = lib.action_set(cfg.top, cfg.expansion)?.iter().map(|p| p.excitations()).collect();
        agent = agent
            .with_patterns(&patterns)
            .with_context(|| format!("{}: a library for {} sub-actions", l.display(), m))?;
    }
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
        growth: Growth::default(),
        origin: 0,
    };
    let s = run_loop(&mut learner, &mut env, cfg, dir, (resume, progress, stop_after), Vec::new())?;
    Ok(DqnSummary {
        steps: s.steps,
        episodes: s.episodes,
        recent_return: s.recent_return,
        sps: s.sps,
        // The library as grown, or every pattern of the env's entries.
        actions: match learner.agent.patterns() {
            Some(p) => p.len(),
            None => 1usize.checked_shl(m as u32).unwrap_or(usize::MAX),
        },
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
    growth: Growth,
    /// The agent step the current attempt started at: its exploration and learning
    /// schedules count from here.
    origin: u64,
}

/// A growing library's record (`dqn.grow_after`): the patterns that joined, and the
/// decisions so far at which each outside pattern was the per-muscle greedy choice.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct Growth {
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    joined: Vec<Joined>,
    /// (pattern bits, decisions), by bits.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pending: Vec<(u32, u64)>,
}

/// One pattern that joined the library.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Joined {
    /// The agent step of the decision that added it.
    step: u64,
    /// The pattern, muscle 0 first.
    pattern: String,
    /// Library size after it joined.
    library: usize,
}

/// DecQN's part of `state.json`: the last loss, and a growing library's record.
#[derive(Serialize, Deserialize)]
struct DecqnState {
    #[serde(flatten)]
    loss: LossState,
    #[serde(default, flatten)]
    growth: Growth,
    /// The agent step the current attempt started at (restarts).
    #[serde(default, skip_serializing_if = "crate::util::is_zero")]
    origin: u64,
}

impl Decqn<'_> {
    /// Count a decision at which the per-muscle greedy pattern lay outside the library;
    /// at `dqn.grow_after` decisions it joins.
    fn count_outside(&mut self, pattern: Vec<f32>, step: u64) {
        let bits = bits_of(&pattern);
        let at = self.growth.pending.partition_point(|&(b, _)| b < bits);
        if self.growth.pending.get(at).is_none_or(|&(b, _)| b != bits) {
            self.growth.pending.insert(at, (bits, 0));
        }
        self.growth.pending[at].1 += 1;
        if self.growth.pending[at].1 >= self.cfg.dqn.grow_after {
            self.growth.pending.remove(at);
            let text: String = pattern.iter().map(|&x| if x > 0.5 { '1' } else { '0' }).collect();
            if self.agent.grow(pattern) {
                let library = self.agent.patterns().map_or(0, <[_]>::len);
                self.growth.joined.push(Joined {
                    step,
                    pattern: text,
                    library,
                });
            }
        }
    }

    /// `library_growth.csv`: one row per pattern that joined.
    fn growth_csv(&self) -> String {
        let mut s = String::from("step,pattern,library\n");
        for j in &self.growth.joined {
            s += &format!("{},{},{}\n", j.step, j.pattern, j.library);
        }
        s
    }
}

impl Learner for Decqn<'_> {
    type State = DecqnState;
    const COLUMNS: &'static str = ",qf_loss,epsilon";

    fn begin_episode(&mut self, _step: u64, _rng: &mut Rng) -> Result<()> {
        self.window.clear();
        Ok(())
    }

    fn act(&mut self, obs: &[f32], step: u64, rng: &mut Rng) -> Result<Vec<f32>> {
        // Uniform patterns before learning starts, then epsilon-greedy: with probability
        // epsilon a uniform pattern (each muscle a fair coin), else each muscle's argmax.
        let d = &self.cfg.dqn;
        let age = step - self.origin;
        self.eps = epsilon_at(self.cfg, age);
        self.action = if age < d.learning_starts || rng.random::<f64>() < self.eps {
            match self.agent.patterns() {
                Some(p) => p[rng.random_range(0..p.len())].clone(),
                None => (0..self.muscles).map(|_| if rng.random::<bool>() { 1.0 } else { 0.0 }).collect(),
            }
        } else if d.grow_after > 0 {
            let (chosen, outside) = self.agent.act_and_outside(obs)?;
            if let Some(p) = outside {
                self.count_outside(p, step);
            }
            chosen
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
        if let Some(lr) = update_at(self.cfg, step - self.origin, self.replay.len()) {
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
        if self.cfg.dqn.grow_after > 0
            && let Some(dir) = tmp.parent()
        {
            write_atomic(&dir.join("library_growth.csv"), self.growth_csv().as_bytes())?;
        }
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

    fn restart(&mut self, attempt: u64, step: u64) -> Result<()> {
        // Attempt k's weights come from a stream of its own (attempt 0's is stream 0); the
        // library keeps the patterns that joined it.
        let mut agent = DecqnAgent::new(
            self.obs_dim,
            self.muscles,
            &self.cfg.dqn,
            &mut rng(self.cfg.seed, RESTART_STREAM + attempt),
        )?;
        if let Some(p) = self.agent.patterns() {
            agent = agent.with_patterns(p)?;
        }
        self.agent = agent;
        self.replay = ReplayBuffer::new(self.obs_dim, self.muscles + 1, self.cfg.dqn.buffer_size);
        self.window.clear();
        self.loss = f32::NAN;
        self.origin = step;
        Ok(())
    }

    fn state(&self) -> DecqnState {
        DecqnState {
            loss: LossState::of(self.loss),
            growth: self.growth.clone(),
            origin: self.origin,
        }
    }

    fn restore(&mut self, state: DecqnState) {
        self.loss = state.loss.loss();
        self.growth = state.growth;
        self.origin = state.origin;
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
    cfg.dqn.action_repeat = changes.repeat(cfg.dqn.action_repeat)?;
    let mut env = build_env(&cfg)?;
    let ends = bounds(&env, &cfg)?;
    evaluate_policy(&mut env, episodes, |o| Ok(ends.action(&agent.act(o)?)))
}
