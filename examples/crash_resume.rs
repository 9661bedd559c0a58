//! Crash-anywhere resume: runs DDPG, DQN and PPO training, a harvest and a whole (toy)
//! pipeline as child processes, kills them with SIGKILL at random instants, resumes, and
//! compares every file with an uninterrupted run of the same seed. Then a full disk and a
//! read-only run folder (tmpfs mounts; needs root, else reported as skipped).
//!
//! ```sh
//! cargo run --release --example crash_resume -- --kills 20 --json
//! ```
//! Files are compared byte for byte, except wall-clock figures: the `sps` column of CSV logs,
//! `steps_per_s` / `sps` / `seconds` JSON keys, and the wall times and `charts/SPS` of
//! TensorBoard event files (compared as their other scalars); `plots/`, `report.md` and `stages/` (the
//! pipeline's timings) are left out. Hidden files (`.name.tmpPID`, `.checkpoint.new`) are the
//! debris of a killed write and are counted, not compared.
use anyhow::{Context, Result, bail};
use clap::Parser;
use musclepat::ddpg::TrainConfig;
use musclepat::dqn::DqnTrainConfig;
use musclepat::pipeline::PipelineConfig;
use rand::{Rng, SeedableRng};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[derive(Parser)]
struct Args {
    /// SIGKILLs in all, spread over the scenarios.
    #[arg(long, default_value_t = 20)]
    kills: usize,
    /// Seed of the kill instants.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// One JSON object per scenario (and one for the disk checks) instead of text.
    #[arg(long)]
    json: bool,
    /// Keep the work folder.
    #[arg(long)]
    keep: bool,
    /// Internal: run one scenario's job in `dir` (resuming what is there), then exit.
    #[arg(long, num_args = 2, value_names = ["SCENARIO", "DIR"])]
    child: Option<Vec<String>>,
}

const SCENARIOS: [&str; 5] = ["ddpg", "dqn", "ppo", "harvest", "pipeline"];

/// `quick` on the runner, cut to a few seconds, checkpointing and validating often.
fn ddpg_config() -> Result<TrainConfig> {
    let mut c = musclepat::presets::train("quick")?;
    c.total_steps = 3000;
    c.checkpoint_every = 250;
    c.eval_every = 500;
    c.eval_episodes = 1;
    c.ddpg.learning_starts = 500;
    c.ddpg.buffer_size = 5000;
    Ok(c)
}

fn dqn_config() -> Result<DqnTrainConfig> {
    let mut c = musclepat::presets::dqn("dqn-cartpole")?;
    c.total_steps = 4000;
    c.checkpoint_every = 400;
    c.eval_every = 1000;
    c.eval_episodes = 2;
    c.dqn.learning_starts = 500;
    c.dqn.hidden = vec![64, 64];
    Ok(c)
}

/// `ppo-runner` cut to a few updates: a resume replays each env's episode so far.
fn ppo_config() -> Result<musclepat::ppo::PpoTrainConfig> {
    let mut c = musclepat::presets::ppo("ppo-runner")?;
    c.total_steps = 6144;
    c.checkpoint_every = 1024;
    c.eval_every = 2048;
    c.eval_episodes = 1;
    (c.ppo.num_envs, c.ppo.num_steps, c.ppo.num_minibatches, c.ppo.update_epochs) = (4, 128, 4, 2);
    Ok(c)
}

fn pipeline_config() -> Result<PipelineConfig> {
    let mut c = PipelineConfig::shipped("quick")?;
    c.train.total_steps = 600;
    c.train.checkpoint_every = 150;
    c.train.ddpg.learning_starts = 150;
    c.train.eval_every = 300;
    c.train.eval_episodes = 1;
    c.harvest_episodes = 2;
    c.explore_steps = 200;
    c.binary_steps = 300;
    c.dqn.total_steps = 400;
    c.dqn.checkpoint_every = 100;
    c.dqn.eval_every = 200;
    c.dqn.dqn.learning_starts = 50;
    c.dqn.dqn.demo_steps = 50;
    c.dqn_seeds = vec![0];
    c.eval_episodes = 2;
    Ok(c)
}

