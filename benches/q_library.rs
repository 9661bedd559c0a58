//! Q over a pattern library: rows (state, pattern) evaluated per second by a critic
//! [59 -> 64 -> 64 -> 1] (obs 41, 18 muscles) for P = 214 patterns and B = 1 or 64 states, one
//! thread: the naive concatenation, the split first layer in candle tensors, and the fused
//! path (split + in-place bias/ReLU on gemm). Prints the PyTorch 2.15 reference measured on
//! this machine type and the GFLOP/s reached.
//!
//! Then the cost of one DQN update (batch 64, Double DQN: the library scored for every next
//! state twice) as the library grows, for the plain critic and for the pattern agent's update
//! (per-muscle advantage + large-margin loss toward demonstrator labels), side by side.
//!
//! `cargo bench --bench q_library [-- --json]`
use candle_core::{Device, Tensor};
use musclepat::dqn::LibraryQ;
use musclepat::nn::{Activation, Head, Mlp, MlpConfig};
use musclepat::util::rng;
use rand::Rng;
use std::time::Instant;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Peak of one core of this machine type for the AVX2 FMA kernels gemm selects here (2 FMA
/// units x 8 lanes x 2 FLOP x ~2.6 GHz): the ceiling the products can reach.
const PEAK_GFLOPS: f64 = 83.0;

fn rate(secs: f64, mut f: impl FnMut() -> usize) -> f64 {
    for _ in 0..20 {
        f();
    }
    let t0 = Instant::now();
    let mut rows = 0usize;
    while t0.elapsed().as_secs_f64() < secs {
        for _ in 0..10 {
            rows += f();
        }
    }
    rows as f64 / t0.elapsed().as_secs_f64()
}

fn main() {
    musclepat::init_threads();
    let json = std::env::args().any(|a| a == "--json");
    let (od, ad, p) = (41usize, 18usize, 214usize);
    let cfg = MlpConfig {
        hidden: vec![64, 64],
        activation: Activation::Relu,
        layer_norm: false,
        head: Head::Linear,
        final_init: 3e-3,
    };
    let mut r = rng(0, 0);
    let critic = Mlp::new(od + ad, 1, &cfg, &mut r).unwrap();
    let pats: Vec<Vec<f32>> = (0..p)
        .map(|_| (0..ad).map(|_| if r.random::<bool>() { 1.0 } else { 0.0 }).collect())
        .collect();
    let lq = LibraryQ::new(&critic, od, &pats).unwrap();
    // FLOPs per row of the products each method runs (the split skips the action half).
    let flops_naive = 2.0 * ((od + ad) * 64 + 64 * 64 + 64) as f64;
    let flops_split = 2.0 * (64 * 64 + 64) as f64; // + the per-state s W_s, amortised over P
    dqn_update_cost(json, od, ad);
    for (b, torch) in [(1usize, 3.6e6), (64, 5.0e6)] {
        let obs: Vec<f32> = (0..b * od).map(|_| r.random_range(-1.0..1.0)).collect();
        let x = Tensor::from_slice(&obs, (b, od), &Device::Cpu).unwrap();
        let secs = 2.0;
        let naive = rate(secs, || lq.q_naive(&critic, &x).unwrap().dims2().unwrap().0 * p);
        let split = rate(secs, || lq.q(&critic, &x).unwrap().dims2().unwrap().0 * p);
        let fused = rate(secs, || lq.q_rows(&critic, &obs, b).unwrap().len());
        let per_state = 2.0 * (od * 64) as f64 / p as f64;
        for (method, v, fl) in [
            ("naive", naive, flops_naive),
            ("split", split, flops_split + per_state),
            ("fused", fused, flops_split + per_state),
        ] {
            let gflops = v * fl / 1e9;
            if json {
                println!(
                    "{}",
                    serde_json::json!({"name": format!("q_library_b{b}_{method}"), "value": v, "unit": "rows/s", "rows_per_s": v,
                        "batch": b, "patterns": p, "method": method, "pytorch_reference": torch, "ratio_vs_pytorch": v / torch,
                        "gflops": gflops, "peak_gflops": PEAK_GFLOPS})
                );
            } else {
                println!(
                    "B = {b:>2}, P = {p}: {method:<5} {:>6.2} M rows/s  ({:.2}x PyTorch 2.15's {:.1} M; {gflops:.0} GFLOP/s, {:.0}% of a core's {PEAK_GFLOPS:.0})",
                    v / 1e6,
                    v / torch,
                    torch / 1e6,
                    100.0 * gflops / PEAK_GFLOPS
                );
            }
        }
    }
}

/// DQN updates per second against library size: the plain critic (the baseline) beside the
/// pattern agent's update (branching advantage, margin loss with labels).
fn dqn_update_cost(json: bool, od: usize, ad: usize) {
    use musclepat::ddpg::replay::Batch;
    use musclepat::dqn::{DqnAgent, DqnConfig};
    let mut r = rng(1, 0);
    let n = 64;
    for p in [100usize, 214, 1000, 4000] {
        let pats: Vec<Vec<f32>> = (0..p)
            .map(|_| (0..ad).map(|_| if r.random::<bool>() { 1.0 } else { 0.0 }).collect())
            .collect();
        let batch = Batch {
            obs: (0..n * od).map(|_| r.random_range(-1.0..1.0)).collect(),
            act: (0..n).flat_map(|i| [(i % p) as f32, 1.0]).collect(),
            rew: (0..n).map(|_| r.random_range(0.0..1.0)).collect(),
            next_obs: (0..n * od).map(|_| r.random_range(-1.0..1.0)).collect(),
            done: vec![0.0; n],
            n,
        };
        let labels: Vec<usize> = (0..n).map(|i| (7 * i) % p).collect();
        let mut rates = Vec::new();
        for pattern_agent in [false, true] {
            let cfg = DqnConfig {
                branch_advantage: pattern_agent,
                ..Default::default()
            };
            let mut agent = DqnAgent::new(od, &pats, &cfg, &mut rng(2, 0)).unwrap();
            let lab = pattern_agent.then_some(labels.as_slice());
            let ups = rate(1.5, || {
                agent.update(&batch, lab, None).unwrap();
                1
            });
            rates.push(ups);
        }
        let (plain, pattern) = (rates[0], rates[1]);
        if json {
            println!(
                "{}",
                serde_json::json!({"name": format!("dqn_update_p{p}"), "value": pattern, "unit": "updates/s", "patterns": p, "batch": n,
                    "pattern_agent_updates_per_s": pattern, "plain_dqn_updates_per_s": plain, "ratio_vs_plain": pattern / plain})
            );
        } else {
            println!(
                "DQN update, B = {n}, P = {p:>4}: pattern agent {pattern:>7.0} updates/s, plain critic {plain:>7.0} ({:.2}x)",
                pattern / plain
            );
        }
    }
}
