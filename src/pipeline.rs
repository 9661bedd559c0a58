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

/// One evaluated agent in the report.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct AgentRow {
    /// Stage and agent (e.g. `ddpg/seed_0`).
    pub name: String,
    /// Kind: ddpg, explore, continue, dqn, ace.
    pub kind: String,
    /// The protocol's numbers.
    pub stats: EvalStats,
    /// The same agent from perturbed starts ([`PERTURBED_STARTS`]), at difficulty 0 only,
    /// where the unperturbed start is the one trajectory validation may also have seen.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub perturbed: Option<EvalStats>,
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

/// One stage: what it did, for its record under `stages/`.
type Stage<'a> = fn(&Study<'a>) -> Result<serde_json::Value>;

/// The pipeline's stages over one run folder: its config, and the stages' folders and libraries.
struct Study<'a> {
    cfg: &'a PipelineConfig,
    out: &'a Path,
    progress: bool,
    ddpg_dir: PathBuf,
    binary_dir: PathBuf,
    lib_path: PathBuf,
    binary_lib_path: PathBuf,
    explore_dir: PathBuf,
    continue_dir: PathBuf,
    dqn_dir: PathBuf,
}

impl<'a> Study<'a> {
    /// The stages in order, each with the name of its record under `stages/`.
    const STAGES: [(&'static str, Stage<'a>); 8] = [
        ("ddpg", Self::ddpg),
        ("harvest", Self::harvest),
        ("binary", Self::binary),
        ("explore", Self::explore),
        ("dqn", Self::dqn),
        ("eval", Self::eval),
        ("ladder", Self::ladder),
        ("figures", Self::figures),
    ];

    fn new(cfg: &'a PipelineConfig, out: &'a Path, progress: bool) -> Self {
        Study {
            cfg,
            out,
            progress,
            ddpg_dir: out.join("ddpg"),
            binary_dir: out.join("binary"),
            lib_path: out.join("patterns.json"),
            binary_lib_path: out.join("patterns-binary.json"),
            explore_dir: out.join("explore"),
            continue_dir: out.join("continue"),
            dqn_dir: out.join("dqn"),
        }
    }

    /// The DDPG agents later stages start from. With validation on (`eval_every > 0`), the
    /// weights validation kept: long DDPG runs on the runner can collapse after their peak.
    /// Exploration continues the final checkpoints (only they carry replay and optimizer state).
    fn ddpg_agents(&self) -> Result<Vec<PathBuf>> {
        kept(&self.ddpg_dir, self.cfg.train.eval_every > 0)
    }

    /// The DQN's sources: the pattern policies, else the DDPG agents, with their library.
    fn sources(&self) -> Result<(Vec<PathBuf>, PathBuf)> {
        Ok(if self.cfg.binary_steps > 0 {
            (kept(&self.binary_dir, true)?, self.binary_lib_path.clone())
        } else {
            (self.ddpg_agents()?, self.lib_path.clone())
        })
    }

    /// Stage `ddpg`: DDPG agents, one per seed, two at a time.
    fn ddpg(&self) -> Result<serde_json::Value> {
        let Study { cfg, progress, .. } = *self;
        let ddpg_dir = &self.ddpg_dir;
        let r = crate::ddpg::train_many(&cfg.train, &cfg.seeds, ddpg_dir, true, progress)?;
        Ok(serde_json::to_value(&r)?)
    }

    /// Stage `harvest`: The DDPG agents' library (their validation-kept weights where validation ran).
    fn harvest(&self) -> Result<serde_json::Value> {
        let Study { cfg, .. } = *self;
        let lib_path = &self.lib_path;
        let ddpg_agents = self.ddpg_agents()?;
        let h = crate::harvest::harvest_runs(
            &ddpg_agents,
            &HarvestConfig {
                episodes: cfg.harvest_episodes,
                ..Default::default()
            },
        )?;
        h.library.save(lib_path)?;
        let mut v = serde_json::to_value(h.library.stats())?;
        v["actor_s"] = h.actor_s.into();
        v["env_s"] = h.env_s.into();
        v["count_s"] = h.count_s.into();
        Ok(v)
    }

