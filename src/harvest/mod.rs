//! The harvester: trained actors (or recorded excitations) in, a [`PatternLibrary`] out.
//!
//! Each trained actor runs deterministically (no exploration noise) on fresh episode seeds; its
//! output vector is binarized at every decision and counted, along with how saturated the raw
//! outputs were. Agents (and, for a single agent, halves of its episodes) run on all cores.

pub mod library;
pub mod pattern;
pub mod rarefaction;
pub mod table;

pub use crate::run::Expansion;
pub use library::{AtSteps, LibraryStats, MeanStd, PatternLibrary, PerEpisode, Ranked, Saturation, Source, StepUnit, View};
pub use pattern::{Pattern, RUNNER_WIDTH, binarize, nearest};

use crate::env::Env;
use crate::run::agent::{Door, Open};
use crate::run::{EvalEnv, agent_dirs};
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Harvest episode seeds, disjoint from training and evaluation seeds.
pub const HARVEST_SEED_BASE: u64 = 1 << 41;

/// Harvest settings.
#[derive(Debug, Clone)]
pub struct HarvestConfig {
    /// Episodes per agent.
    pub episodes: usize,
    /// A 2017 round's conditions for the harvest episodes (applied before `difficulty`).
    pub conditions: Option<crate::env::Conditions>,
    /// Runner difficulty of the harvest episodes (default: each run's own).
    pub difficulty: Option<u32>,
    /// Start-state noise of the harvest episodes in radians, as `eval --reset-noise` (default:
    /// each run's own `runner.reset_noise_scale`): at difficulty 0 every episode is then its
    /// own trajectory. Range: >= 0.
    pub reset_noise_scale: Option<f64>,
    /// Binarization threshold.
    pub threshold: f32,
    /// Worker threads (default: all cores).
    pub threads: Option<usize>,
    /// Count per decision, or per control step (each decision `action_repeat` times).
    pub per: StepUnit,
    /// Decide every this many env steps in place of each agent's own `action_repeat`
    /// (default: its own). Range: >= 1.
    pub action_repeat: Option<usize>,
    /// Also write each episode's excitations, one CSV row of 18 per control step (each
    /// decision as often as it is held), to `DIR/<agent>-ep<E>.csv`: the open-loop sequences
    /// that `python -m musclepat.opensim record` replays in the 2017 env (default: none).
    pub actions_out: Option<PathBuf>,
}

impl Default for HarvestConfig {
    fn default() -> Self {
        Self {
            episodes: 10,
            conditions: None,
            difficulty: None,
            reset_noise_scale: None,
            threshold: 0.5,
            threads: None,
            per: StepUnit::Decision,
            action_repeat: None,
            actions_out: None,
        }
    }
}

/// A harvest's library and where its time went.
#[derive(Debug, Clone)]
pub struct Harvest {
    /// The counted patterns.
    pub library: PatternLibrary,
    /// Decisions counted.
    pub steps: u64,
    /// Wall-clock seconds.
    pub wall_s: f64,
    /// Thread-seconds in actor forwards.
    pub actor_s: f64,
    /// Thread-seconds in env steps.
    pub env_s: f64,
    /// Thread-seconds binarizing and counting.
    pub count_s: f64,
}

struct Job {
    dir: PathBuf,
    episodes: std::ops::Range<usize>,
}

/// Run every agent under `runs` (run folders or agent folders, any learner, opened by `door`:
/// `musclepat::agent::DOOR`) and count its patterns: each greedy decision's outputs (a
/// continuous actor's raw outputs, whose saturation the library records; otherwise the action
/// executed). Final weights.
///
/// ```
/// use musclepat::harvest::{self, HarvestConfig};
///
/// // A shipped agent, one episode from the 2017 start (difficulty 0).
/// let agent = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("agents/quick/seed_4");
/// let cfg = HarvestConfig { episodes: 1, threads: Some(1), ..Default::default() };
/// let h = harvest::harvest_runs(&[agent], &cfg, musclepat::agent::DOOR)?;
/// assert_eq!(h.library.total_steps(), h.steps);
/// assert!(h.library.len() > 10, "a gait uses many patterns");
/// # Ok::<(), anyhow::Error>(())
/// ```
pub fn harvest_runs(runs: &[PathBuf], cfg: &HarvestConfig, door: Door) -> Result<Harvest> {
    if cfg.episodes == 0 {
        bail!("harvest needs at least one episode per agent");
    }
    let mut dirs = Vec::new();
    for r in runs {
        dirs.extend(agent_dirs(r)?);
    }
    if dirs.is_empty() {
        bail!("harvest: no run folders given");
    }
    let threads = cfg
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    // One job per agent; with fewer agents than cores, agents' episodes are split up.
    let split = threads.div_ceil(dirs.len()).clamp(1, cfg.episodes);
    let mut jobs = Vec::new();
    for d in &dirs {
        for k in 0..split {
            let lo = cfg.episodes * k / split;
            let hi = cfg.episodes * (k + 1) / split;
            if hi > lo {
                jobs.push(Job {
                    dir: d.clone(),
                    episodes: lo..hi,
                });
            }
        }
    }
    let t0 = Instant::now();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results: Vec<Result<Vec<(usize, Harvest)>>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads.min(jobs.len()))
            .map(|_| {
                s.spawn(|| {
                    let mut out = Vec::new();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(job) = jobs.get(i) else { break };
                        out.push((i, harvest_job(job, cfg, door)?));
                    }
                    Ok(out)
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().expect("harvest worker panicked")).collect()
    });
    let mut parts = Vec::new();
    for r in results {
        parts.extend(r?);
    }
    // Combine in job order: counts are integer sums, so the result does not depend on which
    // thread finished first.
    parts.sort_by_key(|(i, _)| *i);
    let mut it = parts.into_iter().map(|(_, h)| h);
    let mut total = it.next().context("harvest produced nothing")?;
    for h in it {
        total.library.absorb(&h.library)?;
        total.steps += h.steps;
        total.actor_s += h.actor_s;
        total.env_s += h.env_s;
        total.count_s += h.count_s;
    }
    total.wall_s = t0.elapsed().as_secs_f64();
    Ok(total)
}

