//! DDPG training: what DDPG does inside the shared off-policy loop ([`crate::run::offpolicy::train`]),
//! read top to bottom in `Ddpg`'s `act`, `observe` and `learn`.

use super::TrainConfig;
use super::agent::{Agent, Losses};
use super::noise::{ActionNoise, ParamNoise, ParamNoiseProbe};
use super::nstep::NStep;
use crate::env::wrappers::ActionRepeat;
use crate::env::{ActionSpace, Env, Step, make};
use crate::run::ReplayBuffer;
use crate::run::{EvalEnv, EvalStats, ckpt_dir, evaluate_policy, offpolicy, recover_agent_folder, seed_path};
use crate::util::{Rng, rng, write_atomic};
use anyhow::{Context, Result, bail};
use rand::Rng as _;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Column names of `train.csv` (stable: scripts and `plot curves` read them).
/// `return` is the env's true reward; `shaped_return` adds the reward shaping the agent
/// learned from (equal without shaping).
pub const CSV_HEADER: &str = "step,episode,return,length,terminated,truncated,distance,sps,qf_loss,actor_loss,shaped_return";

/// Summary of a finished training run.
#[derive(Debug, Clone, Serialize)]
pub struct TrainSummary {
    /// Agent steps done.
    pub steps: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Mean return of the last 10 training episodes.
    pub recent_return: f64,
    /// Agent steps per second over this invocation.
    pub sps: f64,
    /// Actions taken from the pattern library (critic-guided exploration), whole run.
    pub library_actions: u64,
}

/// The env of a training config, with its action repeat.
pub fn build_env(cfg: &TrainConfig) -> Result<ActionRepeat> {
    Ok(ActionRepeat::new(make(&cfg.env, &cfg.runner)?, cfg.ddpg.action_repeat))
}

/// Build an agent shaped for a config (weights are random until loaded).
pub fn agent_for(cfg: &TrainConfig) -> Result<(Agent, ActionRepeat)> {
    let env = build_env(cfg)?;
    let mut init = rng(cfg.seed, 0);
    let agent = Agent::new(env.observation_size(), &env.action_space(), &cfg.ddpg, &mut init)?;
    Ok((agent, env))
}

/// Load a trained agent from its run folder (`config.toml` + `checkpoint/model.safetensors`).
pub fn load_agent(dir: &Path) -> Result<(Agent, TrainConfig)> {
    let cfg = TrainConfig::load_saved(&dir.join("config.toml"))?;
    let (mut agent, _) = agent_for(&cfg)?;
    recover_agent_folder(dir, false)?;
    agent.load(&ckpt_dir(dir).join("model.safetensors"), false)?;
    Ok((agent, cfg))
}

/// Picks some training actions in place of the actor: critic-guided exploration over a pattern
/// library ([`crate::explore`]), asked with probability `explore.prob_at(step)` once learning
/// has started.
pub trait Explorer {
    /// The action for `obs`, valued with the agent's current critic.
    fn act(&mut self, agent: &Agent, obs: &[f32]) -> Result<Vec<f32>>;
}

/// Train one agent into `dir`. With `resume`, continue bit-for-bit from its last checkpoint.
/// A config with `explore.library` trains through [`crate::explore::train`].
///
/// ```
/// use musclepat::ddpg::{self, TrainConfig};
///
/// let dir = tempfile::tempdir()?;
/// let cfg = TrainConfig { env: "pendulum".into(), total_steps: 400, checkpoint_every: 200, ..Default::default() };
/// let summary = ddpg::train(&cfg, dir.path(), false, false)?;
/// assert_eq!((summary.steps, summary.episodes), (400, 2));
/// // An agent folder: config.toml, train.csv, the TensorBoard file, checkpoint/.
/// let stats = ddpg::evaluate(dir.path(), 2)?;
/// assert_eq!(stats.episodes, 2);
/// let scalars = musclepat::run::tensorboard::read_scalars(&dir.path().join("events.out.tfevents.musclepat"))?;
/// assert_eq!(scalars.iter().filter(|s| s.tag == "charts/episodic_return").count(), 2);
/// # Ok::<(), anyhow::Error>(())
/// ```
pub fn train(cfg: &TrainConfig, dir: &Path, resume: bool, progress: bool) -> Result<TrainSummary> {
    if let Some(lib) = &cfg.explore.library {
        bail!(
            "explore.library = {}: critic-guided exploration trains through musclepat::explore::train (`musclepat explore`)",
            lib.display()
        );
    }
    train_with(cfg, dir, resume, progress, None)
}

