//! Training decisions per second of a whole DDPG training step on the runner (env steps,
//! actions, replay, updates, validation): the `quick` preset with its updates through candle's
//! autograd (the recipe before the dense update) beside the same preset on the dense path
//! (`nn::dense`, the default), in one run, two agents at once, one per core, as
//! `train --seeds` runs them.
//!
//! The dense path computes candle's update bit for bit, so both trainings must write the same
//! `train.csv` (wall-clock column aside) and the same final weights; the bench checks that
//! before it prints, so its speed-up is learning per second and not a different learner.
//!
//! Each agent trains `DECISIONS` decisions after 1,000 random ones; the figure is its decisions
//! per second over the whole run (`TrainSummary::sps`), the mean of the two agents.
//!
//! `cargo bench --bench train_speed [-- --json]`
use musclepat::ddpg::TrainConfig;
use musclepat::run::offpolicy::without_sps_column;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

const DECISIONS: u64 = 30_000;

/// Mean decisions/s of two agents (seeds 0 and 1) trained at once, and what each wrote
/// (`train.csv` without its `sps` column, then the final weights' bytes).
fn decisions_per_s(cfg: &TrainConfig, candle_autograd: bool) -> (f64, Vec<(String, Vec<u8>)>) {
    let train = |seed: u64| {
        let dir = tempfile::tempdir().unwrap();
        let mut c = TrainConfig {
            seed,
            total_steps: 1000 + DECISIONS,
            checkpoint_every: u64::MAX,
            ..cfg.clone()
        };
        c.ddpg.learning_starts = 1000;
        c.ddpg.candle_autograd = candle_autograd;
        let sps = musclepat::ddpg::train(&c, dir.path(), false, false).unwrap().sps;
        let log = std::fs::read_to_string(dir.path().join("train.csv")).unwrap();
        let weights = std::fs::read(dir.path().join("checkpoint/model.safetensors")).unwrap();
        (sps, (without_sps_column(&log), weights))
    };
    let runs: Vec<_> = std::thread::scope(|s| {
        let h: Vec<_> = (0..2).map(|i| s.spawn(move || train(i))).collect();
        h.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let sps = runs.iter().map(|r| r.0).sum::<f64>() / 2.0;
    (sps, runs.into_iter().map(|r| r.1).collect())
}

fn main() {
    musclepat::init_threads();
    let json = std::env::args().any(|a| a == "--json");
    let preset = TrainConfig::load(std::path::Path::new("presets/quick.toml")).unwrap();
    // Interleaved, so that both paths meet the same machine state.
    let (mut candle, mut dense) = (Vec::new(), Vec::new());
    for _ in 0..2 {
        let (c, c_out) = decisions_per_s(&preset, true);
        let (d, d_out) = decisions_per_s(&preset, false);
        assert!(c_out == d_out, "the dense update trained differently from candle's autograd");
        candle.push(c);
        dense.push(d);
    }
    let (candle_sps, dense_sps) = (candle.iter().sum::<f64>() / 2.0, dense.iter().sum::<f64>() / 2.0);
    if json {
        println!(
            "{}",
            serde_json::json!({"name": "train_quick_candle_autograd", "value": candle_sps, "unit": "decisions/s per agent", "agents": 2, "runs": candle})
        );
        println!(
            "{}",
            serde_json::json!({"name": "train_quick_dense", "value": dense_sps, "unit": "decisions/s per agent", "agents": 2, "runs": dense, "baseline": candle_sps, "ratio_vs_baseline": dense_sps / candle_sps, "same_training": true})
        );
    } else {
        println!(
            "quick preset, updates through candle's autograd: {candle_sps:.0} decisions/s per agent, two agents at once (runs {candle:.0?})"
        );
        println!(
            "quick preset, dense update: {dense_sps:.0} decisions/s per agent (runs {dense:.0?}): {:.2}x, same train.csv and weights",
            dense_sps / candle_sps
        );
    }
}
