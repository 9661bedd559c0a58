//! SAC inside the shared off-policy loop ([`crate::run::offpolicy::train`]): it acts
//! (uniformly before `learning_starts`, then by sampling its policy), stores each transition
//! with its action's index, and updates every `update_frequency` steps.

use super::agent::{SacAgent, SacLosses};
use super::{CSV_HEADER, SacTrainConfig};
use crate::actions::{ActionSet, library_actions};
use crate::env::wrappers::ActionRepeat;
use crate::env::{ActionSpace, Env, Step, make};
use crate::harvest::PatternLibrary;
use crate::run::offpolicy::{self, Learner};
use crate::run::{ReplayBuffer, ckpt_dir};
use crate::util::{Rng, rng, write_atomic};
use anyhow::{Context, Result, bail};
use rand::Rng as _;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// How a training invocation ended.
#[derive(Debug, Clone, Serialize)]
pub struct SacSummary {
    /// Agent steps done.
    pub steps: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Mean return of the last 10 training episodes.
    pub recent_return: f64,
    /// Agent steps per second over this invocation.
    pub sps: f64,
    /// Actions in the set.
    pub actions: usize,
}

/// The env of a config, with its action repeat.
pub fn build_env(cfg: &SacTrainConfig) -> Result<ActionRepeat> {
    Ok(ActionRepeat::new(make(&cfg.env, &cfg.runner)?, cfg.sac.action_repeat))
}

/// The actions: a discrete env's own, or the library's patterns for a box env.
pub(super) fn action_set(cfg: &SacTrainConfig, env: &dyn Env) -> Result<ActionSet> {
    match (env.action_space(), &cfg.library) {
        (ActionSpace::Discrete(n), None) => Ok(ActionSet::one_hot(n)),
        (ActionSpace::Discrete(_), Some(l)) => bail!("{}: env {} has discrete actions of its own; drop the library", l.display(), cfg.env),
        (ActionSpace::Box { low, .. }, Some(l)) => {
            let lib = PatternLibrary::load(l)?;
            library_actions(&lib, low.len(), cfg.top, cfg.expansion).with_context(|| format!("{}", l.display()))
        }
        (ActionSpace::Box { .. }, None) => bail!("env {} has continuous actions: SAC over patterns needs a library", cfg.env),
    }
}

/// SAC's part of `state.json`: the last losses, for the log (NaN before learning: none).
#[derive(Serialize, Deserialize)]
struct Losses {
    qf_loss: Option<f32>,
    actor_loss: Option<f32>,
}

struct Sac<'a> {
    cfg: &'a SacTrainConfig,
    agent: SacAgent,
    replay: ReplayBuffer,
    set: ActionSet,
    /// The index of the action just taken.
    action: usize,
    losses: SacLosses,
    obs_dim: usize,
}

