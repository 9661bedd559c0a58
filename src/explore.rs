//! Critic-guided exploration (the paper's scenario A): DDPG continued from trained agents,
//! executing with probability `p` the library pattern the agent's own critic values most,
//! `argmax_p Q(s, p)`, instead of the actor's noisy action. A stage after the library and the
//! DQN's Q over it: it hands the DDPG loop an [`Explorer`].

use crate::actions::{LibraryQ, library_actions};
use crate::ddpg::train::{Explorer, TrainSummary, agent_for, train_seeds, train_with};
use crate::ddpg::{Agent, ExploreConfig, TrainConfig};
use crate::env::Env;
use crate::harvest::PatternLibrary;
use crate::run::offpolicy::checkpoint_step;
use crate::run::{agent_dirs, ckpt_dir};
use crate::util::write_atomic;
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};

/// The library's patterns (`explore.library`, `top`, `expansion`), valued by the training
/// agent's critic.
pub struct LibraryExplorer {
    q: LibraryQ,
    patterns: Vec<Vec<f32>>,
}

impl LibraryExplorer {
    /// The explorer of a config's `explore` settings; None without a library.
    pub fn new(cfg: &TrainConfig) -> Result<Option<Self>> {
        let Some(path) = &cfg.explore.library else {
            return Ok(None);
        };
        let lib = PatternLibrary::load(path)?;
        // The shapes only: the critic's weights are read afresh at every library turn.
        let (agent, env) = agent_for(cfg)?;
        let (obs_dim, act_dim) = (env.observation_size(), env.action_space().size());
        let set = library_actions(&lib, act_dim, cfg.explore.top, cfg.explore.expansion)
            .with_context(|| format!("explore.library {}", path.display()))?;
        Ok(Some(Self {
            q: LibraryQ::new(&agent.critic, obs_dim, &set.critic_inputs)?,
            patterns: set.critic_inputs,
        }))
    }
}

impl Explorer for LibraryExplorer {
    fn act(&mut self, agent: &Agent, obs: &[f32]) -> Result<Vec<f32>> {
        // The critic changed since the last library turn: refresh its action half.
        self.q.refresh(&agent.critic)?;
        Ok(self.patterns[self.q.best(&agent.critic, obs)?.0].clone())
    }
}

/// Train one agent with its config's exploration: over the library where `explore.library`
/// is set, else plain DDPG ([`crate::ddpg::train()`]).
pub fn train(cfg: &TrainConfig, dir: &Path, resume: bool, progress: bool) -> Result<TrainSummary> {
    match LibraryExplorer::new(cfg)? {
        Some(mut x) => train_with(cfg, dir, resume, progress, Some(&mut x)),
        None => crate::ddpg::train(cfg, dir, resume, progress),
    }
}

/// [`train`] for several seeds, one agent per core, each into `out/seed_{s}`.
pub fn train_many(cfg: &TrainConfig, seeds: &[u64], out: &Path, resume: bool, progress: bool) -> Result<Vec<(u64, TrainSummary)>> {
    train_seeds(cfg, seeds, out, |c, dir| train(c, dir, resume, progress))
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
    explore: &ExploreConfig,
    start: ExploreStart,
    overrides: &[String],
    progress: bool,
) -> Result<Vec<(PathBuf, TrainSummary)>> {
    let mut jobs = Vec::new();
    for src in agent_dirs(run)? {
        let name = src.file_name().map(|n| n.to_os_string()).unwrap_or_else(|| "agent".into());
        let dst = out.join(name);
        if start == ExploreStart::Best {
            let Some(best) = crate::run::kept_agent(&src) else {
                bail!("{}: no best weights to continue from (train with eval_every > 0)", src.display());
            };
            if !dst.join("config.toml").exists() {
                let mut cfg = TrainConfig::load_saved(&best.join("config.toml"))?;
                cfg.init_from = Some(best.clone());
                cfg.total_steps = steps;
                cfg.ddpg.noise.sigma = cfg.ddpg.noise.sigma_final;
                cfg.explore = ExploreConfig {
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
            let step = checkpoint_step(&src)?;
            let mut cfg = TrainConfig::load_saved(&src.join("config.toml"))?;
            cfg.explore = ExploreConfig {
                from_step: step,
                ..explore.clone()
            };
            cfg.total_steps = step + steps;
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