    /// Stage `binary`: Binary fine-tuning of each DDPG agent into a pattern policy, and its library.
    fn binary(&self) -> Result<serde_json::Value> {
        let Study { cfg, progress, .. } = *self;
        let binary_dir = &self.binary_dir;
        let binary_lib_path = &self.binary_lib_path;
        let ddpg_agents = self.ddpg_agents()?;
        let jobs: Vec<(u64, PathBuf)> = cfg.seeds.iter().copied().zip(ddpg_agents.iter().cloned()).collect();
        let r = crate::util::per_core(&jobs, |(seed, from)| {
            let c = TrainConfig {
                seed: *seed,
                ..binary_config(&cfg.train, from, cfg.binary_steps)
            };
            crate::ddpg::train(&c, &binary_dir.join(format!("seed_{seed}")), true, progress)
        })?;
        let h = crate::harvest::harvest_runs(
            &kept(binary_dir, true)?,
            &HarvestConfig {
                episodes: cfg.harvest_episodes,
                ..Default::default()
            },
        )?;
        h.library.save(binary_lib_path)?;
        Ok(serde_json::json!({"train": r, "library": h.library.stats()}))
    }

    /// Stage `explore`: Critic-guided exploration over the library, and plain DDPG continued beside it.
    fn explore(&self) -> Result<serde_json::Value> {
        let Study { cfg, progress, .. } = *self;
        let ddpg_dir = &self.ddpg_dir;
        let explore_dir = &self.explore_dir;
        let continue_dir = &self.continue_dir;
        let lib_path = &self.lib_path;
        let ex = ExploreConfig {
            library: Some(lib_path.clone()),
            prob: cfg.explore_prob,
            prob_final: cfg.explore_prob_final.unwrap_or(cfg.explore_prob / 5.0),
            anneal_steps: cfg.explore_steps,
            ..Default::default()
        };
        let start = if cfg.explore_from_best {
            crate::explore::ExploreStart::Best
        } else {
            crate::explore::ExploreStart::Checkpoint
        };
        let sets: Vec<String> = cfg.explore_eval_every.map(|e| format!("eval_every={e}")).into_iter().collect();
        let a = crate::explore::explore(ddpg_dir, explore_dir, cfg.explore_steps, &ex, start, &sets, progress)?;
        let b = crate::explore::explore(
            ddpg_dir,
            continue_dir,
            cfg.explore_steps,
            &ExploreConfig::default(),
            start,
            &sets,
            progress,
        )?;
        Ok(serde_json::json!({"explore": a, "continue": b}))
    }

    /// Stage `dqn`: DQN agents, each started from and demonstrated to by one source.
    fn dqn(&self) -> Result<serde_json::Value> {
        let Study { cfg, progress, .. } = *self;
        let dqn_dir = &self.dqn_dir;
        let (sources, dqn_lib) = self.sources()?;
        // DQN seed i starts from source i (cycling) and learns from its demonstrations.
        let jobs: Vec<(u64, PathBuf)> = cfg
            .dqn_seeds
            .iter()
            .enumerate()
            .map(|(i, &seed)| (seed, sources[i % sources.len()].clone()))
            .collect();
        let r = crate::util::per_core(&jobs, |(seed, src)| {
            let d = DqnTrainConfig {
                seed: *seed,
                library: Some(dqn_lib.clone()),
                init_critic: Some(src.clone()),
                demo: Some(src.clone()),
                ..cfg.dqn.clone()
            };
            crate::dqn::train(&d, &dqn_dir.join(format!("seed_{seed}")), true, progress).map(|r| (*seed, r))
        })?;
        Ok(serde_json::to_value(&r)?)
    }

