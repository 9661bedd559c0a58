//! Soak: the runner for millions of control steps at difficulty 2 across many episode seeds,
//! on every core, under three policies: uniform random excitations, bang-bang random patterns
//! and a pattern policy drawn from a committed library (each pattern held for 4 steps, as an
//! agent with action repeat 4 acts). Reports blow-ups, non-finite values, the largest joint
//! speed and steps/s.
//!
//! ```sh
//! cargo run --release --example soak -- --steps 10000000 --json
//! ```
use anyhow::Result;
use clap::Parser;
use musclepat::env::{Env, RunEnv, RunnerConfig};
use musclepat::harvest::{Pattern, PatternLibrary, View};
use rand::{Rng, SeedableRng};
use std::path::Path;
use std::time::Instant;

#[derive(Parser)]
struct Args {
    /// Control steps in all.
    #[arg(long, default_value_t = 10_000_000)]
    steps: u64,
    /// Runner difficulty.
    #[arg(long, default_value_t = 2)]
    difficulty: u32,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Library of the pattern policy.
    #[arg(long, default_value = "patterns/paper-pipeline.json")]
    library: std::path::PathBuf,
    /// One JSON object per measurement.
    #[arg(long)]
    json: bool,
}

#[derive(Default, Clone)]
struct Tally {
    steps: u64,
    episodes: u64,
    blowups: u64,
    non_finite: u64,
    falls: u64,
    max_joint_speed: f64,
}

impl Tally {
    fn add(&mut self, o: &Tally) {
        self.steps += o.steps;
        self.episodes += o.episodes;
        self.blowups += o.blowups;
        self.non_finite += o.non_finite;
        self.falls += o.falls;
        self.max_joint_speed = self.max_joint_speed.max(o.max_joint_speed);
    }
}

const POLICIES: [&str; 3] = ["random", "bang-bang", "patterns"];

/// Episodes of one policy on one worker until it has done `steps` control steps.
fn soak(worker: usize, policy: usize, steps: u64, difficulty: u32, patterns: &[(Pattern, f64)]) -> Result<Tally> {
    let mut env = RunEnv::new(RunnerConfig {
        difficulty,
        ..Default::default()
    });
    let speed_idx: Vec<usize> = env
        .observation_names()
        .iter()
        .enumerate()
        .filter(|(_, n)| n.ends_with("_speed") && !n.starts_with("pelvis"))
        .map(|(i, _)| i)
        .collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(((worker as u64) << 8) | policy as u64);
    let total: f64 = patterns.iter().map(|p| p.1).sum();
    let mut t = Tally::default();
    let mut episode = 0u64;
    while t.steps < steps {
        // Distinct episode seeds across workers and policies.
        let seed = 1_000_000 * (1 + policy as u64) + 10_000 * worker as u64 + episode;
        episode += 1;
        env.reset(Some(seed));
        let mut action = vec![0.0f32; 18];
        for k in 0.. {
            match policy {
                0 => action.iter_mut().for_each(|a| *a = rng.random()),
                1 => action.iter_mut().for_each(|a| *a = f32::from(u8::from(rng.random::<bool>()))),
                _ if k % 4 == 0 => {
                    let mut u = rng.random::<f64>() * total;
                    let p = patterns.iter().find(|p| {
                        u -= p.1;
                        u <= 0.0
                    });
                    action = p.unwrap_or(&patterns[0]).0.excitations();
                }
                _ => {}
            }
            let s = env.step(&action)?;
            t.steps += 1;
            let finite = s.observation.iter().all(|x| x.is_finite()) && s.reward.is_finite();
            t.non_finite += u64::from(!finite);
            for &i in &speed_idx {
                t.max_joint_speed = t.max_joint_speed.max(f64::from(s.observation[i].abs()));
            }
            if s.terminated || s.truncated || t.steps >= steps {
                t.episodes += 1;
                t.blowups += u64::from(s.info.blew_up);
                t.falls += u64::from(s.info.fell);
                break;
            }
        }
    }
    Ok(t)
}

fn main() -> Result<()> {
    let a = Args::parse();
    musclepat::init_threads();
    let lib_path = if a.library.is_relative() && !a.library.exists() {
        Path::new(env!("CARGO_MANIFEST_DIR")).join(&a.library)
    } else {
        a.library.clone()
    };
    let lib = PatternLibrary::load(&lib_path)?;
    let patterns: Vec<(Pattern, f64)> = lib
        .ranked(View::Raw)
        .iter()
        .map(|r| Ok((Pattern::parse_width(&r.pattern, 18)?, r.count as f64)))
        .collect::<Result<_>>()?;
    let threads = a
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    // Every (worker, policy) job gets an equal share of the steps.
    let jobs: Vec<(usize, usize)> = (0..threads).flat_map(|w| (0..POLICIES.len()).map(move |p| (w, p))).collect();
    let share = a.steps.div_ceil(jobs.len() as u64);
    let t0 = Instant::now();
    let results: Vec<Result<(usize, Tally)>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|w| {
                let jobs: Vec<_> = jobs.iter().filter(|j| j.0 == w).copied().collect();
                let patterns = &patterns;
                s.spawn(move || {
                    jobs.iter()
                        .map(|&(w, p)| soak(w, p, share, a.difficulty, patterns).map(|t| (p, t)))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles.into_iter().flat_map(|h| h.join().expect("soak worker panicked")).collect()
    });
    let wall = t0.elapsed().as_secs_f64();
    let mut per = vec![Tally::default(); POLICIES.len()];
    for r in results {
        let (p, t) = r?;
        per[p].add(&t);
    }
    let mut all = Tally::default();
    per.iter().for_each(|t| all.add(t));
    let sps = all.steps as f64 / wall;
    if a.json {
        println!(
            "{}",
            serde_json::json!({
                "name": "soak", "value": all.blowups, "unit": "blowups",
                "steps": all.steps, "episodes": all.episodes, "blowups": all.blowups,
                "non_finite": all.non_finite, "falls": all.falls,
                "max_joint_speed_rad_s": all.max_joint_speed, "difficulty": a.difficulty,
                "threads": threads, "wall_s": wall, "steps_per_s": sps,
            })
        );
        for (p, t) in POLICIES.iter().zip(&per) {
            println!(
                "{}",
                serde_json::json!({
                    "name": format!("soak/{p}"), "value": t.blowups, "unit": "blowups",
                    "steps": t.steps, "episodes": t.episodes, "non_finite": t.non_finite,
                    "falls": t.falls, "max_joint_speed_rad_s": t.max_joint_speed,
                })
            );
        }
    } else {
        for (p, t) in POLICIES.iter().zip(&per) {
            println!(
                "{p:>9}: {} steps, {} episodes, {} blow-ups, {} non-finite, {} falls, max joint speed {:.1} rad/s",
                t.steps, t.episodes, t.blowups, t.non_finite, t.falls, t.max_joint_speed
            );
        }
        println!(
            "all: {} steps at difficulty {} on {threads} threads in {wall:.1} s ({sps:.0} steps/s): {} blow-ups, {} non-finite",
            all.steps, a.difficulty, all.blowups, all.non_finite
        );
    }
    Ok(())
}
