//! The whole study in one resumable command: DDPG agents -> harvest -> critic-guided
//! exploration (and plain continuation as its baseline) -> DQN over the library -> evaluation
//! of every agent with one protocol -> figures -> `report.md`.
//!
//! Each stage is a plain subcommand underneath (`train`, `harvest`, `explore`, `dqn`, `eval`,
//! `ace`, `plot`) and leaves `stages/<stage>.json` when it finishes; a re-run skips finished
//! stages and resumes the unfinished one from its checkpoints.

use crate::ddpg::{ExploreConfig, TrainConfig};
use crate::dqn::DqnTrainConfig;
use crate::harvest::{HarvestConfig, PatternLibrary, View};
use crate::run::{EvalStats, agent_dirs};
use crate::util::{read_to_string, write_atomic};
use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

mod report;
mod stages;

pub use report::{AgentRow, LadderRows};
use report::{render_report, report_json};
use stages::Study;

/// What a pipeline run does (saved as `pipeline.toml` in its folder).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PipelineConfig {
    /// DDPG training config (a preset's contents).
    pub train: TrainConfig,
    /// DDPG seeds (one agent each).
    pub seeds: Vec<u64>,
    /// Harvest episodes per agent.
    pub harvest_episodes: usize,
    /// Extra agent steps of critic-guided exploration (and of the plain-continuation baseline).
    pub explore_steps: u64,
    /// Library-action probability at the start of exploration ...
    pub explore_prob: f64,
    /// ... annealed linearly over the run to this (None: a fifth of `explore_prob`).
    pub explore_prob_final: Option<f64>,
    /// Explore (and continue, the baseline) from each agent's validation-kept weights with a
    /// fresh replay, instead of from its last checkpoint.
    pub explore_from_best: bool,
    /// Validate the exploring and continuing agents every this many steps (None: as the DDPG
    /// stage does).
    pub explore_eval_every: Option<u64>,
    /// Binary fine-tuning of each DDPG agent's kept weights for this many agent steps
    /// ([`binary_config`]): its kept weights are the pattern policies whose harvest is the
    /// DQN's library and which start and demonstrate for the DQN. 0: skipped, and the DQN
    /// starts from the DDPG agents and their library.
    pub binary_steps: u64,
    /// DQN over the library: its config (library and critic are filled in by the pipeline).
    pub dqn: DqnTrainConfig,
    /// DQN seeds.
    pub dqn_seeds: Vec<u64>,
    /// Evaluation episodes per agent.
    pub eval_episodes: usize,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        Self {
            train: TrainConfig::default(),
            seeds: vec![0, 1],
            harvest_episodes: 10,
            explore_steps: 20_000,
            explore_prob: 0.5,
            explore_prob_final: None,
            explore_from_best: false,
            explore_eval_every: None,
            binary_steps: 0,
            dqn: DqnTrainConfig::default(),
            dqn_seeds: vec![0],
            eval_episodes: 10,
        }
    }
}

impl PipelineConfig {
    /// The named preset, `presets/pipeline-<name>.toml`: `quick` (the README's main command,
    /// under 15 minutes on 2 cores) or `paper` (hours) ([`crate::presets`]: shipped, or from
    /// `MUSCLEPAT_PRESETS`).
    pub fn shipped(name: &str) -> Result<Self> {
        let (text, source) =
            crate::presets::text(&format!("pipeline-{name}")).with_context(|| format!("pipeline preset {name:?} (quick or paper)"))?;
        Self::from_toml(&text, &source)
    }

    /// [`Self::shipped`], read from the folder `presets`.
    pub fn preset(name: &str, presets: &Path) -> Result<Self> {
        let path = presets.join(format!("pipeline-{name}.toml"));
        Self::from_toml(&read_to_string(&path)?, &path.display().to_string())
    }

    fn from_toml(text: &str, source: &str) -> Result<Self> {
        let cfg: Self = toml::from_str(text).with_context(|| format!("{source}: invalid pipeline config"))?;
        cfg.validate().with_context(|| format!("{source}: invalid pipeline config"))?;
        Ok(cfg)
    }