    /// Stage `eval`: Every agent of every stage evaluated, and the ACE ensembles (`eval.json`).
    fn eval(&self) -> Result<serde_json::Value> {
        let Study { cfg, out, .. } = *self;
        let ddpg_dir = &self.ddpg_dir;
        let binary_dir = &self.binary_dir;
        let explore_dir = &self.explore_dir;
        let continue_dir = &self.continue_dir;
        let dqn_dir = &self.dqn_dir;
        let lib_path = &self.lib_path;
        let mut rows = Vec::new();
        let mut stages = vec![("ddpg", &ddpg_dir), ("explore", &explore_dir), ("continue", &continue_dir)];
        if cfg.binary_steps > 0 {
            stages.push(("binary", &binary_dir));
        }
        // At difficulty 0 every agent is also evaluated from perturbed starts.
        let perturbed = (cfg.train.runner.difficulty == 0).then(|| crate::run::EvalEnv::reset_noise(Some(PERTURBED_STARTS)));
        let ddpg_eval = |a: &Path, best: bool, env: &crate::run::EvalEnv| {
            let actor = crate::ddpg::EvalActor::Online;
            if best {
                crate::ddpg::evaluate_best_in(a, cfg.eval_episodes, actor, env)
            } else {
                crate::ddpg::evaluate_in(a, cfg.eval_episodes, actor, env)
            }
        };
        let dqn_eval = |a: &Path, best: bool, env: &crate::run::EvalEnv| {
            if best {
                crate::dqn::evaluate_best_in(a, cfg.eval_episodes, env)
            } else {
                crate::dqn::evaluate_in(a, cfg.eval_episodes, env)
            }
        };
        let mut row = |name: String, kind: String, a: &Path, best: bool, is_dqn: bool| -> Result<()> {
            let eval = |env: &crate::run::EvalEnv| if is_dqn { dqn_eval(a, best, env) } else { ddpg_eval(a, best, env) };
            rows.push(AgentRow {
                name,
                kind,
                stats: eval(&crate::run::EvalEnv::default())?,
                perturbed: perturbed.as_ref().map(eval).transpose()?,
            });
            Ok(())
        };
        for (kind, dir) in stages {
            for a in agent_dirs(dir)? {
                let name = format!("{kind}/{}", a.file_name().unwrap_or_default().to_string_lossy());
                row(name.clone(), kind.into(), &a, false, false)?;
                if a.join("best/config.toml").exists() {
                    row(format!("{name}/best"), format!("{kind}-best"), &a, true, false)?;
                }
            }
        }
        for a in agent_dirs(dqn_dir)? {
            let name = format!("dqn/{}", a.file_name().unwrap_or_default().to_string_lossy());
            row(name.clone(), "dqn".into(), &a, false, true)?;
            if crate::run::best_weights(&a).is_some() {
                row(format!("{name}/best"), "dqn-best".into(), &a, true, true)?;
            }
        }
        let n = cfg.seeds.len();
        for (actors, critics, lib) in [(n, 0, false), (n, n, false), (n, n, true), (1, 1, true)] {
            let ace = crate::dqn::ace::AceConfig {
                actors,
                critics,
                library: lib.then(|| lib_path.clone()),
                top: None,
                expansion: crate::harvest::Expansion::None,
                episodes: cfg.eval_episodes,
            };
            let (stats, _) = crate::dqn::ace::evaluate_ace(std::slice::from_ref(ddpg_dir), &ace)?;
            rows.push(AgentRow {
                name: format!("A{actors}C{critics}{}", if lib { "+library" } else { "" }),
                kind: "ace".into(),
                stats,
                perturbed: None,
            });
        }
        write_atomic(&out.join("eval.json"), serde_json::to_string_pretty(&rows)?.as_bytes())?;
        Ok(serde_json::json!({"agents": rows.len()}))
    }

    /// Stage `ladder`: The ladders: each source rung by rung from continuous to discrete (`ladder.json`).
    fn ladder(&self) -> Result<serde_json::Value> {
        let Study { cfg, out, .. } = *self;
        let dqn_dir = &self.dqn_dir;
        let lib_path = &self.lib_path;
        let ddpg_agents = self.ddpg_agents()?;
        let (sources, dqn_lib) = self.sources()?;
        let mut ladders = Vec::new();
        // At difficulty 0 each ladder runs twice: from the 2017 start and from perturbed ones.
        let noises: Vec<Option<f64>> = if cfg.train.runner.difficulty == 0 {
            vec![None, Some(PERTURBED_STARTS)]
        } else {
            vec![None]
        };
        // The DQN's sources, each with the DQN agents it started (each DQN agent's saved
        // config names the source it started from).
        let mut dqn_agents = Vec::new();
        for d in agent_dirs(dqn_dir)? {
            let started = DqnTrainConfig::load_saved(&d.join("config.toml"))?.init_critic;
            dqn_agents.push((d, started));
        }
        for noise in noises {
            let lc = crate::ladder::LadderConfig {
                episodes: cfg.eval_episodes,
                top: cfg.dqn.top,
                difficulty: None,
                reset_noise_scale: noise,
            };
            // The continuous agents over their own library: where the gait is lost without
            // binary fine-tuning.
            if cfg.binary_steps > 0 {
                for a in &ddpg_agents {
                    ladders.push(LadderRows {
                        source: relative(out, a),
                        library: relative(out, lib_path),
                        reset_noise_scale: noise,
                        rungs: crate::ladder::ladder(a, lib_path, &[], &lc)?,
                    });
                }
            }
            for src in &sources {
                let mine: Vec<PathBuf> = dqn_agents
                    .iter()
                    .filter(|(_, started)| started.as_ref() == Some(src))
                    .map(|(d, _)| d.clone())
                    .collect();
                ladders.push(LadderRows {
                    source: relative(out, src),
                    library: relative(out, &dqn_lib),
                    reset_noise_scale: noise,
                    rungs: crate::ladder::ladder(src, &dqn_lib, &mine, &lc)?,
                });
            }
        }
        for l in &mut ladders {
            for r in &mut l.rungs {
                r.agent = relative(out, Path::new(&r.agent));
            }
        }
        write_atomic(&out.join("ladder.json"), serde_json::to_string_pretty(&ladders)?.as_bytes())?;
        Ok(serde_json::json!({"ladders": ladders.len()}))
    }

