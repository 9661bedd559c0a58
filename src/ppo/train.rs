//! PPO's on-policy loop, top to bottom as CleanRL's `ppo_continuous_action.py`:
//!
//! 1. **Rollout**: `num_steps` steps of `num_envs` envs in lockstep ([`Lockstep`], SB3's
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
use super::{CSV_HEADER, PolicyHead, PpoTrainConfig, UPDATES_HEADER};
use crate::env::vector::{Autoreset, Lockstep};
use crate::env::wrappers::ActionRepeat;
use crate::env::{ActionSpace, Env, MirrorMap, make};
use crate::run::tensorboard::EventLog;
use crate::run::{EvalStats, VALIDATION_SEED_BASE, ckpt_dir, episode_seed, evaluate_policy_from, record_validation, validation_row};
use crate::util::{Rng, read_to_string, rng, write_atomic, write_folder_atomic};
use anyhow::{Context, Result, bail};
use candle_core::{Device, Tensor};
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};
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

/// Reward scaling by the running spread of each env's discounted return (CleanRL's
/// `NormalizeReward`).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct RewardNorm {
    mean: f64,
    var: f64,
    count: f64,
    returns: Vec<f64>,
}

impl RewardNorm {
    fn scale(&mut self, rewards: &[f64], dones: &[bool], gamma: f64, clip: f64) -> Vec<f64> {
        for (r, &x) in self.returns.iter_mut().zip(rewards) {
            *r = *r * gamma + x;
        }
        let n = rewards.len() as f64;
        let m = self.returns.iter().sum::<f64>() / n;
        let v = self.returns.iter().map(|r| (r - m).powi(2)).sum::<f64>() / n;
        let delta = m - self.mean;
        let total = self.count + n;
        self.mean += delta * n / total;
        self.var = (self.var * self.count + v * n + delta * delta * self.count * n / total) / total;
        self.count = total;
        let out = rewards.iter().map(|r| (r / (self.var + 1e-8).sqrt()).clamp(-clip, clip)).collect();
        for (r, &d) in self.returns.iter_mut().zip(dones) {
            if d {
                *r = 0.0;
            }
        }
        out
    }
}

/// One env's place: its episode's seed index, the actions it has taken in it (replayed on
/// resume), and the episode's return and length so far.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct EnvState {
    episode: u64,
    actions: Vec<Vec<f32>>,
    ret: f64,
    len: u64,
}