/// One scenario's job in `dir`; every one continues from what a killed predecessor left.
fn child(scenario: &str, dir: &Path) -> Result<()> {
    musclepat::init_threads();
    match scenario {
        "ddpg" => musclepat::ddpg::train(&ddpg_config()?, dir, true, false).map(|_| ()),
        "dqn" => musclepat::dqn::train(&dqn_config()?, dir, true, false, musclepat::agent::DOOR).map(|_| ()),
        "ppo" => musclepat::ppo::train(&ppo_config()?, dir, true, false).map(|_| ()),
        "harvest" => {
            // The agent is trained once (resumably), then harvested: the kill may land in either.
            let agent = dir.join("agent");
            musclepat::ddpg::train(&ddpg_config()?, &agent, true, false)?;
            let cfg = musclepat::harvest::HarvestConfig {
                episodes: 6,
                threads: Some(1),
                ..Default::default()
            };
            musclepat::harvest::harvest_runs(&[agent], &cfg, musclepat::agent::DOOR)?
                .library
                .save(&dir.join("patterns.json"))
        }
        "pipeline" => musclepat::pipeline::run(&pipeline_config()?, dir, false).map(|_| ()),
        _ => bail!("unknown scenario {scenario}"),
    }
}

fn spawn(scenario: &str, dir: &Path) -> Result<std::process::Child> {
    Command::new(std::env::current_exe()?)
        .args(["--child", scenario])
        .arg(dir)
        .env("RUST_BACKTRACE", "0")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .context("starting a child")
}

fn run_to_end(scenario: &str, dir: &Path) -> Result<Duration> {
    let t0 = Instant::now();
    let out = spawn(scenario, dir)?.wait_with_output()?;
    if !out.status.success() {
        bail!("{scenario} in {}: {}", dir.display(), String::from_utf8_lossy(&out.stderr));
    }
    Ok(t0.elapsed())
}

/// Every file under `dir` with its comparable content (wall-clock figures removed).
fn snapshot(dir: &Path) -> Result<(BTreeMap<String, Vec<u8>>, usize)> {
    fn walk(root: &Path, dir: &Path, map: &mut BTreeMap<String, Vec<u8>>, debris: &mut usize) -> Result<()> {
        for e in std::fs::read_dir(dir)? {
            let p = e?.path();
            let name = p.file_name().unwrap_or_default().to_string_lossy().to_string();
            if name.starts_with('.') {
                *debris += 1;
                continue;
            }
            if matches!(name.as_str(), "plots" | "stages" | "report.md") {
                continue;
            }
            if p.is_dir() {
                walk(root, &p, map, debris)?;
                continue;
            }
            let bytes = std::fs::read(&p)?;
            let rel = p.strip_prefix(root)?.to_string_lossy().to_string();
            let content = if name.contains("tfevents") {
                // TensorBoard's event file: its scalars, without wall times and SPS.
                let scalars = musclepat::run::tensorboard::read_scalars(&p)?;
                let kept: Vec<String> = scalars
                    .iter()
                    .filter(|s| s.tag != "charts/SPS")
                    .map(|s| format!("{} {} {}", s.tag, s.step, s.value))
                    .collect();
                kept.join("\n").into_bytes()
            } else if name.ends_with(".csv") {
                musclepat::run::offpolicy::without_sps_column(&String::from_utf8_lossy(&bytes)).into_bytes()
            } else if name.ends_with(".json") {
                match serde_json::from_slice::<serde_json::Value>(&bytes) {
                    Ok(mut v) => {
                        strip_timing(&mut v);
                        serde_json::to_vec(&v)?
                    }
                    Err(_) => bytes,
                }
            } else {
                bytes
            };
            map.insert(rel, content);
        }
        Ok(())
    }
    let (mut map, mut debris) = (BTreeMap::new(), 0);
    walk(dir, dir, &mut map, &mut debris)?;
    Ok((map, debris))
}

fn strip_timing(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(m) => {
            m.retain(|k, _| !matches!(k.as_str(), "sps" | "steps_per_s" | "seconds"));
            m.values_mut().for_each(strip_timing);
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(strip_timing),
        _ => {}
    }
}