/// The [`Source`] of an agent folder trained with `seed` on `env` (the runner's difficulty
/// recorded from `runner`) at `action_repeat`: its id `run:<folder>`, its final weights.
pub fn agent_source(dir: &Path, seed: u64, env: &str, runner: &crate::env::RunnerConfig, action_repeat: usize) -> Source {
    let dir = portable(dir);
    Source {
        checkpoint: Some(dir.join("checkpoint/model.safetensors").display().to_string()),
        seed: Some(seed),
        env: Some(env.to_string()),
        difficulty: (env == "runner").then_some(runner.difficulty),
        action_repeat: Some(action_repeat),
        ..Source::new(format!("run:{}", dir.display()), "run", dir.display().to_string())
    }
}

impl HarvestConfig {
    /// What this harvest changes in each agent's env: its conditions, difficulty, start noise
    /// and action repeat.
    pub fn changes(&self) -> Result<EvalEnv> {
        if let Some(x) = self.reset_noise_scale {
            crate::util::ensure_at_least("harvest --reset-noise", x, 0.0)?;
        }
        if let Some(k) = self.action_repeat {
            crate::util::repeat_or("harvest --action-repeat", Some(k), 1)?;
        }
        Ok(EvalEnv {
            conditions: self.conditions,
            reset_noise_scale: self.reset_noise_scale,
            difficulty: self.difficulty,
            action_repeat: self.action_repeat,
            sets: Vec::new(),
        })
    }
}

fn harvest_job(job: &Job, cfg: &HarvestConfig, door: Door) -> Result<Harvest> {
    let agent = door(&job.dir, &Open::default()).with_context(|| format!("harvest {}", job.dir.display()))?;
    let on = agent.env().changed(&cfg.changes()?)?;
    let mut env = on.build()?;
    let mut source = agent_source(&job.dir, on.seed, &on.env, &on.runner, on.action_repeat);
    let action_repeat = on.action_repeat as u64;
    let names = env.action_names();
    let mut lib = PatternLibrary::new(names, cfg.threshold).with_context(|| format!("{}: actions of its env", job.dir.display()))?;
    if cfg.per == StepUnit::ControlStep {
        source.unit = Some(StepUnit::ControlStep);
    }
    let id = source.id.clone();
    lib.add_source(source)?;
    let weight = if cfg.per == StepUnit::ControlStep { action_repeat } else { 1 };
    let (mut actor_s, mut env_s, mut count_s, mut steps) = (0.0, 0.0, 0.0, 0u64);
    let mut taken: Vec<Vec<f32>> = Vec::new();
    for e in job.episodes.clone() {
        let mut obs = env.reset(Some(HARVEST_SEED_BASE + e as u64));
        taken.clear();
        loop {
            let t = Instant::now();
            let d = agent.decide(&obs)?;
            let (raw, a) = (d.outputs, d.action);
            if cfg.actions_out.is_some() {
                taken.extend(std::iter::repeat_n(a.clone(), action_repeat as usize));
            }
            let t1 = Instant::now();
            lib.record_steps(&id, e as u32, &raw, weight)
                .with_context(|| format!("{}: episode {e}", job.dir.display()))?;
            let t2 = Instant::now();
            let s = env.step(&a)?;
            env_s += t2.elapsed().as_secs_f64();
            actor_s += (t1 - t).as_secs_f64();
            count_s += (t2 - t1).as_secs_f64();
            steps += 1;
            obs = s.observation;
            if s.terminated || s.truncated {
                break;
            }
        }
        if let Some(out) = &cfg.actions_out {
            write_episode_actions(out, &job.dir, e, &taken)?;
        }
    }
    Ok(Harvest {
        library: lib,
        steps,
        wall_s: 0.0,
        actor_s,
        env_s,
        count_s,
    })
}