    /// Stage `figures`: The figures, in `plots/`.
    fn figures(&self) -> Result<serde_json::Value> {
        let Study { out, .. } = *self;
        let ddpg_dir = &self.ddpg_dir;
        let explore_dir = &self.explore_dir;
        let continue_dir = &self.continue_dir;
        let dqn_dir = &self.dqn_dir;
        let lib_path = &self.lib_path;
        let plots = out.join("plots");
        let lib = PatternLibrary::load(lib_path)?;
        for (view, name) in [(View::Raw, "pareto"), (View::Folded, "pareto_folded"), (View::Legs, "pareto_legs")] {
            crate::figures::pareto::plot(&lib, view, &plots.join(format!("{name}.png")))?;
        }
        crate::figures::table::write(&lib, View::Raw, Some(20), &plots.join("patterns.md"))?;
        crate::figures::rarefaction::plot(&lib, &plots.join("rarefaction.png"))?;
        let best = best_agent(&out.join("eval.json"), "ddpg")?;
        let first = out.join(&best);
        let t = crate::figures::episode::trace(&first, 0, Some(&lib), true)?;
        crate::figures::qrange::plot(&t, &plots.join("qrange.png"))?;
        crate::figures::raster::plot(&t, Some(&lib), &Default::default(), &plots.join("raster.png"))?;
        crate::figures::gait::strip(&t, 8, &plots.join("gait.png"))?;
        crate::figures::gait::gif(&t, 2, &plots.join("gait.gif"))?;
        // Legends name the stages' folders relative to the pipeline's, wherever it lives.
        let named = |dirs: &[&PathBuf]| -> Vec<(PathBuf, String)> {
            dirs.iter()
                .map(|d| (d.to_path_buf(), d.strip_prefix(out).unwrap_or(d).display().to_string()))
                .collect()
        };
        crate::figures::curves::plot_named(&named(&[ddpg_dir, explore_dir, continue_dir]), &plots.join("curves.png"))?;
        crate::figures::curves::plot_named(&named(&[dqn_dir]), &plots.join("curves_dqn.png"))?;
        Ok(serde_json::json!({"traced": best}))
    }
}

/// One ladder of the report: a source agent over a library, rung by rung.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LadderRows {
    /// The DDPG agent the rungs start from (relative to the pipeline folder).
    pub source: String,
    /// The library (relative to the pipeline folder).
    pub library: String,
    /// Perturbed starts of this scale (None: the agents' own starts).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reset_noise_scale: Option<f64>,
    /// The rungs.
    pub rungs: Vec<crate::ladder::Rung>,
}

/// Each agent's folder (its validation-kept `best/` where `prefer_best` and it has one).
fn kept(dir: &Path, prefer_best: bool) -> Result<Vec<PathBuf>> {
    Ok(agent_dirs(dir)?
        .into_iter()
        .map(|a| {
            if prefer_best && a.join("best/config.toml").exists() {
                a.join("best")
            } else {
                a
            }
        })
        .collect())
}

/// `p` relative to `base` where it lies under it.
fn relative(base: &Path, p: &Path) -> String {
    p.strip_prefix(base).unwrap_or(p).display().to_string()
}