/// [`train`], with `explorer` choosing some of the actions (scenario A).
pub fn train_with(
    cfg: &TrainConfig,
    dir: &Path,
    resume: bool,
    progress: bool,
    explorer: Option<&mut dyn Explorer>,
) -> Result<TrainSummary> {
    let d = &cfg.ddpg;
    cfg.validate()?;
    let (mut agent, mut env) = agent_for(cfg)?;
    let ActionSpace::Box { low, high } = env.action_space() else {
        bail!("{}: DDPG needs a continuous action space", cfg.env)
    };
    let map = env.mirror();
    for (on, name) in [(d.reflection, "reflection"), (d.mirror_replay, "mirror_replay")] {
        if on && map.is_none() {
            bail!("ddpg.{name} = true, but env {} has no mirror maps", cfg.env);
        }
    }
    let mirror = map.clone().filter(|_| d.reflection);
    let mirrored = map.filter(|_| d.mirror_replay);
    let (obs_dim, act_dim) = (env.observation_size(), low.len());
    // A resumed run has its own checkpoint: the source need not be there any more.
    if let Some(src) = cfg.init_from.as_ref()
        && !crate::run::resumable(dir, resume)?
    {
        if cfg.env == "runner" {
            let file = src.join("config.toml");
            let trained = TrainConfig::load_saved(&file).with_context(|| format!("init_from {}", src.display()))?;
            cfg.runner.check_same_physics(&trained.runner, &file)?;
        }
        agent
            .load(&ckpt_dir(src).join("model.safetensors"), true)
            .with_context(|| format!("init_from {}", src.display()))?;
    }
    let mut learner = Ddpg {
        cfg,
        half: low.iter().zip(&high).map(|(l, h)| 0.5 * f64::from(h - l)).collect(),
        low,
        high,
        // A warm-started agent acts with its policy from the first step.
        random_until: if cfg.init_from.is_some() { 0 } else { d.learning_starts },
        replay: new_replay(d, obs_dim, act_dim),
        n_step: NStep::new(d.n_step, d.gamma),
        mirrored: mirrored.map(|m| (m, NStep::new(d.n_step, d.gamma))),
        noise: ActionNoise::new(act_dim),
        param_noise: ParamNoise {
            std: d.noise.param_noise_std,
        },
        perturbed: None,
        explorer,
        library_actions: 0,
        mirror,
        obs_dim,
        losses: Losses {
            qf_loss: f32::NAN,
            actor_loss: f32::NAN,
            td: Vec::new(),
        },
        ep_shaped: 0.0,
        origin: 0,
        active_head: 0,
        agent,
    };
    let validation = TrainConfig {
        runner: EvalEnv::reset_noise(cfg.eval_reset_noise_scale)
            .apply(&cfg.runner)
            .context("eval_reset_noise_scale")?,
        ..cfg.clone()
    };
    let make_env = || -> Result<Box<dyn Env>> { Ok(Box::new(build_env(&validation)?)) };
    let make_unperturbed = || -> Result<Box<dyn Env>> { Ok(Box::new(build_env(cfg)?)) };
    let mut lc = crate::loop_config!(cfg, TrainConfig, &make_env, None, Vec::new());
    if cfg.eval_unperturbed_episodes > 0 {
        lc.unperturbed = Some((&make_unperturbed, cfg.eval_unperturbed_episodes));
    }
    lc.restart = cfg.restart;
    lc.stall = cfg.stall;
    let s = offpolicy::train(&mut learner, &mut env, &lc, dir, resume, progress)?;
    Ok(TrainSummary {
        steps: s.steps,
        episodes: s.episodes,
        recent_return: s.recent_return,
        sps: s.sps,
        library_actions: learner.library_actions,
    })
}

/// RNG streams of restarted attempts' initial weights: `RESTART_STREAM + attempt`.
const RESTART_STREAM: u64 = 1000;

