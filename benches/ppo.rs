//! PPO's env steps per second on the runner beside the runner's raw lockstep rate, both on the
//! same threads in the same run: the networks must not dominate (issue 54's target: at least
//! 0.5x the raw rate). The raw rate steps `num_envs` runners in lockstep with random
//! Bernoulli muscles; PPO trains the `ppo-runner` preset's settings (Bernoulli head) for a
//! fixed number of updates. Also the CartPole and Pendulum presets' training rates.
//!
//! `cargo bench --bench ppo [-- --json] [--threads 2] [--updates 3]`
use musclepat::env::vector::{Autoreset, Lockstep};
use musclepat::env::wrappers::ActionRepeat;
use musclepat::ppo::PpoTrainConfig;
use rand::Rng;
use std::time::Instant;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn arg(name: &str, default: usize) -> usize {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Control steps per second of `cfg`'s envs stepped in lockstep on `threads` threads with
/// random 0/1 excitations, resetting as episodes end.
fn raw_rate(cfg: &PpoTrainConfig, threads: usize, secs: f64) -> f64 {
    let n = cfg.ppo.num_envs;
    let envs: Vec<ActionRepeat> = (0..n).map(|_| musclepat::ppo::train::build_env(cfg).unwrap()).collect();
    let mut v = Lockstep::new(envs, threads, Autoreset::SameStep);
    v.seed_episodes(|i| i as u64, n as u64);
    v.start(&vec![0; n], &[]).unwrap();
    let mut r = musclepat::util::rng(1, 0);
    let width = v.action_width();
    let mut step = |v: &mut Lockstep<ActionRepeat>| {
        let a: Vec<f32> = (0..n * width).map(|_| f32::from(r.random::<bool>())).collect();
        v.step(&a).unwrap();
    };
    for _ in 0..50 {
        step(&mut v);
    }
    let (t0, mut calls) = (Instant::now(), 0u64);
    while t0.elapsed().as_secs_f64() < secs {
        step(&mut v);
        calls += 1;
    }
    (calls * n as u64) as f64 / t0.elapsed().as_secs_f64()
}

/// Env steps per second of PPO training `updates` updates of `cfg` (its own rate, from its
/// summary), in a temporary folder.
fn train_rate(cfg: &PpoTrainConfig, updates: u64) -> (f64, f64) {
    let dir = tempfile::tempdir().unwrap();
    let mut c = cfg.clone();
    c.total_steps = updates * c.ppo.batch_size() as u64;
    c.checkpoint_every = c.total_steps;
    c.eval_every = 0;
    c.tensorboard = false;
    let t0 = Instant::now();
    let s = musclepat::ppo::train(&c, dir.path(), false, false).unwrap();
    (s.sps, t0.elapsed().as_secs_f64())
}

fn main() {
    musclepat::init_threads();
    let json = std::env::args().any(|a| a == "--json");
    let threads = arg("--threads", 2);
    let updates = arg("--updates", 3) as u64;
    let mut runner = musclepat::presets::ppo("ppo-runner").unwrap();
    runner.ppo.threads = threads;
    // Raw, then PPO, then raw again: a drifting machine shows in the two raw rates.
    let raw_a = raw_rate(&runner, threads, 3.0);
    let (ppo_rate, seconds) = train_rate(&runner, updates);
    let raw_b = raw_rate(&runner, threads, 3.0);
    let raw = 0.5 * (raw_a + raw_b);
    let ratio = ppo_rate / raw;
    if json {
        println!(
            "{}",
            serde_json::json!({"name": "ppo_runner_env_steps_per_s", "value": ppo_rate, "unit": "env steps/s", "threads": threads,
                "num_envs": runner.ppo.num_envs, "action_repeat": runner.action_repeat, "updates": updates, "seconds": seconds,
                "raw_lockstep_steps_per_s": raw, "raw_before": raw_a, "raw_after": raw_b, "ratio_vs_raw": ratio, "target": 0.5})
        );
    } else {
        println!(
            "PPO on the runner (ppo-runner: {} envs, action repeat {}, {threads} threads): {ppo_rate:.0} env steps/s over {updates} updates ({seconds:.1} s); the raw lockstep {raw:.0} steps/s ({raw_a:.0} before, {raw_b:.0} after): {ratio:.2}x (target 0.5x)",
            runner.ppo.num_envs, runner.action_repeat
        );
    }
    for name in ["ppo-cartpole", "ppo-pendulum"] {
        let cfg = musclepat::presets::ppo(name).unwrap();
        let (rate, seconds) = train_rate(&cfg, 20);
        if json {
            println!(
                "{}",
                serde_json::json!({"name": format!("{name}_env_steps_per_s"), "value": rate, "unit": "env steps/s", "updates": 20, "seconds": seconds})
            );
        } else {
            println!("{name}: {rate:.0} env steps/s training (20 updates, {seconds:.1} s)");
        }
    }
}
