//! PPO's on-policy loop, top to bottom as CleanRL's `ppo_continuous_action.py`:
//!
//! 1. **Rollout** (`rollout.rs`, with 2): `num_steps` steps of `num_envs` envs in lockstep ([`Lockstep`], SB3's
//!    same-step autoreset, each env's episodes seeded from the run's seed). Each step the actor
//!    and critic read the normalised observations; an action is drawn per env; the env's
//!    reward plus its shaping, optionally scaled by the discounted return's running spread, is
//!    stored. A time limit (truncation, not termination) bootstraps: the reward adds
//!    `gamma V(final observation)` (SB3's fix), and `done` cuts the advantage's recursion.
//! 2. **Advantages**: GAE(lambda) over the rollout, returns = advantages + values; with
//!    `mirror`, each sample's mirror image joins the batch.
//! 3. **Update**: `update_epochs` passes over shuffled minibatches: the clipped surrogate,
//!    the (optionally clipped) value loss, the entropy bonus; one Adam step over both networks
//!    after global gradient-norm clipping; the learning rate annealed linearly per update.
//! 4. **Logs**: `train.csv` a row per finished episode (true reward), `updates.csv` a row per
//!    update (CleanRL's `losses/*` scalars), both in TensorBoard.
//! 5. **Checkpoints** after updates, with exact resume: weights, Adam, the normalisations,
//!    the RNG, and for each env the seed index of its episode and the actions it has taken
//!    in it, replayed on resume (the physics is deterministic). Validation of the greedy
//!    policy and `best/` as DDPG's.

use super::agent::PpoAgent;
use super::loss::{ChunkGrads, GRAD_CHUNKS, Minibatch};
use super::state::{EnvState, RewardNorm, Run, Samples, State, mean};
use super::{CSV_HEADER, PolicyHead, PpoTrainConfig, UPDATES_HEADER};
use crate::env::vector::{Autoreset, Lockstep};
use crate::env::wrappers::ActionRepeat;
use crate::env::{Env, MirrorMap, make};
use crate::run::{EvalStats, VALIDATION_SEED_BASE, ckpt_dir, episode_seed, evaluate_policy_from, record_validation, validation_row};
use crate::util::{read_to_string, rng, write_atomic, write_folder_atomic};
use anyhow::{Context, Result, bail};
use rand::seq::SliceRandom;
use serde::Serialize;
use std::io::Write as _;
use std::path::Path;
use std::time::Instant;

/// How a training invocation ended.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct PpoSummary {
    /// Env steps done.
    pub steps: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Updates done.
    pub updates: u64,
    /// Mean return of the last 10 training episodes.
    pub recent_return: f64,
    /// Env steps per second over this invocation.
    pub sps: f64,
}

/// The env of a config, with its action repeat.
pub fn build_env(cfg: &PpoTrainConfig) -> Result<ActionRepeat> {
    Ok(ActionRepeat::new(make(&cfg.env, &cfg.runner)?, cfg.action_repeat))
}

/// Load `src`'s networks and observation normalisation into `agent`, a new run's first
/// weights (`init_from`); the source's runner must have `cfg`'s physics.
fn load_stage_source(cfg: &PpoTrainConfig, src: &Path, agent: &mut PpoAgent) -> Result<()> {
    let file = src.join("config.toml");
    let from = PpoTrainConfig::load_saved(&file).with_context(|| format!("init_from {}", src.display()))?;
    if cfg.env == "runner" {
        cfg.runner.check_same_physics(&from.runner, &file)?;
    }
    agent
        .load(&ckpt_dir(src).join("model.safetensors"), false)
        .with_context(|| format!("init_from {}", src.display()))
}