/// Prioritized replay's floor on a priority (`|TD error| + PER_FLOOR`): no transition's chance
/// falls to zero.
const PER_FLOOR: f64 = 1e-6;

/// The replay `d` asks for: prioritized with `per_alpha > 0`, else uniform.
fn new_replay(d: &super::DdpgConfig, obs_dim: usize, act_dim: usize) -> ReplayBuffer {
    if d.per_alpha > 0.0 {
        ReplayBuffer::prioritized(obs_dim, act_dim, d.buffer_size, d.per_alpha)
    } else {
        ReplayBuffer::new(obs_dim, act_dim, d.buffer_size)
    }
}

/// DDPG's part of the off-policy loop: the agent, its replay and its exploration.
struct Ddpg<'a, 'x> {
    cfg: &'a TrainConfig,
    agent: Agent,
    replay: ReplayBuffer,
    /// This episode's decisions on their way to `replay` (`n_step`; empty between episodes,
    /// where checkpoints and restarts happen).
    n_step: NStep,
    /// `mirror_replay`: the mirror map, and the mirrored decisions on their way to `replay`
    /// (empty between episodes too).
    mirrored: Option<(crate::env::MirrorMap, NStep)>,
    low: Vec<f32>,
    high: Vec<f32>,
    /// Half the action range per entry: the noise's scale.
    half: Vec<f64>,
    random_until: u64,
    noise: ActionNoise,
    param_noise: ParamNoise,
    /// This episode's perturbed actor (parameter noise), if it was drawn.
    perturbed: Option<crate::nn::Mlp>,
    explorer: Option<&'x mut (dyn Explorer + 'x)>,
    library_actions: u64,
    mirror: Option<crate::env::MirrorMap>,
    obs_dim: usize,
    losses: Losses,
    /// This episode's return as learned from (shaping included).
    ep_shaped: f64,
    /// The agent step this attempt started at (0 unless restarted): warm-up and the noise
    /// schedule count from it.
    origin: u64,
    /// The bootstrapped head this episode's parameter noise perturbs (`heads`; drawn per
    /// episode, 0 for DDPG).
    active_head: usize,
}