impl Learner for Sac<'_> {
    type State = Losses;
    const COLUMNS: &'static str = ",qf_loss,actor_loss,alpha";

    fn begin_episode(&mut self, _step: u64, _rng: &mut Rng) -> Result<()> {
        Ok(())
    }

    fn act(&mut self, obs: &[f32], step: u64, rng: &mut Rng) -> Result<Vec<f32>> {
        self.action = if step < self.cfg.sac.learning_starts {
            rng.random_range(0..self.set.env_actions.len())
        } else {
            self.agent.act_sampled(obs, rng)?
        };
        Ok(self.set.env_actions[self.action].clone())
    }

    fn observe(&mut self, obs: &[f32], _action: &[f32], s: &Step, _step: u64, _done: bool) -> Result<()> {
        let reward = (s.reward + s.info.shaping) as f32;
        self.replay.push(obs, &[self.action as f32], reward, &s.observation, s.terminated);
        Ok(())
    }

    fn learn(&mut self, step: u64, rng: &mut Rng) -> Result<()> {
        let c = &self.cfg.sac;
        if step > c.learning_starts && step.is_multiple_of(c.update_frequency) {
            let batch = self.replay.sample(c.batch_size, rng);
            self.losses = self.agent.update(&batch)?;
            if !(self.losses.qf_loss.is_finite() && self.losses.actor_loss.is_finite()) {
                bail!(
                    "step {step}: the SAC loss is not finite (qf_loss {}, actor_loss {}): a lower sac.q_lr = {} may hold it",
                    self.losses.qf_loss,
                    self.losses.actor_loss,
                    c.q_lr
                );
            }
        }
        if step.is_multiple_of(c.target_network_frequency) {
            self.agent.update_targets()?;
        }
        Ok(())
    }

    fn policy(&mut self, obs: &[f32]) -> Result<Vec<f32>> {
        Ok(self.set.env_actions[self.agent.act(obs)?].clone())
    }

    fn log_values(&self) -> String {
        format!(
            ",{},{},{}",
            self.losses.qf_loss,
            self.losses.actor_loss,
            self.agent.alpha().unwrap_or(f32::NAN)
        )
    }

    fn progress_message(&self) -> String {
        format!(
            "qf_loss {:.3} alpha {:.3}",
            self.losses.qf_loss,
            self.agent.alpha().unwrap_or(f32::NAN)
        )
    }

    fn save_checkpoint(&self, tmp: &Path) -> Result<()> {
        self.agent.save(&tmp.join("model.safetensors"))?;
        self.replay.save(&tmp.join("replay.safetensors"))
    }

    fn load_checkpoint(&mut self, ck: &Path) -> Result<()> {
        self.agent.load(&ck.join("model.safetensors"), true)?;
        self.replay = ReplayBuffer::load(&ck.join("replay.safetensors"), self.obs_dim, 1)?;
        Ok(())
    }

    fn save_best(&self, best: &Path) -> Result<()> {
        self.agent.save(&ckpt_dir(best).join("model.safetensors"))?;
        write_atomic(&best.join("config.toml"), toml::to_string_pretty(self.cfg)?.as_bytes())
    }

    fn state(&self) -> Losses {
        let keep = |x: f32| x.is_finite().then_some(x);
        Losses {
            qf_loss: keep(self.losses.qf_loss),
            actor_loss: keep(self.losses.actor_loss),
        }
    }

    fn restore(&mut self, state: Losses) {
        self.losses = SacLosses {
            qf_loss: state.qf_loss.unwrap_or(f32::NAN),
            actor_loss: state.actor_loss.unwrap_or(f32::NAN),
        };
    }
}

/// Train one SAC agent into `dir`; with `resume`, continue bit-for-bit from its checkpoint.
pub fn train(cfg: &SacTrainConfig, dir: &Path, resume: bool, progress: bool) -> Result<SacSummary> {
    train_until(cfg, dir, resume, progress, None)
}

/// [`train`], stopping at the first checkpoint at or after agent step `stop_after`.
pub fn train_until(cfg: &SacTrainConfig, dir: &Path, resume: bool, progress: bool, stop_after: Option<u64>) -> Result<SacSummary> {
    cfg.validate()?;
    let mut env = build_env(cfg)?;
    let set = action_set(cfg, &env)?;
    let obs_dim = env.observation_size();
    let agent = SacAgent::new(obs_dim, set.env_actions.len(), &cfg.sac, &mut rng(cfg.seed, 0))?;
    let names = serde_json::to_string_pretty(&set.names)?.into_bytes();
    let mut learner = Sac {
        cfg,
        agent,
        replay: ReplayBuffer::new(obs_dim, 1, cfg.sac.buffer_size),
        set,
        action: 0,
        losses: SacLosses {
            qf_loss: f32::NAN,
            actor_loss: f32::NAN,
        },
        obs_dim,
    };
    let make_env = || -> Result<Box<dyn Env>> { Ok(Box::new(build_env(cfg)?)) };
    let lc = crate::loop_config!(cfg, SacTrainConfig, &make_env, stop_after, vec![("actions.json", names)]);
    debug_assert_eq!(format!("{}{}", offpolicy::CSV_COLUMNS, Sac::COLUMNS), CSV_HEADER);
    let s = offpolicy::train(&mut learner, &mut env, &lc, dir, resume, progress)?;
    Ok(SacSummary {
        steps: s.steps,
        episodes: s.episodes,
        recent_return: s.recent_return,
        sps: s.sps,
        actions: learner.set.env_actions.len(),
    })
}

/// Train several seeds, one per core, into `out/seed_{s}`.
pub fn train_many(cfg: &SacTrainConfig, seeds: &[u64], out: &Path, resume: bool, progress: bool) -> Result<Vec<(u64, SacSummary)>> {
    crate::util::per_core(seeds, |&seed| {
        let c = SacTrainConfig { seed, ..cfg.clone() };
        train(&c, &out.join(format!("seed_{seed}")), resume, progress).map(|r| (seed, r))
    })
}