/// Files that differ (or exist on one side only) between two snapshots.
fn differences(a: &BTreeMap<String, Vec<u8>>, b: &BTreeMap<String, Vec<u8>>) -> Vec<String> {
    let mut d: Vec<String> = a.iter().filter(|(k, v)| b.get(*k) != Some(v)).map(|(k, _)| k.clone()).collect();
    d.extend(b.keys().filter(|k| !a.contains_key(*k)).cloned());
    d
}

fn any(dir: &Path, pred: &dyn Fn(&str) -> bool) -> bool {
    std::fs::read_dir(dir).into_iter().flatten().flatten().any(|e| {
        let name = e.file_name().to_string_lossy().to_string();
        pred(&name) || (e.path().is_dir() && any(&e.path(), pred))
    })
}

fn writing_a_folder(dir: &Path) -> bool {
    any(dir, &|n| n == ".checkpoint.new" || n == ".best.new")
}

/// What a killed child was doing, read off the debris it left.
fn caught_in(dir: &Path) -> &'static str {
    if writing_a_folder(dir) {
        "a checkpoint or best/ write"
    } else if any(dir, &|n| n.starts_with('.') && n.contains(".tmp")) {
        "a file write"
    } else {
        "computing"
    }
}

fn scenario_check(scenario: &str, kills: usize, work: &Path, rng: &mut impl Rng) -> Result<serde_json::Value> {
    // Both runs in one place (files record their paths), the reference moved aside after.
    let crashed = work.join(scenario).join("run");
    let took = run_to_end(scenario, &crashed)?;
    let reference = work.join(format!("{scenario}-reference"));
    std::fs::rename(&crashed, &reference)?;
    let mut during: BTreeMap<&str, usize> = BTreeMap::new();
    let mut landed = 0;
    for k in 0..kills {
        let mut c = spawn(scenario, &crashed)?;
        if k % 2 == 1 {
            // Every other kill waits for a folder write (checkpoint, best/) to be under way.
            let t0 = Instant::now();
            while !writing_a_folder(&crashed) && t0.elapsed() < took && c.try_wait()?.is_none() {
                std::thread::sleep(Duration::from_micros(200));
            }
            // Somewhere inside the write (a checkpoint takes a few milliseconds, fsyncs included).
            std::thread::sleep(Duration::from_micros(rng.random_range(0..8000)));
        } else {
            // The others spread over about one job's length, so most land before it ends.
            std::thread::sleep(took.mul_f64(rng.random_range(0.05..1.0) / kills as f64));
        }
        if c.try_wait()?.is_none() {
            c.kill()?;
            landed += 1;
        }
        c.wait()?;
        *during.entry(caught_in(&crashed)).or_default() += 1;
    }
    run_to_end(scenario, &crashed)?;
    let (a, _) = snapshot(&reference)?;
    let (b, debris) = snapshot(&crashed)?;
    let diff = differences(&a, &b);
    Ok(serde_json::json!({
        "name": format!("crash_resume/{scenario}"),
        "value": u8::from(diff.is_empty()),
        "unit": "identical",
        "identical": diff.is_empty(),
        "kills": kills,
        "kills_before_the_end": landed,
        "caught_in": during,
        "files_compared": a.len(),
        "differing_files": diff,
        "debris_files": debris,
        "uninterrupted_seconds": took.as_secs_f64(),
    }))
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
}

fn mount_tmpfs(at: &Path, size: &str) -> Result<()> {
    std::fs::create_dir_all(at)?;
    let st = Command::new("mount")
        .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
        .arg(at)
        .status()?;
    if !st.success() {
        bail!("mount tmpfs at {} failed", at.display());
    }
    Ok(())
}

fn umount(at: &Path) {
    let _ = Command::new("umount").arg(at).status();
}