/// One episode's executed excitations as CSV (a row of 18 per control step, the 2017 muscle
/// order, as `env rollout --actions` and `harvest --from-actions` read; a decision cut short by
/// the episode's end keeps its whole repeat), written atomically.
fn write_episode_actions(out: &Path, agent: &Path, episode: usize, rows: &[Vec<f32>]) -> Result<()> {
    use std::fmt::Write as _;
    let name: String = portable(agent)
        .display()
        .to_string()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let mut text = String::new();
    for r in rows {
        let line: Vec<String> = r.iter().map(|v| format!("{v}")).collect();
        let _ = writeln!(text, "{}", line.join(","));
    }
    std::fs::create_dir_all(out).with_context(|| format!("harvest --actions-out {}", out.display()))?;
    crate::util::write_atomic(&out.join(format!("{name}-ep{episode}.csv")), text.as_bytes())
}

/// A path as a library records it: relative to the working directory where it lies under
/// it, so a library made on one machine names the same files on another.
pub fn portable(path: &Path) -> PathBuf {
    match std::env::current_dir() {
        Ok(cwd) if path.is_absolute() => path.strip_prefix(&cwd).map_or_else(|_| path.to_path_buf(), Path::to_path_buf),
        _ => path.to_path_buf(),
    }
}

/// Count patterns from CSV files of recorded excitations: one row per step, the runner's 18
/// excitations (a non-numeric first line is a header); each file is one episode of its own
/// source. A row of another width is an error naming the file, line and count.
pub fn harvest_actions(files: &[PathBuf], threshold: f32) -> Result<PatternLibrary> {
    let mut lib = PatternLibrary::new(muscle_names_for(RUNNER_WIDTH), threshold)?;
    if files.is_empty() {
        bail!("harvest --from-actions: no files given");
    }
    for f in files {
        let rows = crate::util::read_number_lines(f)?;
        if rows.is_empty() {
            bail!("{}: no excitation rows", f.display());
        }
        let id = format!("actions:{}", portable(f).display());
        lib.add_source(Source::new(id.clone(), "actions", portable(f).display().to_string()))?;
        for (line, r) in &rows {
            if r.len() != RUNNER_WIDTH {
                bail!(
                    "{}: line {line} has {} numbers, expected {RUNNER_WIDTH} (one excitation per runner muscle)",
                    f.display(),
                    r.len()
                );
            }
            lib.record(&id, 0, r).with_context(|| format!("{}: line {line}", f.display()))?;
        }
    }
    Ok(lib)
}

/// Muscle names for a width: the runner's 18, or `muscle_0..` for other widths.
pub fn muscle_names_for(width: usize) -> Vec<String> {
    if width == RUNNER_WIDTH {
        crate::env::runner::muscle_names()
    } else {
        (0..width).map(|i| format!("muscle_{i}")).collect()
    }
}

/// The paper's printed table (Melnik et al. 2017, Table "Patterns of muscles activation"): the 8
/// most frequent of 214 patterns with their occurrence frequencies (%). Counts are per mille
/// of a nominal 1000 steps; the library is partial.
pub fn paper_top8() -> Result<PatternLibrary> {
    const ROWS: [(&str, u64); 8] = [
        ("110100001101001110", 81),
        ("110100001100000110", 45),
        ("000100001101001110", 40),
        ("111001110110100001", 35),
        ("101001110110100001", 35),
        ("111001101100000110", 27),
        ("110100001100011110", 24),
        ("010100001101001110", 23),
    ];
    let rows: Vec<(Pattern, u64)> = ROWS.iter().map(|(p, c)| Ok((p.parse()?, *c))).collect::<Result<_>>()?;
    PatternLibrary::from_counts(
        crate::env::runner::muscle_names(),
        0.5,
        &rows,
        1000,
        Source {
            env: Some("runner".into()),
            ..Source::new(
                "paper:melnik2017-table",
                "paper",
                "Learning to Run challenge solutions (NIPS 2017), Melnik, Schilling & Ritter, Table 'Patterns of muscles activation and occurrence frequencies'",
            )
        },
        "The 8 most frequent of the 214 patterns the paper found, with its printed frequencies (0.1% resolution) as counts per 1000 steps; the other 206 patterns (69% of steps) are not listed.",
    )
}

/// Load several libraries and merge them.
pub fn merge_files(files: &[PathBuf]) -> Result<PatternLibrary> {
    let mut it = files.iter();
    let first = it.next().context("patterns merge: no libraries given")?;
    let mut lib = PatternLibrary::load(first)?;
    for f in it {
        let other = PatternLibrary::load(f)?;
        lib.merge_from(&other).with_context(|| format!("merging {}", f.display()))?;
    }
    Ok(lib)
}

/// Where a library is written by default: `patterns/NAME.json`.
pub fn default_library_path(name: &str) -> PathBuf {
    Path::new("patterns").join(format!("{name}.json"))
}