/// Train one seed per entry of `seeds`, one agent per core, each into `out/seed_{s}`.
pub fn train_many(cfg: &PpoTrainConfig, seeds: &[u64], out: &Path, resume: bool, progress: bool) -> Result<Vec<(u64, PpoSummary)>> {
    let configs: Vec<PpoTrainConfig> = seeds
        .iter()
        .map(|&seed| PpoTrainConfig {
            seed,
            init_from: cfg.init_from.as_ref().map(|p| crate::run::seed_path(p, seed)),
            ..cfg.clone()
        })
        .collect();
    crate::util::per_core(&configs, |c| {
        train(c, &out.join(format!("seed_{}", c.seed)), resume, progress).map(|r| (c.seed, r))
    })
}

/// Train (or with `resume`, continue bit for bit) one PPO agent into `dir`.
pub fn train(cfg: &PpoTrainConfig, dir: &Path, resume: bool, progress: bool) -> Result<PpoSummary> {
    train_until(cfg, dir, resume, progress, None)
}

/// [`train`], stopping after the first checkpoint at or past env step `stop_after` (as a
/// killed run would, for the resume tests).
pub fn train_until(cfg: &PpoTrainConfig, dir: &Path, resume: bool, progress: bool, stop_after: Option<u64>) -> Result<PpoSummary> {
    let (mut run, mut obs) = Run::open(cfg, dir, resume)?;
    let p = &cfg.ppo;
    let num_updates = cfg.total_steps.div_ceil((p.num_envs * p.num_steps) as u64);
    let mut last_ckpt = run.st.step;
    let bar = crate::run::progress_bar(cfg.total_steps, run.st.step, progress);
    while run.st.update < num_updates {
        // Learning-rate annealing (CleanRL: frac = 1 - (update - 1) / num_updates).
        let frac = 1.0 - run.st.update as f64 / num_updates as f64;
        if p.anneal_lr {
            run.agent.opt.cfg.lr = p.learning_rate * frac;
        }
        let clip = if p.anneal_clip { p.clip_coef * frac } else { p.clip_coef };
        let rollout = run.rollout(&mut obs)?;
        let samples = run.advantages(rollout, &obs)?;
        let losses = run.update(&samples, clip)?;
        run.st.update += 1;
        run.log_update(&losses, samples.explained_variance, &bar, progress)?;
        run.validate()?;
        if run.schedule().checkpoint_due(run.st.step, last_ckpt, run.st.update >= num_updates) {
            run.checkpoint()?;
            last_ckpt = run.st.step;
            if stop_after.is_some_and(|s| run.st.step >= s) {
                break;
            }
        }
    }
    bar.finish_and_clear();
    Ok(PpoSummary {
        steps: run.st.step,
        episodes: run.st.episode,
        updates: run.st.update,
        recent_return: if run.recent.is_empty() { f64::NAN } else { mean(&run.recent) },
        sps: run.sps(),
    })
}

/// An update's scalars, one entry per minibatch.
#[derive(Default)]
struct Losses {
    value: Vec<f64>,
    policy: Vec<f64>,
    entropy: Vec<f64>,
    old_kl: Vec<f64>,
    kl: Vec<f64>,
    clipfrac: Vec<f64>,
}

