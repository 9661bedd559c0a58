//! DDPG gradient updates per second: obs 41, actions 18, nets [64, 64], batch 64 and 256, one
//! agent on one thread and two agents on two threads, on the dense path (`nn::dense`). Prints
//! the same update through candle's autograd and the PyTorch 2.15 reference measured on this
//! machine type (PyTorch timing the same update; docs/results.md) beside each number.
//!
//! Then the `quick` runner preset's update (obs 49 features, [64, 64] with layer norm and ELU,
//! batch 64 plus its mirror image) with the fused layer-norm op beside the tensor-primitive
//! reference it replaced.
//!
//! Last, whole training on the runner (the `quick` preset: env steps, actions and updates) for
//! one agent alone and two at once, one per core: what "training uses both cores" delivers.
//!
//! `cargo bench --bench ddpg_update [-- --json]`
use musclepat::ddpg::{Agent, DdpgConfig};
use musclepat::env::{ActionSpace, Env, MirrorMap, RunEnv, RunnerConfig};
use musclepat::run::ReplayBuffer;
use musclepat::util::rng;
use rand::Rng;
use std::time::Instant;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn agent_and_buffer(seed: u64, cfg: &DdpgConfig, obs: usize) -> (Agent, ReplayBuffer) {
    let space = ActionSpace::Box {
        low: vec![0.0; 18],
        high: vec![1.0; 18],
    };
    let mut r = rng(seed, 0);
    let agent = Agent::new(obs, &space, cfg, &mut r).unwrap();
    let mut buf = ReplayBuffer::new(obs, 18, 10_000);
    for _ in 0..10_000 {
        let o: Vec<f32> = (0..obs).map(|_| r.random()).collect();
        let a: Vec<f32> = (0..18).map(|_| r.random()).collect();
        buf.push(&o, &a, r.random(), &o, false);
    }
    (agent, buf)
}

/// Updates per second of one agent over `secs` seconds (`candle_autograd`: candle's path).
fn run(batch: usize, secs: f64, seed: u64, candle_autograd: bool) -> f64 {
    let cfg = DdpgConfig {
        candle_autograd,
        ..Default::default()
    };
    run_with(&cfg, 41, None, batch, secs, seed)
}

fn run_with(cfg: &DdpgConfig, obs: usize, mirror: Option<&MirrorMap>, batch: usize, secs: f64, seed: u64) -> f64 {
    let (mut agent, buf) = agent_and_buffer(seed, cfg, obs);
    let mut r = rng(seed, 1);
    for _ in 0..50 {
        agent.update(&buf.sample(batch, &mut r), mirror, &mut r).unwrap();
    }
    let t0 = Instant::now();
    let mut n = 0u64;
    while t0.elapsed().as_secs_f64() < secs {
        for _ in 0..20 {
            agent.update(&buf.sample(batch, &mut r), mirror, &mut r).unwrap();
        }
        n += 20;
    }
    n as f64 / t0.elapsed().as_secs_f64()
}

fn main() {
    musclepat::init_threads();
    let json = std::env::args().any(|a| a == "--json");
    let secs = 3.0;
    for (batch, torch) in [(64usize, 604.0), (256, 394.0)] {
        let autograd = run(batch, secs, 0, true);
        let one = run(batch, secs, 0, false);
        let two: f64 = std::thread::scope(|s| {
            let h: Vec<_> = (0..2).map(|i| s.spawn(move || run(batch, secs, i + 1, false))).collect();
            h.into_iter().map(|h| h.join().unwrap()).sum()
        });
        if json {
            println!(
                "{}",
                serde_json::json!({"name": format!("ddpg_update_b{batch}_1agent"), "value": one, "unit": "updates/s", "batch": batch, "agents": 1, "pytorch_reference": torch, "ratio_vs_pytorch": one / torch, "candle_autograd": autograd, "ratio_vs_candle_autograd": one / autograd})
            );
            println!(
                "{}",
                serde_json::json!({"name": format!("ddpg_update_b{batch}_2agents"), "value": two, "unit": "updates/s", "batch": batch, "agents": 2, "scaling_vs_1agent": two / one})
            );
        } else {
            println!(
                "batch {batch:>3}: 1 agent {one:>7.0} updates/s  (PyTorch 2.15, 1 thread: {torch:.0}; ratio {:.2}x; candle autograd: {autograd:.0}, {:.2}x)",
                one / torch,
                one / autograd
            );
            println!(
                "batch {batch:>3}: 2 agents {two:>6.0} updates/s total ({:.2}x one agent)",
                two / one
            );
        }
    }
    // The quick runner preset's shapes and stabilisers.
    let preset = musclepat::ddpg::TrainConfig::load(std::path::Path::new("presets/quick.toml")).unwrap();
    let env = RunEnv::new(RunnerConfig {
        observation: musclepat::env::runner::ObservationConfig {
            features: true,
            ..Default::default()
        },
        ..Default::default()
    });
    let mirror = env.mirror().unwrap();
    let obs = env.observation_size();
    let cfg = DdpgConfig {
        layer_norm: true,
        activation: musclepat::nn::Activation::Elu,
        ..preset.ddpg.clone()
    };
    let fused = run_with(&cfg, obs, Some(&mirror), cfg.batch_size, secs, 0);
    let primitives = DdpgConfig {
        layer_norm_primitives: true,
        ..cfg.clone()
    };
    let reference = run_with(&primitives, obs, Some(&mirror), cfg.batch_size, secs, 0);
    if json {
        println!(
            "{}",
            serde_json::json!({"name": "ddpg_update_quick_preset", "value": fused, "unit": "updates/s", "batch": cfg.batch_size, "reflection": true, "layer_norm": "fused", "reference_value": reference, "ratio_vs_reference": fused / reference})
        );
    } else {
        println!(
            "quick preset (obs {obs}, layer norm + ELU, batch {} + mirror): fused {fused:.0} updates/s, tensor-primitive layer norm {reference:.0} ({:.2}x)",
            cfg.batch_size,
            fused / reference
        );
    }
    // Whole training, the quick preset as shipped: one agent alone, then two at once.
    let train = |seed: u64| {
        let dir = tempfile::tempdir().unwrap();
        let cfg = musclepat::ddpg::TrainConfig {
            seed,
            total_steps: 6000,
            checkpoint_every: u64::MAX,
            ddpg: DdpgConfig {
                learning_starts: 1000,
                ..preset.ddpg.clone()
            },
            ..preset.clone()
        };
        musclepat::ddpg::train(&cfg, dir.path(), false, false).unwrap().sps
    };
    let alone = train(0);
    let both: f64 = std::thread::scope(|s| {
        let h: Vec<_> = (0..2).map(|i| s.spawn(move || train(i + 1))).collect();
        h.into_iter().map(|h| h.join().unwrap()).sum()
    });
    if json {
        println!(
            "{}",
            serde_json::json!({"name": "train_quick_preset_2agents", "value": both, "unit": "agent steps/s", "one_agent": alone, "scaling_vs_1agent": both / alone})
        );
    } else {
        println!(
            "quick preset training (6k decisions, 5k updates): 1 agent {alone:.0} steps/s, 2 agents {both:.0} steps/s total ({:.2}x)",
            both / alone
        );
    }
}