/// Whether replay slot `slot` counts in head `head`'s critic loss: a fixed Bernoulli(`p`)
/// draw per (seed, slot, head), so the masks need no storage and resume as they were.
fn bootstrap_mask(seed: u64, slot: usize, head: usize, p: f64) -> f32 {
    let mut z = seed ^ (slot as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (head as u64).wrapping_mul(0xD1B5_4A32_D192_ED03);
    // splitmix64's finaliser.
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    if ((z >> 11) as f64) * (1.0 / (1u64 << 53) as f64) < p {
        1.0
    } else {
        0.0
    }
}

impl Ddpg<'_, '_> {
    /// One update of every bootstrapped head on one minibatch, each row weighted by its
    /// mask for that head; the losses logged are the heads' means.
    fn learn_heads(&mut self, rng: &mut Rng) -> Result<Losses> {
        let d = &self.cfg.ddpg;
        let mut batch = self.replay.sample_indexed(d.batch_size, rng);
        let (mut qf, mut actor) = (0.0f32, 0.0f32);
        let k = self.agent.head_count();
        for h in 0..k {
            batch.weights = batch
                .indices
                .iter()
                .map(|&slot| bootstrap_mask(self.cfg.seed, slot, h, d.head_mask_prob))
                .collect();
            let l = self.agent.update_head(h, &batch, self.mirror.as_ref(), rng)?;
            qf += l.qf_loss;
            actor += l.actor_loss;
        }
        Ok(Losses {
            qf_loss: qf / k as f32,
            actor_loss: actor / k as f32,
            td: Vec::new(),
        })
    }
}

/// DDPG's part of `state.json`.
#[derive(Serialize, Deserialize)]
struct DdpgState {
    param_noise: ParamNoise,
    #[serde(default)]
    library_actions: u64,
    /// The attempt's first step (restarts; absent while 0).
    #[serde(default, skip_serializing_if = "is_zero")]
    origin: u64,
}

fn is_zero(x: &u64) -> bool {
    *x == 0
}

impl offpolicy::Learner for Ddpg<'_, '_> {
    type State = DdpgState;
    const COLUMNS: &'static str = ",qf_loss,actor_loss,shaped_return";

    fn begin_episode(&mut self, _step: u64, rng: &mut Rng) -> Result<()> {
        self.noise.reset();
        if self.agent.head_count() > 1 {
            self.active_head = rng.random_range(0..self.agent.head_count());
        }
        self.perturbed = if ParamNoise::choose(&self.cfg.ddpg.noise, rng) {
            Some(self.agent.head(self.active_head).perturbed_actor(self.param_noise.std, rng)?)
        } else {
            None
        };
        self.ep_shaped = 0.0;
        Ok(())
    }

    fn act(&mut self, obs: &[f32], step: u64, rng: &mut Rng) -> Result<Vec<f32>> {
        // Uniform before learning starts, then the policy plus exploration.
        let d = &self.cfg.ddpg;
        let library_turn = match &self.explorer {
            Some(_) if step - self.origin >= d.learning_starts => rng.random::<f64>() < self.cfg.explore.prob_at(step),
            _ => false,
        };
        let action: Vec<f32> = if step < self.random_until {
            self.low.iter().zip(&self.high).map(|(l, h)| rng.random_range(*l..=*h)).collect()
        } else if library_turn && let Some(x) = self.explorer.as_deref_mut() {
            self.library_actions += 1;
            x.act(&self.agent, obs)?
        } else if let Some(p) = &self.perturbed {
            p.forward_row(obs)?
        } else {
            let a = self.agent.act(obs)?;
            let sigma = d.noise.sigma_at(step - self.origin);
            let n = self.noise.sample(&d.noise, sigma, rng);
            a.iter()
                .zip(&n)
                .zip(&self.half)
                .map(|((a, n), h)| (f64::from(*a) + n * h) as f32)
                .collect()
        };
        let action: Vec<f32> = action
            .iter()
            .zip(self.low.iter().zip(&self.high))
            .map(|(a, (l, h))| a.clamp(*l, *h))
            .collect();
        Ok(if d.binary_actions { self.agent.binarize(&action) } else { action })
    }

    fn observe(&mut self, obs: &[f32], action: &[f32], s: &Step, _step: u64, done: bool) -> Result<()> {
        // The agent learns from the shaped reward; the log and every evaluation report the
        // true one.
        let learned = s.reward + s.info.shaping;
        let reward = (learned * self.cfg.ddpg.reward_scale) as f32;
        self.n_step
            .push(&mut self.replay, obs, action, reward, &s.observation, s.terminated, done);
        if let Some((m, window)) = &mut self.mirrored {
            // The reward and the end of an episode are the same for its mirror image.
            let next = m.obs(&s.observation);
            window.push(&mut self.replay, &m.obs(obs), &m.act(action), reward, &next, s.terminated, done);
        }
        self.ep_shaped += learned;
        Ok(())
    }

    fn learn(&mut self, step: u64, rng: &mut Rng) -> Result<()> {
        let d = &self.cfg.ddpg;
        if step - self.origin > d.learning_starts && step.is_multiple_of(d.train_freq as u64) && self.replay.len() >= d.batch_size {
            for _ in 0..d.updates_per_step {
                if d.heads > 1 {
                    self.losses = self.learn_heads(rng)?;
                } else {
                    let batch = if d.per_alpha > 0.0 {
                        // beta from per_beta to 1 (Schaul et al.'s annealing).
                        let progress = (step as f64 / d.per_beta_steps as f64).min(1.0);
                        self.replay
                            .sample_prioritized(d.batch_size, d.per_beta + (1.0 - d.per_beta) * progress, rng)
                    } else {
                        self.replay.sample(d.batch_size, rng)
                    };
                    self.losses = self.agent.update(&batch, self.mirror.as_ref(), rng)?;
                    self.replay.update_priorities(&batch.indices, &self.losses.td, PER_FLOOR);
                }
                if !self.losses.qf_loss.is_finite() {
                    bail!(
                        "step {step}: the critic's loss is {} (training diverged; lower ddpg.critic_lr = {} or ddpg.reward_scale = {})",
                        self.losses.qf_loss,
                        d.critic_lr,
                        d.reward_scale
                    );
                }
            }
        }
        // Adapt the parameter-noise scale to a target distance in action space.
        if let Some(p) = &self.perturbed
            && step.is_multiple_of(d.noise.param_noise_adapt_every.max(1))
            && self.replay.len() >= d.batch_size
        {
            let b = self.replay.sample(d.batch_size, rng);
            let x = candle_core::Tensor::from_slice(&b.obs, (b.n, self.obs_dim), &candle_core::Device::Cpu)?;
            let fresh;
            let probe = match d.noise.param_noise_probe {
                ParamNoiseProbe::Fresh => {
                    fresh = self.agent.head(self.active_head).perturbed_actor(self.param_noise.std, rng)?;
                    &fresh
                }
                ParamNoiseProbe::Episode => p,
            };
            let diff = (self.agent.head(self.active_head).actor.forward(&x)? - probe.forward(&x)?)?
                .sqr()?
                .mean_all()?
                .to_scalar::<f32>()?;
            let scale = self.half.iter().sum::<f64>() / self.half.len() as f64;
            self.param_noise.adapt(f64::from(diff).sqrt() / scale, d.noise.param_noise_target);
        }
        Ok(())
    }

    fn policy(&mut self, obs: &[f32]) -> Result<Vec<f32>> {
        self.agent.act(obs)
    }

    fn log_values(&self) -> String {
        format!(",{},{},{:.6}", self.losses.qf_loss, self.losses.actor_loss, self.ep_shaped)
    }

    fn progress_message(&self) -> String {
        format!("qf_loss {:.3}", self.losses.qf_loss)
    }

    fn save_checkpoint(&self, tmp: &Path) -> Result<()> {
        self.agent.save(&tmp.join("model.safetensors"))?;
        self.replay.save(&tmp.join("replay.safetensors"))
    }

    fn load_checkpoint(&mut self, ck: &Path) -> Result<()> {
        self.agent.load(&ck.join("model.safetensors"), true)?;
        self.replay = ReplayBuffer::load(&ck.join("replay.safetensors"), self.obs_dim, self.low.len())?;
        Ok(())
    }

    fn save_best(&self, best: &Path) -> Result<()> {
        // `best/` is an agent folder: every tool takes `--run .../best`.
        self.agent.save(&ckpt_dir(best).join("model.safetensors"))?;
        write_atomic(&best.join("config.toml"), toml::to_string_pretty(self.cfg)?.as_bytes())
    }

    fn state(&self) -> DdpgState {
        DdpgState {
            param_noise: self.param_noise.clone(),
            library_actions: self.library_actions,
            origin: self.origin,
        }
    }

    fn restore(&mut self, state: DdpgState) {
        self.param_noise = state.param_noise;
        self.library_actions = state.library_actions;
        if state.origin > 0 {
            self.origin = state.origin;
            self.random_until = if self.cfg.init_from.is_some() {
                state.origin
            } else {
                state.origin + self.cfg.ddpg.learning_starts
            };
        }
    }

    fn restart(&mut self, attempt: u64, step: u64) -> Result<()> {
        let d = &self.cfg.ddpg;
        // Attempt k's weights come from a stream of its own (attempt 0's is stream 0).
        let space = ActionSpace::Box {
            low: self.low.clone(),
            high: self.high.clone(),
        };
        self.agent = Agent::new(self.obs_dim, &space, d, &mut rng(self.cfg.seed, RESTART_STREAM + attempt))?;
        // A warm-started run starts over from its source, as its first attempt did.
        if let Some(src) = &self.cfg.init_from {
            self.agent
                .load(&ckpt_dir(src).join("model.safetensors"), true)
                .with_context(|| format!("restart attempt {attempt} from init_from {}", src.display()))?;
        }
        self.replay = new_replay(d, self.obs_dim, self.low.len());
        self.noise = ActionNoise::new(self.low.len());
        self.param_noise = ParamNoise {
            std: d.noise.param_noise_std,
        };
        self.perturbed = None;
        self.active_head = 0;
        self.origin = step;
        // A warm start acts with its policy from the first step (as in `train_with`).
        self.random_until = if self.cfg.init_from.is_some() {
            step
        } else {
            step + d.learning_starts
        };
        Ok(())
    }
}

/// Train several seeds of one config, one agent per core, each into `out/seed_{s}`.
pub fn train_many(cfg: &TrainConfig, seeds: &[u64], out: &Path, resume: bool, progress: bool) -> Result<Vec<(u64, TrainSummary)>> {
    train_seeds(cfg, seeds, out, |c, dir| train(c, dir, resume, progress))
}

/// `train(config, folder)` for one config per seed (`{seed}` in `init_from` filled in), one
/// agent per core, each into `out/seed_{s}`.
pub fn train_seeds(
    cfg: &TrainConfig,
    seeds: &[u64],
    out: &Path,
    train: impl Fn(&TrainConfig, &Path) -> Result<TrainSummary> + Sync,
) -> Result<Vec<(u64, TrainSummary)>> {
    let configs: Vec<TrainConfig> = seeds
        .iter()
        .map(|&seed| TrainConfig {
            seed,
            init_from: cfg.init_from.as_ref().map(|p| seed_path(p, seed)),
            ..cfg.clone()
        })
        .collect();
    crate::util::per_core(&configs, |c| train(c, &out.join(format!("seed_{}", c.seed))).map(|r| (c.seed, r)))
}

/// Evaluate the trained agent in `dir` (its own env settings, action repeat included).
/// Any agent kind, any option: [`crate::evaluate::evaluate`].
pub fn evaluate(dir: &Path, episodes: usize) -> Result<EvalStats> {
    evaluate_in(dir, episodes, EvalActor::Online, &EvalEnv::default())
}

/// Which of an agent's two actors acts in an evaluation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum EvalActor {
    /// The trained actor (what `eval` reports by default).
    #[default]
    Online,
    /// Its Polyak-averaged target copy (`tau` per update): a smoothed policy.
    Target,
}