/// Everything besides weights that a bit-for-bit resume needs (`checkpoint/state.json`).
#[derive(Serialize, Deserialize)]
struct State {
    step: u64,
    update: u64,
    episode: u64,
    rng: Rng,
    csv_rows: u64,
    update_rows: u64,
    last_eval: u64,
    best_score: Option<f64>,
    envs: Vec<EnvState>,
    reward_norm: Option<RewardNorm>,
    /// The observations the next step reads were already folded into the normalisation.
    next_done: Vec<bool>,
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

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Train (or with `resume`, continue bit for bit) one PPO agent into `dir`.
pub fn train(cfg: &PpoTrainConfig, dir: &Path, resume: bool, progress: bool) -> Result<PpoSummary> {
    train_until(cfg, dir, resume, progress, None)
}

/// [`train`], stopping after the first checkpoint at or past env step `stop_after` (as a
/// killed run would, for the resume tests).
pub fn train_until(cfg: &PpoTrainConfig, dir: &Path, resume: bool, progress: bool, stop_after: Option<u64>) -> Result<PpoSummary> {
    cfg.validate()?;
    let p = &cfg.ppo;
    let (n, t_len) = (p.num_envs, p.num_steps);
    let probe = build_env(cfg)?;
    let (obs_dim, space) = (probe.observation_size(), probe.action_space());
    let mirror: Option<MirrorMap> = match (p.mirror, probe.mirror()) {
        (false, _) => None,
        (true, Some(m)) => Some(m),
        (true, None) => bail!("ppo.mirror: env {} has no mirror maps", cfg.env),
    };
    let mut agent = PpoAgent::new(obs_dim, &space, p, &mut rng(cfg.seed, 0))?;
    // A resumed run has its own checkpoint: the source need not be there any more.
    if let Some(src) = &cfg.init_from
        && !(resume && ckpt_dir(dir).join("state.json").exists())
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

    let (csv_path, upd_path, ck) = (dir.join("train.csv"), dir.join("updates.csv"), ckpt_dir(dir));
    let num_updates = cfg.total_steps.div_ceil((n * t_len) as u64);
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
    crate::run::recover_agent_folder(dir, true)?;
    let resuming = resume && ck.join("state.json").exists();
    let keep = |path: &Path, rows: u64| -> Result<String> {
        let text = read_to_string(path)?;
        Ok(text.lines().take(1 + rows as usize).collect::<Vec<_>>().join("\n") + "\n")
    };
    let log = if resuming {
        let saved = PpoTrainConfig::load_saved(&dir.join("config.toml"))?;
        // Logging, threads and the length of the run may change on resume.
        let free = |c: &PpoTrainConfig| PpoTrainConfig {
            tensorboard: true,
            total_steps: 0,
            ppo: super::PpoConfig {
                threads: 0,
                ..c.ppo.clone()
            },
            ..c.clone()
        };
        if free(&saved) != free(cfg) {
            bail!(
                "{}: config differs from the run being resumed (use the saved config, or a new --out)",
                dir.join("config.toml").display()
            );
        }
        write_atomic(&dir.join("config.toml"), toml::to_string_pretty(cfg)?.as_bytes())?;
        agent.load(&ck.join("model.safetensors"), true)?;
        let text = read_to_string(&ck.join("state.json"))?;
        st = serde_json::from_str(&text).with_context(|| format!("{}: invalid training state", ck.join("state.json").display()))?;
        crate::run::ensure_total_covers_checkpoint(dir, cfg.total_steps, st.step)?;
        // Rows written after the checkpoint will be written again.
        let log = keep(&csv_path, st.csv_rows)?;
        write_atomic(&csv_path, log.as_bytes())?;
        write_atomic(&upd_path, keep(&upd_path, st.update_rows)?.as_bytes())?;
        log
    } else {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        write_atomic(&dir.join("config.toml"), toml::to_string_pretty(cfg)?.as_bytes())?;
        write_atomic(&upd_path, format!("{UPDATES_HEADER}\n").as_bytes())?;
        let fresh = format!("{CSV_HEADER}\n");
        write_atomic(&csv_path, fresh.as_bytes())?;
        fresh
    };
    let mut events = if cfg.tensorboard {
        EventLog::create(dir, &log, st.step)?
    } else {
        let stale = dir.join(crate::run::tensorboard::EVENT_FILE);
        if stale.exists() {
            std::fs::remove_file(&stale).with_context(|| format!("removing {}", stale.display()))?;
        }
        EventLog::off()
    };
    let open = |p: &Path| {
        std::fs::OpenOptions::new()
            .append(true)
            .open(p)
            .with_context(|| format!("opening {}", p.display()))
    };
    let (mut csv, mut upd) = (open(&csv_path)?, open(&upd_path)?);

    // Where each env is: a fresh start, or replayed to the checkpoint.
    let episodes: Vec<u64> = st.envs.iter().map(|e| e.episode).collect();
    let actions: Vec<Vec<Vec<f32>>> = st.envs.iter().map(|e| e.actions.clone()).collect();
    let mut obs = vec.start(&episodes, &actions)?;
    if !resuming && let Some(nrm) = &mut agent.obs_norm {
        nrm.update(&obs);
    }

    let validation_env = |noise: Option<f64>| -> Result<ActionRepeat> {
        let mut c = cfg.clone();
        if let Some(x) = noise {
            c.runner.reset_noise_scale = x;
        }
        build_env(&c)
    };
    let (b, gamma, lam) = (n * t_len, p.gamma, p.gae_lambda);
    let minibatch = b / p.num_minibatches;
    let t0 = Instant::now();
    let step0 = st.step;
    let mut last_ckpt = st.step;
    let mut recent: Vec<f64> = Vec::new();
    let bar = crate::run::progress_bar(cfg.total_steps, st.step, progress);
    while st.update < num_updates {
        // Learning-rate annealing (CleanRL: frac = 1 - (update - 1) / num_updates).
        let frac = 1.0 - st.update as f64 / num_updates as f64;
        if p.anneal_lr {
            agent.opt.cfg.lr = p.learning_rate * frac;
        }
        let clip = if p.anneal_clip { p.clip_coef * frac } else { p.clip_coef };
        // 1. Rollout.
        let (mut obs_buf, mut raw_buf) = (Vec::with_capacity(b * obs_dim), Vec::with_capacity(b * obs_dim));
        let mut act_buf = Vec::with_capacity(b * aw);
        let (mut logp_buf, mut val_buf) = (Vec::with_capacity(b), Vec::with_capacity(b));
        let (mut rew_buf, mut done_buf) = (Vec::with_capacity(b), Vec::with_capacity(b));
        let log_std = agent.log_std()?;
        for _ in 0..t_len {
            let x = agent.normalise(&obs);
            let (out, values) = agent.outputs_values(&x, n)?;
            let outs = out.len() / n;
            let acts: Vec<Vec<f32>> = (0..n)
                .map(|i| agent.head.sample(&out[i * outs..(i + 1) * outs], &log_std, &mut st.rng))
                .collect();
            let flat_acts: Vec<f32> = acts.iter().flatten().copied().collect();
            let (lp, _) = agent.head.log_prob_entropy(
                &Tensor::from_slice(&out, (n, outs), &Device::Cpu)?,
                &Tensor::from_slice(&flat_acts, (n, aw), &Device::Cpu)?,
                agent_log_std(&agent)?.as_ref(),
            )?;
            let env_acts: Vec<f32> = acts.iter().flat_map(|a| agent.head.env_action(a, &space)).collect();
            let (next, outcomes) = vec.step(&env_acts)?;
            obs_buf.extend_from_slice(&x);
            raw_buf.extend_from_slice(&obs);
            act_buf.extend_from_slice(&flat_acts);
            logp_buf.extend(lp.to_vec1::<f32>()?);
            val_buf.extend_from_slice(&values);
            done_buf.extend(st.next_done.iter().map(|&d| f32::from(d)));
            // Rewards: the true reward plus shaping, scaled, then a truncation's bootstrap.
            let raw: Vec<f64> = outcomes.iter().map(|o| o.reward + o.shaping).collect();
            let dones: Vec<bool> = outcomes.iter().map(|o| o.terminated || o.truncated).collect();
            let mut rewards = match &mut st.reward_norm {
                Some(rn) => rn.scale(&raw, &dones, gamma, p.clip_reward),
                None => raw,
            };
            for (i, o) in outcomes.iter().enumerate() {
                if o.truncated
                    && !o.terminated
                    && let Some(f) = &o.final_obs
                {
                    let v = agent.values(&agent.normalise(f), 1)?[0];
                    rewards[i] += gamma * f64::from(v);
                }
            }
            rew_buf.extend(rewards.iter().map(|&r| r as f32));
            st.step += n as u64;
            for (i, o) in outcomes.iter().enumerate() {
                let e = &mut st.envs[i];
                e.ret += o.reward;
                e.len += 1;
                if dones[i] {
                    st.episode += 1;
                    let sps = (st.step - step0) as f64 / t0.elapsed().as_secs_f64().max(1e-9);
                    let distance = if cfg.env == "runner" {
                        format!("{:.4}", o.distance)
                    } else {
                        String::new()
                    };
                    let row = format!(
                        "{},{},{:.6},{},{},{},{distance},{sps:.1}",
                        st.step,
                        st.episode,
                        e.ret,
                        e.len,
                        u8::from(o.terminated),
                        u8::from(!o.terminated)
                    );
                    writeln!(csv, "{row}")?;
                    events.train_row(CSV_HEADER, &row)?;
                    st.csv_rows += 1;
                    recent.push(e.ret);
                    if recent.len() > 10 {
                        recent.remove(0);
                    }
                    *e = EnvState {
                        episode: e.episode + 1,
                        ..EnvState::default()
                    };
                } else {
                    e.actions
                        .push(env_acts[i * space_width(&space)..(i + 1) * space_width(&space)].to_vec());
                }
            }
            st.next_done = dones;
            obs = next;
            if let Some(nrm) = &mut agent.obs_norm {
                nrm.update(&obs);
            }
        }
        // 2. Advantages (GAE), bootstrapped from the value of the observations the next
        // rollout starts from.
        let next_values = agent.values(&agent.normalise(&obs), n)?;
        let mut adv = vec![0.0f32; b];
        let mut last = vec![0.0f32; n];
        for t in (0..t_len).rev() {
            for i in 0..n {
                let k = t * n + i;
                let (next_nonterminal, next_value) = if t == t_len - 1 {
                    (1.0 - f32::from(st.next_done[i]), next_values[i])
                } else {
                    (1.0 - done_buf[k + n], val_buf[k + n])
                };
                let delta = rew_buf[k] + gamma as f32 * next_value * next_nonterminal - val_buf[k];
                last[i] = delta + (gamma * lam) as f32 * next_nonterminal * last[i];
                adv[k] = last[i];
            }
        }
        let mut ret_buf: Vec<f32> = adv.iter().zip(&val_buf).map(|(a, v)| a + v).collect();
        let explained_variance = {
            let y: Vec<f64> = ret_buf.iter().map(|&r| f64::from(r)).collect();
            let resid: Vec<f64> = y.iter().zip(&val_buf).map(|(r, &v)| r - f64::from(v)).collect();
            let var = |v: &[f64]| {
                let m = mean(v);
                mean(&v.iter().map(|x| (x - m).powi(2)).collect::<Vec<_>>())
            };
            let vy = var(&y);
            if vy == 0.0 { f64::NAN } else { 1.0 - var(&resid) / vy }
        };
        // Mirror images: the mirrored state (normalised as the env's own would be) and
        // action, the same advantage and return, the rollout policy's value there, and as the
        // behaviour log-probability the original's: the mirrored action was drawn with the
        // original's probability, so the ratio importance-weights it (an unlikely mirror image
        // of an asymmetric policy is clipped away instead of learned from as if sampled).
        if let Some(m) = &mirror {
            let raw_m: Vec<f32> = raw_buf.chunks(obs_dim).flat_map(|o| m.obs(o)).collect();
            let x_m = agent.normalise(&raw_m);
            let act_m: Vec<f32> = act_buf.chunks(aw).flat_map(|a| m.act(a)).collect();
            let val_m = agent.values(&x_m, b)?;
            obs_buf.extend(x_m);
            act_buf.extend(act_m);
            logp_buf.extend_from_within(..);
            val_buf.extend(val_m);
            adv.extend_from_within(..);
            ret_buf.extend_from_within(..);
        }
        let total = adv.len();
        let mb = if mirror.is_some() { 2 * minibatch } else { minibatch };
        // 3. Update.
        let (mut v_losses, mut pg_losses, mut ents, mut old_kls, mut kls, mut clipfracs) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut order: Vec<usize> = (0..total).collect();
        'epochs: for _ in 0..p.update_epochs {
            order.shuffle(&mut st.rng);
            let mut epoch_kl = Vec::new();
            for chunk in order.chunks(mb) {
                // Advantages normalised over the whole minibatch, then its halves' gradients
                // (on two threads when there are) summed: the same bits on any thread count.
                let mut mb_adv: Vec<f32> = chunk.iter().map(|&i| adv[i]).collect();
                if p.norm_adv && mb_adv.len() > 1 {
                    let k = mb_adv.len() as f64;
                    let m = mb_adv.iter().map(|&x| f64::from(x)).sum::<f64>() / k;
                    let sd = (mb_adv.iter().map(|&x| (f64::from(x) - m).powi(2)).sum::<f64>() / (k - 1.0)).sqrt();
                    mb_adv.iter_mut().for_each(|x| *x = ((f64::from(*x) - m) / (sd + 1e-8)) as f32);
                }
                let half = chunk.len().div_ceil(GRAD_CHUNKS);
                let parts: Vec<(&[usize], &[f32])> = chunk.chunks(half).zip(mb_adv.chunks(half)).collect();
                let batch = Minibatch {
                    obs: &obs_buf,
                    act: &act_buf,
                    logp: &logp_buf,
                    val: &val_buf,
                    ret: &ret_buf,
                    obs_dim,
                    aw,
                    total: chunk.len(),
                    clip,
                };
                let run = |(idx, adv_part): &(&[usize], &[f32])| batch.gradients(&agent, p, idx, adv_part);
                let results: Vec<Result<ChunkGrads>> = if threads > 1 && parts.len() > 1 {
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
                if !(total.v_loss.is_finite() && total.pg_loss.is_finite() && total.entropy.is_finite()) {
                    bail!(
                        "{}: update {}: the loss is not finite (approx_kl {:.3e}): the policy diverged \
                         (a lower ppo.learning_rate, a ppo.target_kl or another ppo.head may hold it); \
                         the last checkpoint and best/ are kept",
                        dir.display(),
                        st.update + 1,
                        total.kl
                    );
                }
                agent.apply_gradients(&mut total.grads, p.max_grad_norm)?;
                v_losses.push(total.v_loss);
                pg_losses.push(total.pg_loss);
                ents.push(total.entropy);
                old_kls.push(total.old_kl);
                kls.push(total.kl);
                epoch_kl.push(total.kl);
                clipfracs.push(total.clipfrac);
            }
            if p.target_kl.is_some_and(|t| mean(&epoch_kl) > t) {
                break 'epochs;
            }
        }
        st.update += 1;
        // 4. The update's scalars.
        let row = format!(
            "{},{},{:.6e},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6}",
            st.step,
            st.update,
            agent.opt.cfg.lr,
            mean(&v_losses),
            mean(&pg_losses),
            mean(&ents),
            mean(&old_kls),
            mean(&kls),
            mean(&clipfracs),
            explained_variance
        );
        writeln!(upd, "{row}")?;
        events.update_row(UPDATES_HEADER, &row)?;
        st.update_rows += 1;
        let recent_mean = mean(&recent);
        bar.set_position(st.step);
        bar.set_message(format!("return {recent_mean:.1}"));
        if !crate::run::progress_visible(progress) && progress && st.update.is_multiple_of(10) {
            eprintln!(
                "[{}] step {} update {} charts/episodic_return {recent_mean:.2} losses/approx_kl {:.4} SPS {:.0}",
                dir.display(),
                st.step,
                st.update,
                mean(&kls),
                (st.step - step0) as f64 / t0.elapsed().as_secs_f64().max(1e-9)
            );
        }
        // 5. Validation and checkpoint.
        if cfg.eval_every > 0 && st.step / cfg.eval_every > st.last_eval {
            st.last_eval = st.step / cfg.eval_every;
            let validate = |noise: Option<f64>, episodes: usize| -> Result<EvalStats> {
                let mut env = validation_env(noise)?;
                evaluate_policy_from(&mut env, episodes.max(1), VALIDATION_SEED_BASE, |o| agent.act(o))
            };
            let v = validate(cfg.eval_reset_noise_scale, cfg.eval_episodes)?;
            let u = (cfg.eval_unperturbed_episodes > 0)
                .then(|| validate(None, cfg.eval_unperturbed_episodes))
                .transpose()?;
            record_validation(dir, st.step, &v, u.as_ref(), &mut st.best_score, |best| {
                agent.save(&ckpt_dir(best).join("model.safetensors"))?;
                write_atomic(&best.join("config.toml"), toml::to_string_pretty(cfg)?.as_bytes())
            })?;
            let (h, r) = validation_row(st.step, &v, u.as_ref());
            events.eval_row(h, &r)?;
        }
        if st.step - last_ckpt >= cfg.checkpoint_every || st.update >= num_updates {
            csv.flush()?;
            upd.flush()?;
            let state = serde_json::to_string(&st)?;
            write_folder_atomic(&ck, |tmp| {
                agent.save(&tmp.join("model.safetensors"))?;
                write_atomic(&tmp.join("state.json"), state.as_bytes())
            })?;
            last_ckpt = st.step;
            if stop_after.is_some_and(|s| st.step >= s) {
                break;
            }
        }
    }
    bar.finish_and_clear();
    Ok(PpoSummary {
        steps: st.step,
        episodes: st.episode,
        updates: st.update,
        recent_return: if recent.is_empty() { f64::NAN } else { mean(&recent) },
        sps: (st.step - step0) as f64 / t0.elapsed().as_secs_f64().max(1e-9),
    })
}

/// The env's action width (1 for a discrete env).
fn space_width(space: &ActionSpace) -> usize {
    match space {
        ActionSpace::Discrete(_) => 1,
        ActionSpace::Box { low, .. } => low.len(),
    }
}

/// The Gaussian's log std as a `[1, d]` tensor off the tape.
fn agent_log_std(agent: &PpoAgent) -> Result<Option<Tensor>> {
    let ls = agent.log_std()?;
    Ok((!ls.is_empty())
        .then(|| Tensor::from_vec(ls.clone(), (1, ls.len()), &Device::Cpu))
        .transpose()?)
}