impl<'a> Run<'a> {
    /// Set up (or with `resume`, restore) a run in `dir`, and the observations its first
    /// rollout starts from.
    fn open(cfg: &'a PpoTrainConfig, dir: &'a Path, resume: bool) -> Result<(Self, Vec<f32>)> {
        cfg.validate()?;
        let p = &cfg.ppo;
        let n = p.num_envs;
        let probe = build_env(cfg)?;
        let (obs_dim, space) = (probe.observation_size(), probe.action_space());
        let mirror: Option<MirrorMap> = match (p.mirror, probe.mirror()) {
            (false, _) => None,
            (true, Some(m)) => Some(m),
            (true, None) => bail!("ppo.mirror: env {} has no mirror maps", cfg.env),
        };
        let mut agent = PpoAgent::new(obs_dim, &space, p, &mut rng(cfg.seed, 0))?;
        // A checkpoint cut by a crash is recovered first: a run that can resume has its own
        // weights and need not find its source.
        let resuming = crate::run::resumable(dir, resume)?;
        if let Some(src) = &cfg.init_from
            && !resuming
        {
            load_stage_source(cfg, src, &mut agent)?;
        }
        if mirror.is_some() && agent.head == PolicyHead::Categorical {
            bail!("ppo.mirror needs a box of actions (a categorical action has no mirror image)");
        }
        let aw = agent.head.action_width(&space);
        let threads = if p.threads == 0 { crate::util::cores_here() } else { p.threads };
        let envs: Vec<ActionRepeat> = (0..n).map(|_| build_env(cfg)).collect::<Result<_>>()?;
        let mut vec = Lockstep::new(envs, threads, Autoreset::SameStep);
        // Env i's episode k is seeded episode_seed(seed, i + k n): every episode its own seed.
        let first = episode_seed(cfg.seed, 0);
        vec.seed_episodes(|i| first.wrapping_add(i as u64), n as u64);
        let mut st = State {
            step: 0,
            update: 0,
            episode: 0,
            rng: rng(cfg.seed, 3),
            csv_rows: 0,
            update_rows: 0,
            last_eval: 0,
            best_score: None,
            envs: vec![EnvState::default(); n],
            reward_norm: p.norm_reward.then(|| RewardNorm {
                mean: 0.0,
                var: 1.0,
                count: 1e-4,
                returns: vec![0.0; n],
            }),
            next_done: vec![false; n],
        };
        let log = start_logs(cfg, dir, resuming, &mut agent, &mut st)?;
        let events = crate::run::resume::event_log(dir, cfg.tensorboard, &log, st.step)?;
        let append = |p: &Path| {
            std::fs::OpenOptions::new()
                .append(true)
                .open(p)
                .with_context(|| format!("opening {}", p.display()))
        };
        let (csv, upd) = (append(&dir.join("train.csv"))?, append(&dir.join("updates.csv"))?);
        // Where each env is: a fresh start, or replayed to the checkpoint.
        let episodes: Vec<u64> = st.envs.iter().map(|e| e.episode).collect();
        let actions: Vec<Vec<Vec<f32>>> = st.envs.iter().map(|e| e.actions.clone()).collect();
        let obs = vec.start(&episodes, &actions)?;
        if !resuming && let Some(nrm) = &mut agent.obs_norm {
            nrm.update(&obs);
        }
        let step0 = st.step;
        let run = Run {
            cfg,
            dir,
            agent,
            vec,
            st,
            space,
            mirror,
            obs_dim,
            aw,
            threads,
            csv,
            upd,
            events,
            recent: Vec::new(),
            t0: Instant::now(),
            step0,
        };
        Ok((run, obs))
    }

    /// Env steps per second over this invocation.
    fn sps(&self) -> f64 {
        (self.st.step - self.step0) as f64 / self.t0.elapsed().as_secs_f64().max(1e-9)
    }

    /// Step 3: `update_epochs` passes over shuffled minibatches (fewer past `target_kl`).
    fn update(&mut self, s: &Samples, clip: f64) -> Result<Losses> {
        let p = &self.cfg.ppo;
        let minibatch = p.num_envs * p.num_steps / p.num_minibatches;
        let mb = if self.mirror.is_some() { 2 * minibatch } else { minibatch };
        let mut losses = Losses::default();
        let mut order: Vec<usize> = (0..s.adv.len()).collect();
        for _ in 0..p.update_epochs {
            order.shuffle(&mut self.st.rng);
            let mut epoch_kl = Vec::new();
            for chunk in order.chunks(mb) {
                let mut total = self.minibatch_gradients(s, chunk, clip)?;
                if !(total.v_loss.is_finite() && total.pg_loss.is_finite() && total.entropy.is_finite()) {
                    bail!(
                        "{}: update {}: the loss is not finite (approx_kl {:.3e}): the policy diverged \
                         (a lower ppo.learning_rate, a ppo.target_kl or another ppo.head may hold it); \
                         the last checkpoint and best/ are kept",
                        self.dir.display(),
                        self.st.update + 1,
                        total.kl
                    );
                }
                self.agent.apply_gradients(&mut total.grads, p.max_grad_norm)?;
                losses.value.push(total.v_loss);
                losses.policy.push(total.pg_loss);
                losses.entropy.push(total.entropy);
                losses.old_kl.push(total.old_kl);
                losses.kl.push(total.kl);
                epoch_kl.push(total.kl);
                losses.clipfrac.push(total.clipfrac);
            }
            if p.target_kl.is_some_and(|t| mean(&epoch_kl) > t) {
                break;
            }
        }
        Ok(losses)
    }

