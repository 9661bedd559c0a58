//! The DDPG training loop, CleanRL-style: one function, top to bottom.

use super::TrainConfig;
use super::agent::{Agent, Losses};
use super::noise::{ActionNoise, ParamNoise, ParamNoiseProbe};
use super::replay::ReplayBuffer;
use crate::env::wrappers::ActionRepeat;
use crate::env::{ActionSpace, Env, make};
use crate::util::{Rng, read_to_string, recover_folder, rng, write_atomic, write_folder_atomic};
use anyhow::{Context, Result, bail};
use rand::Rng as _;
use serde::{Deserialize, Serialize};
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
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

/// Seed of the env for a given training episode (so a resumed run meets the same episodes).
pub(crate) fn episode_seed(seed: u64, episode: u64) -> u64 {
    seed.wrapping_mul(1_000_003).wrapping_add(episode)
}

/// The env of a training config, with its action repeat.
pub fn build_env(cfg: &TrainConfig) -> Result<ActionRepeat> {
    Ok(ActionRepeat::new(make(&cfg.env, &cfg.runner)?, cfg.ddpg.action_repeat))
}

pub(crate) fn ckpt_dir(dir: &Path) -> PathBuf {
    dir.join("checkpoint")
}

/// Finish any folder write a crash interrupted in an agent folder (its checkpoint and, with
/// `best`, its `best/`), so every reader sees whole folders ([`crate::util::recover_folder`]).
pub(crate) fn recover_agent_folder(dir: &Path, best: bool) -> Result<()> {
    recover_folder(&ckpt_dir(dir))?;
    if best {
        recover_folder(&dir.join("best"))?;
    }
    Ok(())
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

/// Train one agent into `dir`. With `resume`, continue bit-for-bit from its last checkpoint.
pub fn train(cfg: &TrainConfig, dir: &Path, resume: bool, progress: bool) -> Result<TrainSummary> {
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
    // Scenario A: the library's patterns, valued by this agent's own critic.
    let mut explore_q = match &cfg.explore.library {
        Some(path) => {
            let lib = crate::harvest::PatternLibrary::load(path)?;
            let set = crate::dqn::library_actions(&lib, act_dim, cfg.explore.top, cfg.explore.expansion)
                .with_context(|| format!("explore.library {}", path.display()))?;
            Some((
                crate::dqn::LibraryQ::new(&agent.critic, obs_dim, &set.critic_inputs)?,
                set.critic_inputs,
            ))
        }
        None => None,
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
            let library_turn = match &mut explore_q {
                Some(_) if st.step >= d.learning_starts => st.rng.random::<f64>() < cfg.explore.prob_at(st.step),
                _ => false,
            };
            let action: Vec<f32> = if st.step < random_until {
                low.iter().zip(&high).map(|(l, h)| st.rng.random_range(*l..=*h)).collect()
            } else if library_turn && let Some((lq, pats)) = &mut explore_q {
                // The critic changed since the last library turn: refresh its action half.
                lq.refresh(&agent.critic)?;
                st.library_actions += 1;
                pats[lq.best(&agent.critic, &obs)?.0].clone()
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

/// Log one validation to `dir/validation.csv` (`step,mean_return,mean_distance,falls,episodes`)
/// and, when it beats the best score so far (mean distance where the env reports one, else mean
/// return), update `best`, save the weights with `save(dir/best)` and then `best/score.json`.
pub(crate) fn record_validation(
    dir: &Path,
    step: u64,
    v: &EvalStats,
    best: &mut Option<f64>,
    save: impl FnOnce(&Path) -> Result<()>,
) -> Result<()> {
    let path = dir.join("validation.csv");
    let mut text = if path.exists() {
        read_to_string(&path)?
    } else {
        "step,mean_return,mean_distance,falls,episodes\n".to_string()
    };
    // A resumed run validates again at the steps after its checkpoint: keep one row per step.
    let keep: Vec<&str> = text
        .lines()
        .filter(|l| l.split(',').next().and_then(|s| s.parse::<u64>().ok()).is_none_or(|s| s < step))
        .collect();
    text = keep.join("\n") + "\n";
    text += &format!(
        "{step},{:.6},{},{},{}\n",
        v.mean_return,
        v.mean_distance.map(|d| format!("{d:.4}")).unwrap_or_default(),
        v.falls,
        v.episodes
    );
    write_atomic(&path, text.as_bytes())?;
    let score = v.mean_distance.unwrap_or(v.mean_return);
    if best.is_some_and(|b| score <= b) {
        return Ok(());
    }
    *best = Some(score);
    write_folder_atomic(&dir.join("best"), |tmp| {
        save(tmp)?;
        write_atomic(
            &tmp.join("score.json"),
            serde_json::json!({"step": step, "score": score, "episodes": v.episodes})
                .to_string()
                .as_bytes(),
        )
    })
}

fn checkpoint(ck: &Path, agent: &Agent, replay: &ReplayBuffer, st: &TrainState) -> Result<()> {
    write_folder_atomic(ck, |tmp| {
        agent.save(&tmp.join("model.safetensors"))?;
        replay.save(&tmp.join("replay.safetensors"))?;
        write_atomic(&tmp.join("state.json"), serde_json::to_string(st)?.as_bytes())
    })
}

pub(crate) fn progress_visible(progress: bool) -> bool {
    progress && std::io::stderr().is_terminal()
}

pub(crate) fn progress_bar(total: u64, pos: u64, progress: bool) -> indicatif::ProgressBar {
    if !progress_visible(progress) {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} steps {per_sec} {msg}").expect("template"));
    bar.set_position(pos);
    bar
}

/// Train several seeds of one config, one agent per core, each into `out/seed_{s}`.
pub fn train_many(cfg: &TrainConfig, seeds: &[u64], out: &Path, resume: bool, progress: bool) -> Result<Vec<(u64, TrainSummary)>> {
    crate::util::per_core(seeds, |&seed| {
        let c = TrainConfig {
            seed,
            init_from: cfg.init_from.as_ref().map(|p| seed_path(p, seed)),
            ..cfg.clone()
        };
        train(&c, &out.join(format!("seed_{seed}")), resume, progress).map(|r| (seed, r))
    })
}

/// `path` with every `{seed}` replaced by `seed` (one source agent per seed).
pub fn seed_path(path: &Path, seed: u64) -> PathBuf {
    PathBuf::from(path.display().to_string().replace("{seed}", &seed.to_string()))
}

/// Evaluation of a deterministic policy on fresh seeds.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct EvalStats {
    /// Episodes run.
    pub episodes: usize,
    /// Mean return.
    pub mean_return: f64,
    /// Standard deviation of the return.
    pub std_return: f64,
    /// Best return.
    pub max_return: f64,
    /// Mean distance (locomotion envs).
    pub mean_distance: Option<f64>,
    /// Best distance.
    pub max_distance: Option<f64>,
    /// Episodes ended by a fall before the time limit.
    pub falls: usize,
    /// Env steps per second during evaluation.
    pub steps_per_s: f64,
    /// Fraction of the policy's action entries within 0.05 of their bounds (DDPG actors; the
    /// paper's observation that trained outputs become 0 or 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub saturation: Option<f64>,
}

/// Fresh evaluation seeds, disjoint from training episode seeds.
pub const EVAL_SEED_BASE: u64 = 1 << 40;

/// Validation seeds (model selection during training), disjoint from training, evaluation
/// and harvest seeds.
pub const VALIDATION_SEED_BASE: u64 = 1 << 39;

/// Run `episodes` deterministic episodes of `policy` on `env` (evaluation seeds).
pub fn evaluate_policy(env: &mut dyn Env, episodes: usize, policy: impl FnMut(&[f32]) -> Result<Vec<f32>>) -> Result<EvalStats> {
    evaluate_policy_from(env, episodes, EVAL_SEED_BASE, policy)
}

/// [`evaluate_policy`] on seeds `seed_base + episode`.
pub fn evaluate_policy_from(
    env: &mut dyn Env,
    episodes: usize,
    seed_base: u64,
    mut policy: impl FnMut(&[f32]) -> Result<Vec<f32>>,
) -> Result<EvalStats> {
    if episodes == 0 {
        bail!("evaluation needs at least one episode");
    }
    let (mut rets, mut dists, mut falls, mut steps) = (Vec::new(), Vec::new(), 0, 0u64);
    let t0 = Instant::now();
    for e in 0..episodes {
        let mut obs = env.reset(Some(seed_base + e as u64));
        let mut ret = 0.0;
        loop {
            let a = policy(&obs)?;
            let s = env.step(&a)?;
            ret += s.reward;
            steps += 1;
            obs = s.observation;
            if s.terminated || s.truncated {
                falls += usize::from(s.info.fell);
                if let Some(d) = s.info.distance {
                    dists.push(d);
                }
                break;
            }
        }
        rets.push(ret);
    }
    let n = rets.len() as f64;
    let mean = rets.iter().sum::<f64>() / n;
    let std = (rets.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
    let (md, xd) = if dists.is_empty() {
        (None, None)
    } else {
        (
            Some(dists.iter().sum::<f64>() / dists.len() as f64),
            Some(dists.iter().cloned().fold(f64::MIN, f64::max)),
        )
    };
    Ok(EvalStats {
        episodes,
        mean_return: mean,
        std_return: std,
        max_return: rets.iter().cloned().fold(f64::MIN, f64::max),
        mean_distance: md,
        max_distance: xd,
        falls,
        steps_per_s: steps as f64 / t0.elapsed().as_secs_f64().max(1e-9),
        saturation: None,
    })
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

/// Agent folders under a run: the folder itself if it holds `config.toml`, else its children.
pub fn agent_dirs(run: &Path) -> Result<Vec<PathBuf>> {
    if run.join("config.toml").exists() {
        return Ok(vec![run.to_path_buf()]);
    }
    if !run.is_dir() {
        bail!("{}: no such run folder", run.display());
    }
    let mut v: Vec<PathBuf> = std::fs::read_dir(run)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("config.toml").exists())
        .collect();
    v.sort();
    if v.is_empty() {
        bail!("{}: holds no agent (no config.toml in it or its subfolders)", run.display());
    }
    Ok(v)
}

/// Where [`explore`] continues an agent from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExploreStart {
    /// Its last checkpoint: weights, replay, optimizer and counters (the log continues).
    Checkpoint,
    /// Its validation-kept weights (`best/`): a new run from step 0 with a fresh replay
    /// (`init_from`), exploring with the final noise of its schedule.
    Best,
}

/// Critic-guided exploration (scenario A): continue every trained agent under `run` for
/// `steps` more agent steps into `out/<agent folder name>`, exploring with `explore` (without a
/// library this is plain continued DDPG, the baseline). From a checkpoint, the agents are
/// copied first (config, log, checkpoint; `state.json` last), so `run` is left untouched;
/// re-running resumes.
pub fn explore(
    run: &Path,
    out: &Path,
    steps: u64,
    explore: &super::ExploreConfig,
    start: ExploreStart,
    overrides: &[String],
    progress: bool,
) -> Result<Vec<(PathBuf, TrainSummary)>> {
    let mut jobs = Vec::new();
    for src in agent_dirs(run)? {
        let name = src.file_name().map(|n| n.to_os_string()).unwrap_or_else(|| "agent".into());
        let dst = out.join(name);
        if start == ExploreStart::Best {
            let best = src.join("best");
            if !ckpt_dir(&best).join("model.safetensors").exists() {
                bail!("{}: no best weights to continue from (train with eval_every > 0)", src.display());
            }
            if !dst.join("config.toml").exists() {
                let mut cfg = TrainConfig::load_saved(&best.join("config.toml"))?;
                cfg.init_from = Some(best.clone());
                cfg.total_steps = steps;
                cfg.ddpg.noise.sigma = cfg.ddpg.noise.sigma_final;
                cfg.explore = super::ExploreConfig {
                    from_step: 0,
                    ..explore.clone()
                };
                let cfg = cfg.with_overrides(overrides)?;
                std::fs::create_dir_all(&dst).with_context(|| format!("creating {}", dst.display()))?;
                write_atomic(&dst.join("config.toml"), toml::to_string_pretty(&cfg)?.as_bytes())?;
            }
            jobs.push(dst);
            continue;
        }
        let dst_state = ckpt_dir(&dst).join("state.json");
        if !dst_state.exists() {
            let src_state = ckpt_dir(&src).join("state.json");
            if !src_state.exists() {
                bail!("{}: no checkpoint to continue from", src.display());
            }
            std::fs::create_dir_all(ckpt_dir(&dst)).with_context(|| format!("creating {}", dst.display()))?;
            for f in ["train.csv", "checkpoint/model.safetensors", "checkpoint/replay.safetensors"] {
                let bytes = std::fs::read(src.join(f)).with_context(|| format!("reading {}", src.join(f).display()))?;
                write_atomic(&dst.join(f), &bytes)?;
            }
            let st: TrainState = serde_json::from_str(&read_to_string(&src_state)?)
                .with_context(|| format!("{}: invalid training state", src_state.display()))?;
            let mut cfg = TrainConfig::load_saved(&src.join("config.toml"))?;
            cfg.explore = super::ExploreConfig {
                from_step: st.step,
                ..explore.clone()
            };
            cfg.total_steps = st.step + steps;
            let cfg = cfg.with_overrides(overrides)?;
            write_atomic(&dst.join("config.toml"), toml::to_string_pretty(&cfg)?.as_bytes())?;
            write_atomic(&dst_state, &std::fs::read(&src_state)?)?;
        }
        jobs.push(dst);
    }
    crate::util::per_core(&jobs, |dir| {
        let cfg = TrainConfig::load_saved(&dir.join("config.toml"))?;
        // A run from `best/` has no state before its first checkpoint: `train` starts it anew.
        let resume = ckpt_dir(dir).join("state.json").exists();
        train(&cfg, dir, resume, progress).map(|r| (dir.clone(), r))
    })
}