/// [`evaluate`] with the chosen actor, on the agent's env changed by `changes` (e.g. perturbed
/// starts; `EvalEnv::default()` for none).
pub fn evaluate_in(dir: &Path, episodes: usize, actor: EvalActor, changes: &EvalEnv) -> Result<EvalStats> {
    let (mut agent, mut cfg) = load_agent(dir)?;
    if actor == EvalActor::Target {
        agent.act_with_target_actor()?;
    }
    cfg.runner = changes.apply(&cfg.runner)?;
    cfg.ddpg.action_repeat = changes.repeat(cfg.ddpg.action_repeat)?;
    evaluate_agent(&agent, &cfg, episodes)
}

/// Evaluate the best weights validation kept (`dir/best`), on the evaluation seeds (which
/// validation never saw).
pub fn evaluate_best(dir: &Path, episodes: usize) -> Result<EvalStats> {
    evaluate_best_in(dir, episodes, EvalActor::Online, &EvalEnv::default())
}

/// [`evaluate_best`] with the chosen actor, on the agent's env changed by `changes`.
pub fn evaluate_best_in(dir: &Path, episodes: usize, actor: EvalActor, changes: &EvalEnv) -> Result<EvalStats> {
    let Some(best) = crate::run::kept_agent(dir) else {
        bail!("{}: no best weights (train with eval_every > 0)", dir.display());
    };
    evaluate_in(&best, episodes, actor, changes)
}

fn evaluate_agent(agent: &Agent, cfg: &TrainConfig, episodes: usize) -> Result<EvalStats> {
    let mut env = build_env(cfg)?;
    let (mut near, mut total) = (0u64, 0u64);
    let mut stats = evaluate_policy(&mut env, episodes, |o| {
        // Saturation of the actor's own outputs, also when the env is given them binarized.
        let a = agent.act_continuous(o)?;
        for ((v, l), h) in a.iter().zip(&agent.low).zip(&agent.high) {
            let band = 0.05 * (h - l);
            near += u64::from(v - l <= band || h - v <= band);
        }
        total += a.len() as u64;
        Ok(if agent.binary_actions() { agent.binarize(&a) } else { a })
    })?;
    stats.saturation = Some(near as f64 / total.max(1) as f64);
    Ok(stats)
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_csv_header_is_the_loops_columns_then_ddpgs() {
        use crate::run::offpolicy::{CSV_COLUMNS, Learner};
        assert_eq!(format!("{CSV_COLUMNS}{}", <super::Ddpg as Learner>::COLUMNS), super::CSV_HEADER);
    }
}
