//! The DDPG training loop, CleanRL-style: one function, top to bottom.

use super::TrainConfig;
use super::agent::{Agent, Losses};
use super::noise::{ActionNoise, ParamNoise, ParamNoiseProbe};
use super::replay::ReplayBuffer;
use crate::env::wrappers::ActionRepeat;
use crate::env::{ActionSpace, Env, make};
use crate::run::{
    EvalStats, VALIDATION_SEED_BASE, ckpt_dir, episode_seed, evaluate_policy, evaluate_policy_from, progress_bar, progress_visible,
    record_validation, recover_agent_folder, seed_path,
};
use crate::util::{Rng, read_to_string, rng, write_atomic, write_folder_atomic};
use anyhow::{Context, Result, bail};
use rand::Rng as _;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;
use std::time::Instant;

/// Column names of `train.csv` (stable: scripts and `plot curves` read them).
/// `return` is the env's true reward; `shaped_return` adds the reward shaping the agent
/// learned from (equal without shaping).
pub const CSV_HEADER: &str = "step,episode,return,length,terminated,truncated,distance,sps,qf_loss,actor_loss,shaped_return";

/// Everything besides weights and replay that a bit-for-bit resume needs.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct TrainState {
    step: u64,
    episode: u64,
    rng: Rng,
    param_noise: ParamNoise,
    csv_rows: u64,
    #[serde(default)]
    library_actions: u64,
    /// Validation rounds done and the best score so far.
    #[serde(default)]
    last_eval: u64,
    #[serde(default)]
    best_score: Option<f64>,
}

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
    mut explorer: Option<&mut dyn Explorer>,
) -> Result<TrainSummary> {
    let d = &cfg.ddpg;
    let (mut agent, mut env) = agent_for(cfg)?;
    let ActionSpace::Box { low, high } = env.action_space() else {
        bail!("{}: DDPG needs a continuous action space", cfg.env)
    };
    let mirror = if d.reflection { env.mirror() } else { None };
    if d.reflection && mirror.is_none() {
        bail!("reflection = true, but env {} has no mirror maps", cfg.env);
    }
    let (obs_dim, act_dim) = (env.observation_size(), low.len());
    let mut replay = ReplayBuffer::new(obs_dim, act_dim, d.buffer_size);
    let mut st = TrainState {
        step: 0,
        episode: 0,
        rng: rng(cfg.seed, 3),
        param_noise: ParamNoise {
            std: d.noise.param_noise_std,
        },
        csv_rows: 0,
        library_actions: 0,
        last_eval: 0,
        best_score: None,
    };
    let csv_path = dir.join("train.csv");
    let ck = ckpt_dir(dir);
    recover_agent_folder(dir, true)?;
    // A resumed run has its own checkpoint: the source need not be there any more.
    let resuming = resume && ck.join("state.json").exists();
    if let Some(src) = cfg.init_from.as_ref().filter(|_| !resuming) {
        agent
            .load(&ckpt_dir(src).join("model.safetensors"), true)
            .with_context(|| format!("init_from {}", src.display()))?;
    }
    // A warm-started agent acts with its policy from the first step.
    let random_until = if cfg.init_from.is_some() { 0 } else { d.learning_starts };

    if resuming {
        let saved = TrainConfig::load_saved(&dir.join("config.toml"))?;
        if saved != *cfg {
            bail!(
                "{}: config differs from the run being resumed (use the saved config, or a new --out)",
                dir.join("config.toml").display()
            );
        }
        agent.load(&ck.join("model.safetensors"), true)?;
        replay = ReplayBuffer::load(&ck.join("replay.safetensors"), obs_dim, act_dim)?;
        let text = read_to_string(&ck.join("state.json"))?;
        st = serde_json::from_str(&text).with_context(|| format!("{}: invalid training state", ck.join("state.json").display()))?;
        // Drop log rows written after the checkpoint: they will be written again.
        let log = read_to_string(&csv_path)?;
        let kept: Vec<&str> = log.lines().take(1 + st.csv_rows as usize).collect();
        write_atomic(&csv_path, (kept.join("\n") + "\n").as_bytes())?;
    } else {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        write_atomic(&dir.join("config.toml"), toml::to_string_pretty(cfg)?.as_bytes())?;
        write_atomic(&csv_path, format!("{CSV_HEADER}\n").as_bytes())?;
    }
    let mut csv = std::fs::OpenOptions::new()
        .append(true)
        .open(&csv_path)
        .with_context(|| format!("opening {}", csv_path.display()))?;

    let half: Vec<f64> = low.iter().zip(&high).map(|(l, h)| 0.5 * f64::from(h - l)).collect();
    let mut noise = ActionNoise::new(act_dim);
    let bar = progress_bar(cfg.total_steps, st.step, progress);
    let t0 = Instant::now();
    let step0 = st.step;
    let mut last_ckpt = st.step;
    let mut recent: Vec<f64> = Vec::new();
    let mut losses = Losses {
        qf_loss: f32::NAN,
        actor_loss: f32::NAN,
    };

    while st.step < cfg.total_steps {
        let mut obs = env.reset(Some(episode_seed(cfg.seed, st.episode)));
        noise.reset();
        let perturbed = if ParamNoise::choose(&d.noise, &mut st.rng) {
            Some(agent.perturbed_actor(st.param_noise.std, &mut st.rng)?)
        } else {
            None
        };
        let (mut ep_ret, mut ep_shaped, mut ep_len) = (0.0f64, 0.0f64, 0u64);
        let s = loop {
            // 1. act: uniform before learning starts, then the policy plus exploration.
            let library_turn = match &explorer {
                Some(_) if st.step >= d.learning_starts => st.rng.random::<f64>() < cfg.explore.prob_at(st.step),
                _ => false,
            };
            let action: Vec<f32> = if st.step < random_until {
                low.iter().zip(&high).map(|(l, h)| st.rng.random_range(*l..=*h)).collect()
            } else if library_turn && let Some(x) = explorer.as_deref_mut() {
                st.library_actions += 1;
                x.act(&agent, &obs)?
            } else if let Some(p) = &perturbed {
                p.forward_row(&obs)?
            } else {
                let a = agent.act(&obs)?;
                let sigma = d.noise.sigma_at(st.step);
                let n = noise.sample(&d.noise, sigma, &mut st.rng);
                a.iter()
                    .zip(&n)
                    .zip(&half)
                    .map(|((a, n), h)| (f64::from(*a) + n * h) as f32)
                    .collect()
            };
            let action: Vec<f32> = action
                .iter()
                .zip(low.iter().zip(&high))
                .map(|(a, (l, h))| a.clamp(*l, *h))
                .collect();
            let action = if d.binary_actions { agent.binarize(&action) } else { action };
            // 2. step and store; only true terminations stop the bootstrap.
            let s = env.step(&action)?;
            // The agent learns from the shaped reward; the log and every evaluation report the
            // true one.
            let learned = s.reward + s.info.shaping;
            replay.push(&obs, &action, (learned * d.reward_scale) as f32, &s.observation, s.terminated);
            obs = s.observation.clone();
            ep_ret += s.reward;
            ep_shaped += learned;
            ep_len += 1;
            st.step += 1;
            // 3. learn.
            if st.step > d.learning_starts && replay.len() >= d.batch_size {
                for _ in 0..d.updates_per_step {
                    let batch = replay.sample(d.batch_size, &mut st.rng);
                    losses = agent.update(&batch, mirror.as_ref(), &mut st.rng)?;
                }
            }
            // 4. adapt the parameter-noise scale to a target distance in action space.
            if let Some(p) = &perturbed
                && st.step.is_multiple_of(d.noise.param_noise_adapt_every.max(1))
                && replay.len() >= d.batch_size
            {
                let b = replay.sample(d.batch_size, &mut st.rng);
                let x = candle_core::Tensor::from_slice(&b.obs, (b.n, obs_dim), &candle_core::Device::Cpu)?;
                let fresh;
                let probe = match d.noise.param_noise_probe {
                    ParamNoiseProbe::Fresh => {
                        fresh = agent.perturbed_actor(st.param_noise.std, &mut st.rng)?;
                        &fresh
                    }
                    ParamNoiseProbe::Episode => p,
                };
                let diff = (agent.actor.forward(&x)? - probe.forward(&x)?)?
                    .sqr()?
                    .mean_all()?
                    .to_scalar::<f32>()?;
                let scale = half.iter().sum::<f64>() / half.len() as f64;
                st.param_noise.adapt(f64::from(diff).sqrt() / scale, d.noise.param_noise_target);
            }
            if s.terminated || s.truncated || st.step >= cfg.total_steps {
                break s;
            }
        };
        st.episode += 1;
        let sps = (st.step - step0) as f64 / t0.elapsed().as_secs_f64().max(1e-9);
        writeln!(
            csv,
            "{},{},{:.6},{},{},{},{},{:.1},{},{},{:.6}",
            st.step,
            st.episode,
            ep_ret,
            ep_len,
            u8::from(s.terminated),
            u8::from(s.truncated || !s.terminated),
            s.info.distance.map(|d| format!("{d:.4}")).unwrap_or_default(),
            sps,
            losses.qf_loss,
            losses.actor_loss,
            ep_shaped
        )?;
        st.csv_rows += 1;
        recent.push(ep_ret);
        if recent.len() > 10 {
            recent.remove(0);
        }
        let mean_recent = recent.iter().sum::<f64>() / recent.len() as f64;
        bar.set_position(st.step);
        bar.set_message(format!("return {mean_recent:.1} qf_loss {:.3}", losses.qf_loss));
        if !progress_visible(progress) && progress && st.episode.is_multiple_of(20) {
            eprintln!(
                "[{}] step {} episode {} charts/episodic_return {:.2} SPS {:.0}",
                dir.display(),
                st.step,
                st.episode,
                mean_recent,
                sps
            );
        }
        if cfg.eval_every > 0 && st.step / cfg.eval_every > st.last_eval {
            st.last_eval = st.step / cfg.eval_every;
            let mut venv = build_env(cfg)?;
            let v = evaluate_policy_from(&mut venv, cfg.eval_episodes.max(1), VALIDATION_SEED_BASE, |o| agent.act(o))?;
            record_validation(dir, st.step, &v, &mut st.best_score, |best| {
                // `best/` is an agent folder: every tool takes `--run .../best`.
                agent.save(&ckpt_dir(best).join("model.safetensors"))?;
                write_atomic(&best.join("config.toml"), toml::to_string_pretty(cfg)?.as_bytes())
            })?;
        }
        if st.step - last_ckpt >= cfg.checkpoint_every || st.step >= cfg.total_steps {
            csv.flush()?;
            checkpoint(&ck, &agent, &replay, &st)?;
            last_ckpt = st.step;
        }
    }
    bar.finish_and_clear();
    let sps = (st.step - step0) as f64 / t0.elapsed().as_secs_f64().max(1e-9);
    let recent_return = if recent.is_empty() {
        f64::NAN
    } else {
        recent.iter().sum::<f64>() / recent.len() as f64
    };
    Ok(TrainSummary {
        steps: st.step,
        episodes: st.episode,
        recent_return,
        sps,
        library_actions: st.library_actions,
    })
}