/// `report.json`: one object per evaluated agent (`agent`, `kind`, `mean_distance`, `falls`,
/// `episodes`) and the ladder rows.
fn report_json(out: &Path) -> Result<serde_json::Value> {
    let rows: Vec<AgentRow> = serde_json::from_str(&read_to_string(&out.join("eval.json"))?)?;
    let ladders: Vec<LadderRows> = serde_json::from_str(&read_to_string(&out.join("ladder.json"))?)?;
    let agents: Vec<serde_json::Value> = rows
        .iter()
        .map(|r| {
            let mut v = serde_json::json!({"agent": r.name, "kind": r.kind, "mean_distance": r.stats.mean_distance, "iqm_distance": r.stats.iqm_distance,
                "ci95_distance": r.stats.ci95_distance, "falls": r.stats.falls, "episodes": r.stats.episodes, "mean_return": r.stats.mean_return});
            if let Some(p) = &r.perturbed {
                v["perturbed"] = serde_json::json!({"reset_noise_scale": PERTURBED_STARTS, "mean_distance": p.mean_distance,
                    "iqm_distance": p.iqm_distance, "ci95_distance": p.ci95_distance, "falls": p.falls, "episodes": p.episodes});
            }
            v
        })
        .collect();
    let ladder: Vec<serde_json::Value> = ladders
        .iter()
        .flat_map(|l| {
            l.rungs.iter().map(|r| {
                serde_json::json!({"source": l.source, "library": l.library, "reset_noise_scale": l.reset_noise_scale, "rung": r.rung, "agent": r.agent, "mean_distance": r.stats.mean_distance, "ci95_distance": r.stats.ci95_distance, "falls": r.stats.falls, "episodes": r.stats.episodes, "agreement": r.agreement})
            })
        })
        .collect();
    Ok(serde_json::json!({"agents": agents, "ladder": ladder}))
}

/// The best-evaluated agent of a kind (its validation-kept `best/` weights included), as a
/// folder relative to the pipeline's.
fn best_agent(eval: &Path, kind: &str) -> Result<String> {
    let rows: Vec<AgentRow> = serde_json::from_str(&read_to_string(eval)?)?;
    let kept = format!("{kind}-best");
    rows.iter()
        .filter(|r| r.kind == kind || r.kind == kept)
        .max_by(|a, b| {
            a.stats
                .mean_distance
                .unwrap_or(a.stats.mean_return)
                .total_cmp(&b.stats.mean_distance.unwrap_or(b.stats.mean_return))
        })
        .map(|r| r.name.clone())
        .with_context(|| format!("{}: no {kind} agent", eval.display()))
}

fn stage_seconds(out: &Path, stage: &str) -> f64 {
    read_to_string(&done(out, stage))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v["seconds"].as_f64())
        .unwrap_or(f64::NAN)
}

