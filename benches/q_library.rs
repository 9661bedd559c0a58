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
//! First, the pattern agent's update from `agents/paper/seed_0` over 214, 1,000 and 2,000
//! harvested patterns, scoring the whole library and shortlists of 8 and 4, each also with the
//! margin's maximiser from one candidate on the training pass (`8:1`, `4:1`:
//! `dqn.margin_shortlist`), each on one thread and on two (`dqn.update_threads`), beside the
//! DDPG update at the same widths and batch, on one thread and, beside a two-thread DQN, on two
//! (two DDPG agents updating side by side): `ratio_vs_ddpg` against DDPG on one thread,
//! `ratio_vs_ddpg_same_threads` per process on as many threads, `ratio_vs_ddpg_per_core` per
//! core each keeps busy (`dqn_update` objects; `--dqn-update` runs only these).
//!
//! `cargo bench --bench q_library [-- --json] [--dqn-update] [--patterns 214,1000,2000] [--shortlists 0,8,4,8:1,4:1] [--threads 1,2]`
use candle_core::{Device, Tensor};
use musclepat::actions::LibraryQ;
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
        layer_norm_primitives: false,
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
    let only_update = std::env::args().any(|a| a == "--dqn-update");
    let args: Vec<String> = std::env::args().collect();
    let value = |flag: &str| args.iter().position(|a| a == flag).and_then(|i| args.get(i + 1));
    let list = |flag: &str, default: &[usize]| -> Vec<usize> {
        match value(flag) {
            Some(v) => v
                .split(',')
                .map(|x| x.trim().parse().unwrap_or_else(|_| panic!("{flag}: {x:?} is not a count")))
                .collect(),
            None => default.to_vec(),
        }
    };
    // `k` or `k:m`: the update's shortlist k, the margin's m (`dqn.margin_shortlist`, 0 if left out).
    let configs: Vec<(usize, usize)> = match value("--shortlists") {
        Some(v) => v
            .split(',')
            .map(|x| {
                let count = |c: &str| c.trim().parse().unwrap_or_else(|_| panic!("--shortlists: {x:?} is not k or k:m"));
                match x.split_once(':') {
                    Some((k, m)) => (count(k), count(m)),
                    None => (count(x), 0),
                }
            })
            .collect(),
        None => vec![(0, 0), (8, 0), (4, 0), (8, 1), (4, 1)],
    };
    dqn_update_vs_ddpg(json, &list("--patterns", &[214, 1000, 2000]), &configs, &list("--threads", &[1, 2]));
    if only_update {
        return;
    }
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
    use musclepat::dqn::{DqnAgent, DqnConfig};
    use musclepat::run::Batch;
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
            ..Default::default()
        };
        let labels: Vec<usize> = (0..n).map(|i| (7 * i) % p).collect();
        let mut rates = Vec::new();
        for pattern_agent in [false, true] {
            let cfg = DqnConfig {
                branch_advantage: pattern_agent,
                update_threads: 1,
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

/// The issue-38 measurement: one pattern-agent DQN update (Double DQN, per-muscle advantage,
/// margin loss toward demonstrator labels; batch 64) over libraries of P = 214, 1,000 and 2,000
/// patterns, started from `agents/paper/seed_0` (its critic and actor) on states its policy
/// visits at difficulty 2, scoring the whole library (`shortlist = 0`) and shortlists of 8 (the
/// presets') and 4, each also with `margin_shortlist = 1`; beside
/// it the DDPG update at the same hidden sizes and batch, in the same run. The library is the
/// four `agents/paper` agents' binarized actions in order of frequency (topped up with random
/// patterns where they hold fewer); `argmax_agreement` is the share of the batches' next states whose
/// update-time greedy pattern equals full scoring's (`margin_agreement`: the margin loss's
/// maximiser at the batch states, against full scoring's), after 2,000 updates of a shortlist moved
/// the weights (a count, so it does not depend on the machine's speed). The DDPG update is timed in slices
/// alternating with each configuration's, so each ratio compares adjacent timings.
fn dqn_update_vs_ddpg(json: bool, sizes: &[usize], shortlists: &[(usize, usize)], threads: &[usize]) {
    use musclepat::ddpg::{Agent, train::load_agent};
    use musclepat::dqn::{DqnAgent, DqnConfig};
    use musclepat::env::Env;
    use musclepat::harvest::{binarize, nearest};
    use musclepat::run::Batch;
    use musclepat::run::ReplayBuffer;
    use std::collections::HashMap;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("agents/paper");
    // States and patterns of the four paper agents' own episodes.
    let mut states: Vec<Vec<f32>> = Vec::new();
    let mut counts: HashMap<u32, u64> = HashMap::new();
    let mut first_cfg = None;
    for s in 0..4 {
        let dir = root.join(format!("seed_{s}"));
        let (agent, cfg) = load_agent(&dir).unwrap();
        let mut env = musclepat::ddpg::train::build_env(&cfg).unwrap();
        for ep in 0..25u64 {
            let mut obs = env.reset(Some((1 << 42) + 100 * s + ep));
            loop {
                let a = agent.act_continuous(&obs).unwrap();
                *counts.entry(binarize(&a, 0.5).unwrap().bits()).or_default() += 1;
                if s == 0 && ep < 10 {
                    states.push(obs.clone());
                }
                let st = env.step(&a).unwrap();
                if st.terminated || st.truncated {
                    break;
                }
                obs = st.observation;
            }
        }
        if s == 0 {
            first_cfg = Some((dir, cfg));
        }
    }
    let (src, cfg) = first_cfg.unwrap();
    let mut ranked: Vec<(u32, u64)> = counts.into_iter().collect();
    ranked.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    let od = states[0].len();
    let mut r = rng(3, 0);
    let model = musclepat::run::ckpt_dir(&src).join("model.safetensors");
    let (ddpg_agent, _) = load_agent(&src).unwrap();
    // The DDPG update, timed in slices between the DQN's (`interleaved`): this machine's
    // speed drifts by half within minutes, and a ratio of two adjacent timings does not.
    let mut buf = ReplayBuffer::new(od, 18, 10_000);
    for i in 0..states.len().min(10_000) - 1 {
        let a: Vec<f32> = (0..18).map(|_| r.random()).collect();
        buf.push(&states[i], &a, r.random(), &states[i + 1], false);
    }
    // DDPG on two threads is two agents updating side by side, one per thread: what a second
    // core buys DDPG (the pipeline trains two at once), beside a DQN update split over two.
    let mut ddpg: Vec<(Agent, musclepat::util::Rng)> = (0..2)
        .map(|k| {
            (
                Agent::new(od, &ddpg_agent_space(), &cfg.ddpg, &mut rng(4, 0)).unwrap(),
                rng(4, 1 + k),
            )
        })
        .collect();
    let pair = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let ddpg_update = std::cell::RefCell::new(|threads: usize| {
        let step = |(a, rr): &mut (Agent, musclepat::util::Rng)| {
            a.update(&buf.sample(64, rr), None, rr).unwrap();
        };
        if threads == 1 {
            step(&mut ddpg[0]);
        } else {
            let (x, y) = ddpg.split_at_mut(1);
            pair.install(|| rayon::join(|| step(&mut x[0]), || step(&mut y[0])));
        }
    });
    let n = 64;
    for &p in sizes {
        let mut bits: Vec<u32> = ranked.iter().take(p).map(|x| x.0).collect();
        let harvested = bits.len();
        while bits.len() < p {
            let b: u32 = r.random::<u32>() & ((1 << 18) - 1);
            if !bits.contains(&b) {
                bits.push(b);
            }
        }
        let pats: Vec<Vec<f32>> = bits.iter().map(|b| (0..18).map(|j| ((b >> j) & 1) as f32).collect()).collect();
        let set: Vec<musclepat::harvest::Pattern> = bits.iter().map(|&b| musclepat::harvest::Pattern::new(b, 18).unwrap()).collect();
        let batches: Vec<(Batch, Vec<usize>)> = (0..40)
            .map(|_| {
                let idx: Vec<usize> = (0..n).map(|_| r.random_range(0..states.len() - 1)).collect();
                let b = Batch {
                    obs: idx.iter().flat_map(|&i| states[i].clone()).collect(),
                    act: idx.iter().flat_map(|&i| [(i % p) as f32, 1.0]).collect(),
                    rew: (0..n).map(|_| r.random_range(0.0..10.0)).collect(),
                    next_obs: idx.iter().flat_map(|&i| states[i + 1].clone()).collect(),
                    done: vec![0.0; n],
                    n,
                    ..Default::default()
                };
                let labels = idx
                    .iter()
                    .map(|&i| {
                        nearest(&set, binarize(&ddpg_agent.act_continuous(&states[i]).unwrap(), 0.5).unwrap())
                            .unwrap()
                            .0
                    })
                    .collect();
                (b, labels)
            })
            .collect();
        let mut out = Vec::new();
        for (&(k, km), &t) in shortlists.iter().flat_map(|c| threads.iter().map(move |t| (c, t))) {
            let dcfg = DqnConfig {
                branch_advantage: true,
                batch_size: n,
                lr: 1e-4,
                reward_scale: 10.0,
                margin: 5.0,
                margin_weight: 10.0,
                shortlist: k,
                margin_shortlist: km,
                update_threads: t,
                ..Default::default()
            };
            let mut agent = DqnAgent::new(od, &pats, &dcfg, &mut rng(2, 0)).unwrap();
            agent.init_critic_from(&ddpg_agent.critic).unwrap();
            agent.init_branch_from_actor(&model, 1.0).unwrap();
            // The agreement after a fixed 2,000 updates (not the timed ones: their count is
            // the machine's speed), on the batches' next states; full scoring is its own
            // reference at any weights.
            let before = if k == 0 { 0 } else { AGREEMENT_AFTER };
            let mut i = 0;
            for _ in 0..before {
                let (b, l) = &batches[i % batches.len()];
                agent.update(b, Some(l), None).unwrap();
                agent.sync_target().unwrap();
                i += 1;
            }
            let (mut same, mut same_margin, mut total) = (0usize, 0usize, 0usize);
            for (b, l) in &batches {
                let exact = agent.greedy_exact(&b.next_obs, n).unwrap();
                let upd = agent.greedy_update(&b.next_obs, n).unwrap();
                same += exact.iter().zip(&upd).filter(|(a, b)| a == b).count();
                let exact = agent.margin_maximisers(&b.obs, n, l, true).unwrap();
                let upd = agent.margin_maximisers(&b.obs, n, l, false).unwrap();
                same_margin += exact.iter().zip(&upd).filter(|(a, b)| a == b).count();
                total += n;
            }
            // DDPG's updates per second on one thread and, beside a two-thread DQN, on two (two
            // agents side by side: each call makes two updates).
            let mut dqn_update = || {
                let (b, l) = &batches[i % batches.len()];
                agent.update(b, Some(l), None).unwrap();
                agent.sync_target().unwrap();
                i += 1;
            };
            let mut one = || (ddpg_update.borrow_mut())(1);
            let mut two = || (ddpg_update.borrow_mut())(2);
            let rates = if t > 1 {
                interleaved(&mut [&mut dqn_update, &mut one, &mut two])
            } else {
                interleaved(&mut [&mut dqn_update, &mut one])
            };
            let (ups, ddpg_one) = (rates[0], rates[1]);
            let ddpg_two = rates.get(2).map(|r| 2.0 * r);
            out.push((
                k,
                km,
                t,
                ups,
                ddpg_one,
                ddpg_two,
                same as f64 / total as f64,
                same_margin as f64 / total as f64,
            ));
        }
        for (k, km, t, ups, ddpg_one, ddpg_two, agree, agree_margin) in out {
            // Like with like: per core, each learner's updates per second per core it keeps
            // busy (DDPG's one-thread rate is its rate per core); per process, DDPG on as
            // many threads as the DQN update.
            let per_core = (ups / t as f64) / ddpg_one;
            let ddpg_same = ddpg_two.unwrap_or(ddpg_one);
            if json {
                println!(
                    "{}",
                    serde_json::json!({"name": "dqn_update", "value": ups, "unit": "updates/s", "patterns": p, "shortlist": k,
                        "margin_shortlist": km, "update_threads": t, "harvested_patterns": harvested, "batch": n, "updates_per_s": ups,
                        "updates_per_s_per_core": ups / t as f64, "ddpg_updates_per_s": ddpg_one,
                        "ddpg_updates_per_s_two_threads": ddpg_two, "ratio_vs_ddpg": ups / ddpg_one,
                        "ratio_vs_ddpg_same_threads": ups / ddpg_same, "ratio_vs_ddpg_per_core": per_core,
                        "argmax_agreement": agree, "margin_agreement": agree_margin})
                );
            } else {
                let two = ddpg_two.map_or(String::new(), |d| format!(", DDPG on two threads {d:.0} ({:.2}x)", ups / d));
                println!(
                    "DQN update from agents/paper/seed_0, P = {p:>4} ({harvested} harvested), shortlist {k:>3}, margin's {km}, {t} thread{}: {ups:>6.0} updates/s ({:.0} per core), DDPG on one thread {ddpg_one:.0} ({:.2}x){two}, per core {per_core:.2}x, argmax agreement {:.4}, margin's {:.4}",
                    if t == 1 { "" } else { "s" },
                    ups / t as f64,
                    ups / ddpg_one,
                    agree,
                    agree_margin
                );
            }
        }
    }
}

/// Updates before the argmax agreement is measured.
const AGREEMENT_AFTER: usize = 2000;

/// Calls per second of each function, timed in 8 rounds of 0.25 s slices, one slice of each
/// in turn, after a warm-up of each: this machine's speed drifts by half within minutes, and
/// ratios of adjacent timings do not.
fn interleaved(fs: &mut [&mut dyn FnMut()]) -> Vec<f64> {
    let slice = |f: &mut dyn FnMut(), secs: f64| {
        let t0 = Instant::now();
        let mut n = 0u64;
        while t0.elapsed().as_secs_f64() < secs {
            f();
            n += 1;
        }
        (n, t0.elapsed().as_secs_f64())
    };
    for f in fs.iter_mut() {
        slice(&mut **f, 0.2);
    }
    let mut sums = vec![(0u64, 0.0f64); fs.len()];
    for _ in 0..8 {
        for (f, s) in fs.iter_mut().zip(&mut sums) {
            let (n, t) = slice(&mut **f, 0.25);
            *s = (s.0 + n, s.1 + t);
        }
    }
    sums.iter().map(|&(n, t)| n as f64 / t).collect()
}

fn ddpg_agent_space() -> musclepat::env::ActionSpace {
    musclepat::env::ActionSpace::Box {
        low: vec![0.0; 18],
        high: vec![1.0; 18],
    }
}