fn checkpoint(ck: &Path, agent: &Agent, replay: &ReplayBuffer, st: &TrainState) -> Result<()> {
    write_folder_atomic(ck, |tmp| {
        agent.save(&tmp.join("model.safetensors"))?;
        replay.save(&tmp.join("replay.safetensors"))?;
        write_atomic(&tmp.join("state.json"), serde_json::to_string(st)?.as_bytes())
    })
}

/// Train several seeds of one config, one agent per core, each into `out/seed_{s}`.
pub fn train_many(cfg: &TrainConfig, seeds: &[u64], out: &Path, resume: bool, progress: bool) -> Result<Vec<(u64, TrainSummary)>> {
    crate::util::per_core(&seed_configs(cfg, seeds), |c| {
        train(c, &out.join(format!("seed_{}", c.seed)), resume, progress).map(|r| (c.seed, r))
    })
}

/// One config per seed (`{seed}` in `init_from` filled in).
pub fn seed_configs(cfg: &TrainConfig, seeds: &[u64]) -> Vec<TrainConfig> {
    seeds
        .iter()
        .map(|&seed| TrainConfig {
            seed,
            init_from: cfg.init_from.as_ref().map(|p| seed_path(p, seed)),
            ..cfg.clone()
        })
        .collect()
}

/// The agent step of the checkpoint in agent folder `dir`.
pub fn checkpoint_step(dir: &Path) -> Result<u64> {
    let path = ckpt_dir(dir).join("state.json");
    let st: TrainState =
        serde_json::from_str(&read_to_string(&path)?).with_context(|| format!("{}: invalid training state", path.display()))?;
    Ok(st.step)
}