/// A full disk and a read-only run folder: a clear error naming the path, and the last
/// checkpoint intact (it resumes, elsewhere, to the uninterrupted result).
fn disk_checks(work: &Path) -> Result<serde_json::Value> {
    if !is_root() {
        return Ok(serde_json::json!({"name": "crash_resume/disk", "skipped": "needs root (tmpfs mounts)"}));
    }
    let reference = work.join("ddpg-reference");
    let (want, _) = snapshot(&reference)?;
    let mut out = serde_json::Map::new();
    out.insert("name".into(), "crash_resume/disk".into());

    // Full disk: room for the config, the log and a few checkpoints, not for the whole run.
    let full = work.join("full");
    mount_tmpfs(&full, "3M")?;
    let run = full.join("run");
    let res = spawn("ddpg", &run)?.wait_with_output()?;
    let err = String::from_utf8_lossy(&res.stderr).to_string();
    let moved = work.join("full-moved");
    copy_dir(&run, &moved)?;
    umount(&full);
    run_to_end("ddpg", &moved)?;
    let (got, _) = snapshot(&moved)?;
    let full_ok = !res.status.success()
        && err.contains("No space left")
        && err.contains(&run.display().to_string())
        && differences(&want, &got).is_empty();
    out.insert("full_disk_error".into(), first_error_line(&err).into());
    out.insert("full_disk_ok".into(), full_ok.into());

    // Read-only: a run with a checkpoint, its folder remounted read-only, then `--resume`.
    let ro = work.join("ro");
    mount_tmpfs(&ro, "64M")?;
    let run = ro.join("run");
    let mut c = spawn("ddpg", &run)?;
    while !run.join("checkpoint/state.json").exists() && c.try_wait()?.is_none() {
        std::thread::sleep(Duration::from_millis(20));
    }
    c.kill().ok();
    c.wait()?;
    let (before, _) = snapshot(&run)?;
    let st = Command::new("mount").args(["-o", "remount,ro"]).arg(&ro).status()?;
    let res = spawn("ddpg", &run)?.wait_with_output()?;
    let err = String::from_utf8_lossy(&res.stderr).to_string();
    let (after, _) = snapshot(&run)?;
    umount(&ro);
    let ro_ok = st.success() && !res.status.success() && err.contains("Read-only") && differences(&before, &after).is_empty();
    out.insert("read_only_error".into(), first_error_line(&err).into());
    out.insert("read_only_ok".into(), ro_ok.into());
    out.insert("identical".into(), (full_ok && ro_ok).into());
    Ok(serde_json::Value::Object(out))
}

/// The child's error and its causes, on one line.
fn first_error_line(stderr: &str) -> String {
    let from = stderr.find("Error").unwrap_or(0);
    stderr[from..]
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && *l != "Caused by:")
        .collect::<Vec<_>>()
        .join(" / ")
}

fn copy_dir(from: &Path, to: &Path) -> Result<()> {
    std::fs::create_dir_all(to)?;
    for e in std::fs::read_dir(from)? {
        let p = e?.path();
        let dst = to.join(p.file_name().unwrap_or_default());
        if p.is_dir() {
            copy_dir(&p, &dst)?;
        } else {
            std::fs::copy(&p, &dst)?;
        }
    }
    Ok(())
}

fn main() -> Result<()> {
    let args = Args::parse();
    if let Some(c) = &args.child {
        return child(&c[0], Path::new(&c[1]));
    }
    let work = tempfile::Builder::new().prefix("crash-resume").tempdir()?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(args.seed);
    let mut all_identical = true;
    for (i, scenario) in SCENARIOS.iter().enumerate() {
        let kills = args.kills / SCENARIOS.len() + usize::from(i < args.kills % SCENARIOS.len());
        let r = scenario_check(scenario, kills, work.path(), &mut rng)?;
        all_identical &= r["identical"].as_bool().unwrap_or(false);
        report(&r, args.json);
    }
    let d = disk_checks(work.path())?;
    all_identical &= d.get("identical").and_then(|v| v.as_bool()).unwrap_or(true);
    report(&d, args.json);
    if args.keep {
        eprintln!("work folder kept: {}", work.keep().display());
    }
    if !all_identical {
        bail!("a resumed run differs from the uninterrupted one (see above)");
    }
    Ok(())
}

fn report(v: &serde_json::Value, json: bool) {
    if json {
        println!("{v}");
    } else {
        println!("{}", serde_json::to_string_pretty(v).unwrap_or_default());
    }
}