    /// One minibatch's gradients: advantages normalised over the whole minibatch, then its
    /// halves' gradients (on two threads when there are) summed: the same bits on any thread
    /// count.
    fn minibatch_gradients(&self, s: &Samples, chunk: &[usize], clip: f64) -> Result<ChunkGrads> {
        let p = &self.cfg.ppo;
        let mut mb_adv: Vec<f32> = chunk.iter().map(|&i| s.adv[i]).collect();
        if p.norm_adv && mb_adv.len() > 1 {
            let k = mb_adv.len() as f64;
            let m = mb_adv.iter().map(|&x| f64::from(x)).sum::<f64>() / k;
            let sd = (mb_adv.iter().map(|&x| (f64::from(x) - m).powi(2)).sum::<f64>() / (k - 1.0)).sqrt();
            mb_adv.iter_mut().for_each(|x| *x = ((f64::from(*x) - m) / (sd + 1e-8)) as f32);
        }
        let half = chunk.len().div_ceil(GRAD_CHUNKS);
        let parts: Vec<(&[usize], &[f32])> = chunk.chunks(half).zip(mb_adv.chunks(half)).collect();
        let batch = Minibatch {
            obs: &s.obs,
            act: &s.act,
            logp: &s.logp,
            val: &s.val,
            ret: &s.ret,
            obs_dim: self.obs_dim,
            aw: self.aw,
            total: chunk.len(),
            clip,
        };
        let agent = &self.agent;
        let run = |(idx, adv_part): &(&[usize], &[f32])| batch.gradients(agent, p, idx, adv_part);
        let results: Vec<Result<ChunkGrads>> = if self.threads > 1 && parts.len() > 1 {
            std::thread::scope(|sc| {
                let handles: Vec<_> = parts[1..].iter().map(|part| sc.spawn(move || run(part))).collect();
                let mut out = vec![run(&parts[0])];
                out.extend(
                    handles
                        .into_iter()
                        .map(|h| h.join().unwrap_or_else(|_| Err(anyhow::anyhow!("a gradient thread panicked")))),
                );
                out
            })
        } else {
            parts.iter().map(run).collect()
        };
        let mut results = results.into_iter().collect::<Result<Vec<_>>>()?.into_iter();
        let mut total = results.next().expect("a minibatch has a part");
        for r in results {
            total.add(r)?;
        }
        Ok(total)
    }

    /// Step 4: the update's scalars: an `updates.csv` row, TensorBoard, the progress line.
    fn log_update(&mut self, l: &Losses, explained_variance: f64, bar: &indicatif::ProgressBar, progress: bool) -> Result<()> {
        let sps = self.sps();
        let st = &mut self.st;
        let row = format!(
            "{},{},{:.6e},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6}",
            st.step,
            st.update,
            self.agent.opt.cfg.lr,
            mean(&l.value),
            mean(&l.policy),
            mean(&l.entropy),
            mean(&l.old_kl),
            mean(&l.kl),
            mean(&l.clipfrac),
            explained_variance
        );
        writeln!(self.upd, "{row}")?;
        self.events.update_row(UPDATES_HEADER, &row)?;
        st.update_rows += 1;
        let recent_mean = mean(&self.recent);
        bar.set_position(st.step);
        bar.set_message(format!("return {recent_mean:.1}"));
        if !crate::run::progress_visible(progress) && progress && st.update.is_multiple_of(10) {
            eprintln!(
                "[{}] step {} update {} charts/episodic_return {recent_mean:.2} losses/approx_kl {:.4} SPS {:.0}",
                self.dir.display(),
                st.step,
                st.update,
                mean(&l.kl),
                sps
            );
        }
        Ok(())
    }