fn render_report(cfg: &PipelineConfig, out: &Path) -> Result<String> {
    let rows: Vec<AgentRow> = serde_json::from_str(&read_to_string(&out.join("eval.json"))?)?;
    let lib = PatternLibrary::load(&out.join("patterns.json"))?;
    let st = lib.stats();
    let mut s = String::from("# musclepat pipeline report\n\n");
    s += &format!(
        "Runner difficulty {}, {} DDPG agents x {} agent steps (action repeat {}), harvest {} episodes per agent, exploration and continuation {} steps, DQN {} steps x {} seeds, evaluation {} episodes per agent on fresh seeds.\n\n",
        cfg.train.runner.difficulty,
        cfg.seeds.len(),
        cfg.train.total_steps,
        cfg.train.ddpg.action_repeat,
        cfg.harvest_episodes,
        cfg.explore_steps,
        cfg.dqn.total_steps,
        cfg.dqn_seeds.len(),
        cfg.eval_episodes
    );
    s += "| stage | seconds |\n|---|---:|\n";
    for stage in ["ddpg", "harvest", "binary", "explore", "dqn", "eval", "ladder", "figures"] {
        s += &format!("| {stage} | {:.0} |\n", stage_seconds(out, stage));
    }
    s += "\n## Agents (true 2017 reward; distance = pelvis x travelled in 10 s)\n\n| agent | kind | mean distance (m) | 95% CI (m) | IQM (m) | max distance (m) | falls | perturbed starts: mean (m), falls | mean return | steps/s |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|\n";
    let ci = |e: &EvalStats| e.ci95_distance.map(|[lo, hi]| format!("{lo:.2}-{hi:.2}")).unwrap_or_default();
    for r in &rows {
        let perturbed = r
            .perturbed
            .as_ref()
            .map(|p| format!("{:.2} ({}), {}/{}", p.mean_distance.unwrap_or(f64::NAN), ci(p), p.falls, p.episodes))
            .unwrap_or_else(|| "-".into());
        s += &format!(
            "| {} | {} | {:.2} | {} | {:.2} | {:.2} | {}/{} | {perturbed} | {:.2} | {:.0} |\n",
            r.name,
            r.kind,
            r.stats.mean_distance.unwrap_or(f64::NAN),
            ci(&r.stats),
            r.stats.iqm_distance.unwrap_or(f64::NAN),
            r.stats.max_distance.unwrap_or(f64::NAN),
            r.stats.falls,
            r.stats.episodes,
            r.stats.mean_return,
            r.stats.steps_per_s
        );
    }
    s += "\n`.../best`: the weights validation kept; the others are final weights. `binary`: the DDPG agents binary fine-tuned (their env receives the binarized actions: pattern policies). `A{k}C{m}`: k actors' proposals (and the library's patterns, `+library`) scored by the mean of m critics; C0 averages the actors.\n";
    let ladders: Vec<LadderRows> = serde_json::from_str(&read_to_string(&out.join("ladder.json"))?)?;
    s += "\n## The ladder: from a continuous actor to a pattern policy\n\nEach rung runs the same evaluation: the actor's raw outputs, binarized at the library's threshold, the library pattern nearest to that, the critic's greedy pattern `argmax_p Q(s, p)`, and the DQN agents over the library (final and kept weights). The last column: decisions whose executed pattern equals the binarized actor's.\n";
    for l in &ladders {
        let starts = l
            .reset_noise_scale
            .map(|x| format!(", perturbed starts ({x} rad)"))
            .unwrap_or_default();
        s += &format!(
            "\n`{}` over `{}`{starts}:\n\n{}",
            l.source,
            l.library,
            crate::ladder::markdown(&l.rungs)
        );
    }
    s += &format!(
        "\n## Pattern library\n\n{} steps harvested; {} unique patterns of 2^18 ({} folded with mirrors, {} per leg), {} singletons, the top 8 cover {:.1}% of steps; rank-frequency exponent {}; {:.1}% of the raw actor outputs lie within 0.05 of 0 or 1.\n\n",
        st.total_steps,
        st.unique,
        st.folded_unique,
        st.legs_unique,
        st.singletons,
        100.0 * st.top8_share,
        st.pareto_exponent
            .map(|e| format!("{e:.2} (R² {:.2})", st.pareto_r_squared.unwrap_or(f64::NAN)))
            .unwrap_or("n/a".into()),
        100.0 * st.saturation.unwrap_or(f64::NAN)
    );
    if let Ok(at) = lib.at_steps(1000, crate::harvest::StepUnit::ControlStep) {
        let per = lib.per_episode_stats();
        s += &format!(
            "On the paper's terms (its table covers about one 1000-step episode; docs/library-vs-paper.md):\n\n| | unique | top 8 |\n|---|---:|---:|\n| paper | 214 | 31.0% |\n| this library, rarefied to 1000 control steps ({} decisions) | {:.1} | {:.1}% |\n| this library, per episode (mean ± std over {} episodes) | {} | {} |\n\n",
            at.decisions,
            at.unique_at_steps,
            100.0 * at.top8_share_at_steps,
            per.as_ref().map_or(0, |p| p.episodes),
            per.as_ref()
                .map_or("-".into(), |p| format!("{:.1} ± {:.1}", p.unique.mean, p.unique.std)),
            per.as_ref().map_or("-".into(), |p| format!(
                "{:.1} ± {:.1}%",
                100.0 * p.top8_share.mean,
                100.0 * p.top8_share.std
            )),
        );
    }
    s += &read_to_string(&out.join("plots/patterns.md"))?;
    s += "\n## Figures\n\n";
    for (f, cap) in [
        ("pareto.png", "Pattern frequencies and rank-frequency fit"),
        ("pareto_folded.png", "Mirrors folded"),
        ("pareto_legs.png", "Per-leg patterns"),
        ("rarefaction.png", "Unique patterns against sample size, the paper's point marked"),
        ("qrange.png", "Q-value range over the library along an episode"),
        ("raster.png", "Muscle activations along the same episode"),
        ("gait.png", "Gait filmstrip (animated: plots/gait.gif)"),
        ("curves.png", "Learning curves: DDPG, then exploration vs plain continuation"),
        ("curves_dqn.png", "DQN over the library"),
    ] {
        s += &format!("**{cap}**\n\n![{cap}](plots/{f})\n\n");
    }
    Ok(s)
}