/// Evaluate the trained agent in `dir` (its own env settings, action repeat included).
pub fn evaluate(dir: &Path, episodes: usize) -> Result<EvalStats> {
    evaluate_actor(dir, episodes, EvalActor::Online)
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

/// [`evaluate`] with the chosen actor.
pub fn evaluate_actor(dir: &Path, episodes: usize, actor: EvalActor) -> Result<EvalStats> {
    let (mut agent, cfg) = load_agent(dir)?;
    if actor == EvalActor::Target {
        agent.act_with_target_actor()?;
    }
    evaluate_agent(&agent, &cfg, episodes)
}

/// Evaluate the best weights validation kept (`dir/best`), on the evaluation seeds (which
/// validation never saw).
pub fn evaluate_best(dir: &Path, episodes: usize) -> Result<EvalStats> {
    evaluate_best_actor(dir, episodes, EvalActor::Online)
}

/// [`evaluate_best`] with the chosen actor.
pub fn evaluate_best_actor(dir: &Path, episodes: usize, actor: EvalActor) -> Result<EvalStats> {
    let best = dir.join("best");
    if !ckpt_dir(&best).join("model.safetensors").exists() {
        bail!("{}: no best weights (train with eval_every > 0)", dir.display());
    }
    evaluate_actor(&best, episodes, actor)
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
