//! The stages, one function each, over one pipeline folder.

use super::report::{best_agent, relative};
use super::*;

/// One stage: what it did, for its record under `stages/`.
type Stage<'a> = fn(&Study<'a>) -> Result<serde_json::Value>;

/// The pipeline's stages over one run folder: its config, and the stages' folders and libraries.
pub(super) struct Study<'a> {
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
    pub(super) const STAGES: [(&'static str, Stage<'a>); 8] = [
        ("ddpg", Self::ddpg),
        ("harvest", Self::harvest),
        ("binary", Self::binary),
        ("explore", Self::explore),
        ("dqn", Self::dqn),
        ("eval", Self::eval),
        ("ladder", Self::ladder),
        ("figures", Self::figures),
    ];

    pub(super) fn new(cfg: &'a PipelineConfig, out: &'a Path, progress: bool) -> Self {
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
            crate::agent::DOOR,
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
            crate::agent::DOOR,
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
            crate::dqn::train(&d, &dqn_dir.join(format!("seed_{seed}")), true, progress, crate::agent::DOOR).map(|r| (*seed, r))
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
        let dqn_lib = PatternLibrary::load(&self.sources()?.1)?;
        let mut row = |name: String, kind: String, a: &Path, best: bool| -> Result<()> {
            let eval = |env: &crate::run::EvalEnv| {
                let opts = crate::evaluate::EvalOptions {
                    episodes: cfg.eval_episodes,
                    best,
                    env: env.clone(),
                    ..Default::default()
                };
                crate::evaluate::evaluate(a, &opts).map(|(_, s)| s)
            };
            // A DQN's evaluation also counts the patterns it executes, to say whose they are.
            let (stats, decisions_by_source) = if kind.starts_with("dqn") {
                let opts = crate::evaluate::EvalOptions {
                    episodes: cfg.eval_episodes,
                    best,
                    ..Default::default()
                };
                let (_, stats, used) = crate::evaluate::evaluate_usage(a, &opts)?;
                let used: Vec<(crate::harvest::Pattern, u64)> = used
                    .iter()
                    .map(|(x, n)| Ok((crate::harvest::binarize(x, dqn_lib.threshold())?, *n)))
                    .collect::<Result<_>>()?;
                (stats, Some(dqn_lib.source_shares(&used)))
            } else {
                (eval(&crate::run::EvalEnv::default())?, None)
            };
            rows.push(AgentRow {
                name,
                kind,
                stats,
                perturbed: perturbed.as_ref().map(eval).transpose()?,
                decisions_by_source,
            });
            Ok(())
        };
        for (kind, dir) in stages {
            for a in agent_dirs(dir)? {
                let name = format!("{kind}/{}", a.file_name().unwrap_or_default().to_string_lossy());
                row(name.clone(), kind.into(), &a, false)?;
                if crate::run::kept_agent(&a).is_some() {
                    row(format!("{name}/best"), format!("{kind}-best"), &a, true)?;
                }
            }
        }
        for a in agent_dirs(dqn_dir)? {
            let name = format!("dqn/{}", a.file_name().unwrap_or_default().to_string_lossy());
            row(name.clone(), "dqn".into(), &a, false)?;
            if crate::run::best_weights(&a).is_some() {
                row(format!("{name}/best"), "dqn-best".into(), &a, true)?;
            }
        }
        let n = cfg.seeds.len();
        for (actors, critics, lib) in [(n, 0, false), (n, n, false), (n, n, true), (1, 1, true)] {
            let ace = crate::ace::AceConfig {
                actors,
                critics,
                library: lib.then(|| lib_path.clone()),
                top: None,
                expansion: crate::harvest::Expansion::None,
                episodes: cfg.eval_episodes,
                conditions: None, // the agents' configs hold the pipeline's conditions
            };
            let (stats, _) = crate::ace::evaluate_ace(std::slice::from_ref(ddpg_dir), &ace)?;
            rows.push(AgentRow {
                name: format!("A{actors}C{critics}{}", if lib { "+library" } else { "" }),
                kind: "ace".into(),
                stats,
                perturbed: None,
                decisions_by_source: None,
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
                conditions: None,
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

/// Each agent's folder (its validation-kept `best/` where `prefer_best` and it has one).
fn kept(dir: &Path, prefer_best: bool) -> Result<Vec<PathBuf>> {
    Ok(agent_dirs(dir)?
        .into_iter()
        .map(|a| match crate::run::kept_agent(&a) {
            Some(best) if prefer_best => best,
            _ => a,
        })
        .collect())
}
