//! Training decisions per second of a whole DDPG training step on the runner (env steps,
//! actions, replay, updates, validation): the `quick` preset as shipped beside the same recipe
//! learning every second decision (`ddpg.train_freq = 2`), in one run, two agents at once, one
//! per core, as `train --seeds` runs them. (docs/locomotion.md: `train_freq = 2` learned less
//! per update on the one seed compared, so the preset keeps 1.)
//!
//! Each agent trains `DECISIONS` decisions after 1,000 random ones; the figure is its decisions
//! per second over the whole run (`TrainSummary::sps`), the mean of the two agents.
//!
//! `cargo bench --bench train_speed [-- --json]`
use musclepat::ddpg::TrainConfig;
use musclepat::util::apply_overrides;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

const DECISIONS: u64 = 30_000;

/// The variant: every second decision learns.
const VARIANT: &[&str] = &["ddpg.train_freq=2"];

fn decisions_per_s(cfg: &TrainConfig) -> f64 {
    let train = |seed: u64| {
        let dir = tempfile::tempdir().unwrap();
        let mut c = TrainConfig {
            seed,
            total_steps: 1000 + DECISIONS,
            checkpoint_every: u64::MAX,
            ..cfg.clone()
        };
        c.ddpg.learning_starts = 1000;
        musclepat::ddpg::train(&c, dir.path(), false, false).unwrap().sps
    };
    let both: f64 = std::thread::scope(|s| {
        let h: Vec<_> = (0..2).map(|i| s.spawn(move || train(i))).collect();
        h.into_iter().map(|h| h.join().unwrap()).sum()
    });
    both / 2.0
}

fn main() {
    musclepat::init_threads();
    let json = std::env::args().any(|a| a == "--json");
    let preset = TrainConfig::load(std::path::Path::new("presets/quick.toml")).unwrap();
    let sets: Vec<String> = VARIANT.iter().map(|s| s.to_string()).collect();
    let variant = apply_overrides(&preset, &sets).unwrap();
    // Interleaved, so that both recipes meet the same machine state.
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for _ in 0..2 {
        a.push(decisions_per_s(&preset));
        b.push(decisions_per_s(&variant));
    }
    let (preset_sps, variant_sps) = (a.iter().sum::<f64>() / 2.0, b.iter().sum::<f64>() / 2.0);
    if json {
        println!(
            "{}",
            serde_json::json!({"name": "train_quick_preset", "value": preset_sps, "unit": "decisions/s per agent", "agents": 2, "runs": a})
        );
        println!(
            "{}",
            serde_json::json!({"name": "train_quick_train_freq2", "value": variant_sps, "unit": "decisions/s per agent", "agents": 2, "runs": b, "baseline": preset_sps, "ratio_vs_baseline": variant_sps / preset_sps})
        );
    } else {
        println!("quick preset: {preset_sps:.0} decisions/s per agent, two agents at once (runs {a:.0?})");
        println!(
            "quick + {}: {variant_sps:.0} decisions/s per agent (runs {b:.0?}): {:.2}x the preset",
            VARIANT.join(" "),
            variant_sps / preset_sps
        );
    }
}