    /// When this run validates and checkpoints, in env steps.
    fn schedule(&self) -> crate::run::Schedule {
        crate::run::Schedule {
            eval_every: self.cfg.eval_every,
            checkpoint_every: self.cfg.checkpoint_every,
        }
    }

    /// Step 5: validation of the greedy policy every `eval_every` env steps, keeping the best
    /// in `best/`.
    fn validate(&mut self) -> Result<()> {
        let (cfg, dir) = (self.cfg, self.dir);
        if !self.schedule().validation_due(self.st.step, &mut self.st.last_eval) {
            return Ok(());
        }
        let agent = &self.agent;
        let validate = |noise: Option<f64>, episodes: usize| -> Result<EvalStats> {
            let mut c = cfg.clone();
            if let Some(x) = noise {
                c.runner.reset_noise_scale = x;
            }
            let mut env = build_env(&c)?;
            evaluate_policy_from(&mut env, episodes.max(1), VALIDATION_SEED_BASE, |o| agent.act(o))
        };
        let v = validate(cfg.eval_reset_noise_scale, cfg.eval_episodes)?;
        let u = (cfg.eval_unperturbed_episodes > 0)
            .then(|| validate(None, cfg.eval_unperturbed_episodes))
            .transpose()?;
        record_validation(dir, self.st.step, &v, u.as_ref(), &mut self.st.best_score, |best| {
            agent.save(&ckpt_dir(best).join("model.safetensors"))?;
            write_atomic(&best.join("config.toml"), toml::to_string_pretty(cfg)?.as_bytes())
        })?;
        let (h, r) = validation_row(self.st.step, &v, u.as_ref());
        self.events.eval_row(h, &r)
    }

    /// The checkpoint: logs flushed, then weights and the training state in one atomic folder.
    fn checkpoint(&mut self) -> Result<()> {
        self.csv.flush()?;
        self.upd.flush()?;
        let state = serde_json::to_string(&self.st)?;
        let agent = &self.agent;
        write_folder_atomic(&ckpt_dir(self.dir), |tmp| {
            agent.save(&tmp.join("model.safetensors"))?;
            write_atomic(&tmp.join("state.json"), state.as_bytes())
        })
    }
}

/// A run folder's config and logs: on resume, the saved config checked against `cfg`
/// ([`crate::run::resume::FREE_FIELDS`] may differ), the checkpoint's weights and state
/// restored and the logs cut back to it; else fresh files. The `train.csv` text kept.
fn start_logs(cfg: &PpoTrainConfig, dir: &Path, resuming: bool, agent: &mut PpoAgent, st: &mut State) -> Result<String> {
    let (csv_path, upd_path, ck) = (dir.join("train.csv"), dir.join("updates.csv"), ckpt_dir(dir));
    if !resuming {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        write_atomic(&dir.join("config.toml"), toml::to_string_pretty(cfg)?.as_bytes())?;
        write_atomic(&upd_path, format!("{UPDATES_HEADER}\n").as_bytes())?;
        let fresh = format!("{CSV_HEADER}\n");
        write_atomic(&csv_path, fresh.as_bytes())?;
        return Ok(fresh);
    }
    let saved = PpoTrainConfig::load_saved(&dir.join("config.toml"))?;
    crate::run::resume::check_config(dir, &saved, cfg)?;
    agent.load(&ck.join("model.safetensors"), true)?;
    let text = read_to_string(&ck.join("state.json"))?;
    *st = serde_json::from_str(&text).with_context(|| format!("{}: invalid training state", ck.join("state.json").display()))?;
    crate::run::ensure_total_covers_checkpoint(dir, cfg.total_steps, st.step)?;
    crate::run::resume::trim_log(&upd_path, st.update_rows)?;
    let log = crate::run::resume::trim_log(&csv_path, st.csv_rows)?;
    Ok(log)
}