    /// Every setting in its range: the pipeline's own, then its DDPG and DQN stages' (their
    /// fields as `train.FIELD` and `dqn.FIELD`).
    pub fn validate(&self) -> Result<()> {
        use crate::util::{ensure_in, ensure_min, ensure_setting};
        ensure_setting("seeds", format!("{:?}", self.seeds), "at least one seed", !self.seeds.is_empty())?;
        ensure_setting(
            "dqn_seeds",
            format!("{:?}", self.dqn_seeds),
            "at least one seed",
            !self.dqn_seeds.is_empty(),
        )?;
        ensure_min("harvest_episodes", self.harvest_episodes as u64, 1)?;
        ensure_min("eval_episodes", self.eval_episodes as u64, 1)?;
        ensure_in("explore_prob", self.explore_prob, 0.0, 1.0)?;
        if let Some(p) = self.explore_prob_final {
            ensure_in("explore_prob_final", p, 0.0, 1.0)?;
        }
        self.train.validate().context("train")?;
        self.dqn.validate().context("dqn")
    }
}

/// The binary fine-tuning of a DDPG agent trained with `train`, from its weights in `from`:
/// `train`'s recipe with binary actions, the actor rate a third of it, gentler exploration
/// (OU sigma 0.1 annealed to 0.05, parameter noise in 1 episode of 10) and validation every
/// 1/15 of the run (presets/quick-binary.toml at 150k steps).
pub fn binary_config(train: &TrainConfig, from: &Path, steps: u64) -> TrainConfig {
    let mut c = train.clone();
    c.total_steps = steps;
    c.checkpoint_every = (steps / 3).max(1);
    c.eval_every = (steps / 15).max(1);
    c.init_from = Some(from.to_path_buf());
    c.ddpg.binary_actions = true;
    c.ddpg.actor_lr = train.ddpg.actor_lr / 3.0;
    c.ddpg.noise.sigma = 0.1;
    c.ddpg.noise.sigma_final = 0.05;
    c.ddpg.noise.anneal_steps = steps * 2 / 3;
    c.ddpg.noise.param_noise_prob = 0.1;
    c
}

/// The start-pose noise of the report's perturbed evaluation at difficulty 0 (`eval
/// --reset-noise 0.005`, Gymnasium's Walker2d scale).
pub const PERTURBED_STARTS: f64 = 0.005;

fn done(out: &Path, stage: &str) -> PathBuf {
    out.join("stages").join(format!("{stage}.json"))
}

fn finish(out: &Path, stage: &str, summary: serde_json::Value, t0: Instant) -> Result<()> {
    let v = serde_json::json!({"seconds": t0.elapsed().as_secs_f64(), "summary": summary});
    write_atomic(&done(out, stage), serde_json::to_string_pretty(&v)?.as_bytes())?;
    eprintln!("[pipeline] stage {stage} done in {:.0} s", t0.elapsed().as_secs_f64());
    Ok(())
}

/// Run (or resume) the pipeline into `out`: each stage that has not finished, in order, then
/// the report.
pub fn run(cfg: &PipelineConfig, out: &Path, progress: bool) -> Result<PathBuf> {
    std::fs::create_dir_all(out.join("stages")).with_context(|| format!("creating {}", out.display()))?;
    let saved = out.join("pipeline.toml");
    if saved.exists() {
        // Through the saved-config reader: a pipeline of an earlier version keeps its physics,
        // so it is told apart from today's preset instead of resumed on another integrator.
        let old: PipelineConfig = crate::run::load_saved_config(&saved)?;
        if old != *cfg {
            bail!(
                "{}: a different pipeline ran here (another preset or settings, or an earlier version's physics; use the same, or a new --out)",
                saved.display()
            );
        }
    } else {
        write_atomic(&saved, toml::to_string_pretty(cfg)?.as_bytes())?;
    }
    let study = Study::new(cfg, out, progress);
    for (name, stage) in Study::STAGES {
        if (name == "binary" && cfg.binary_steps == 0) || done(out, name).exists() {
            continue;
        }
        let t0 = Instant::now();
        let summary = stage(&study)?;
        finish(out, name, summary, t0)?;
    }
    let report = out.join("report.md");
    write_atomic(&report, render_report(cfg, out)?.as_bytes())?;
    write_atomic(
        &out.join("report.json"),
        serde_json::to_string_pretty(&report_json(out)?)?.as_bytes(),
    )?;
    Ok(report)
}
