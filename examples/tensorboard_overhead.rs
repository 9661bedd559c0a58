//! What the TensorBoard event file costs: `quick` DDPG runs with and without it, interleaved
//! on one core (so that the machine's drift hits both), their steps/s side by side.
//!
//! ```sh
//! cargo run --release --example tensorboard_overhead -- --pairs 5 --steps 20000 --json
//! ```
use anyhow::Result;
use clap::Parser;

#[derive(Parser)]
struct Args {
    /// Runs with the file and without it, alternating (on first, then off, ...).
    #[arg(long, default_value_t = 5)]
    pairs: usize,
    /// Agent steps per run (the `quick` preset learns from step 5,000).
    #[arg(long, default_value_t = 20_000)]
    steps: u64,
    /// One JSON object per measurement.
    #[arg(long)]
    json: bool,
}

fn main() -> Result<()> {
    let args = Args::parse();
    musclepat::init_threads();
    let work = tempfile::tempdir()?;
    let (mut on, mut off) = (Vec::new(), Vec::new());
    for pair in 0..args.pairs {
        for tensorboard in [true, false] {
            let mut cfg = musclepat::presets::train("quick")?;
            cfg.total_steps = args.steps;
            cfg.checkpoint_every = args.steps;
            cfg.eval_every = 0;
            cfg.tensorboard = tensorboard;
            let dir = work.path().join(format!("{pair}-{tensorboard}"));
            let s = musclepat::ddpg::train(&cfg, &dir, false, false)?;
            if tensorboard { &mut on } else { &mut off }.push(s.sps);
            std::fs::remove_dir_all(&dir)?;
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (m_on, m_off) = (median(&mut on), median(&mut off));
    let ratio = m_on / m_off;
    if args.json {
        for (name, value, unit) in [
            ("tensorboard_overhead/sps_with_event_file", m_on, "steps/s"),
            ("tensorboard_overhead/sps_without", m_off, "steps/s"),
            ("tensorboard_overhead/ratio", ratio, "with/without"),
        ] {
            println!(
                "{}",
                serde_json::json!({"name": name, "value": value, "unit": unit, "pairs": args.pairs, "steps": args.steps})
            );
        }
    } else {
        println!(
            "quick, {} steps, median of {} runs each: {m_on:.0} steps/s with the event file, {m_off:.0} without ({:+.2}%)",
            args.steps,
            args.pairs,
            (ratio - 1.0) * 100.0
        );
    }
    Ok(())
}
