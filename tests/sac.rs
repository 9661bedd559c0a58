//! Discrete SAC, the learner the one door was proved with: it learns CartPole, resumes bit
//! for bit, and every consumer takes it through `open_agent` (eval, harvest, ladder, figures).

use musclepat::sac::{SacTrainConfig, train, train_until};
use std::path::Path;

fn cartpole(steps: u64) -> SacTrainConfig {
    let mut c = SacTrainConfig {
        total_steps: steps,
        checkpoint_every: steps / 4,
        ..Default::default()
    };
    (c.sac.learning_starts, c.sac.target_network_frequency, c.sac.update_frequency) = (1000, 500, 1);
    c.sac.hidden = vec![64, 64];
    c
}

fn file(dir: &Path, name: &str) -> Vec<u8> {
    let b = std::fs::read(dir.join(name)).unwrap_or_else(|e| panic!("{}: {e}", dir.join(name).display()));
    if name == "train.csv" {
        return musclepat::run::offpolicy::without_sps_column(&String::from_utf8(b).unwrap()).into_bytes();
    }
    b
}

#[test]
fn sac_learns_cartpole_and_resumes_bit_for_bit() {
    musclepat::init_threads();
    let root = tempfile::tempdir().unwrap();
    let mut c = cartpole(20_000);
    (c.eval_every, c.eval_episodes) = (10_000, 3);
    let (a, b) = (root.path().join("a"), root.path().join("b"));
    let s = train(&c, &a, false, false).unwrap();
    assert_eq!((s.steps, s.actions), (20_000, 2));
    let text = std::fs::read_to_string(a.join("config.toml")).unwrap();
    assert!(text.starts_with("learner = \"sac\"\n"), "{text}");
    // Greedy, it balances far longer than a random policy's ~20 steps.
    let opts = musclepat::evaluate::EvalOptions {
        episodes: 5,
        ..Default::default()
    };
    let (kind, e) = musclepat::evaluate::evaluate(&a, &opts).unwrap();
    assert_eq!(kind, "sac");
    assert!(e.mean_return > 150.0, "SAC on CartPole after 20k steps: {}", e.mean_return);
    let kept = musclepat::evaluate::evaluate(&a, &musclepat::evaluate::EvalOptions { best: true, ..opts }).unwrap();
    assert_eq!(kept.0, "sac-best");
    // Cut at 10k and resumed: the uninterrupted run's bytes.
    train_until(&c, &b, false, false, Some(10_000)).unwrap();
    train(&c, &b, true, false).unwrap();
    for f in [
        "checkpoint/model.safetensors",
        "checkpoint/replay.safetensors",
        "checkpoint/state.json",
        "train.csv",
        "validation.csv",
    ] {
        assert_eq!(file(&a, f), file(&b, f), "{f}");
    }
}

#[test]
fn every_consumer_takes_a_sac_agent_through_the_door() {
    musclepat::init_threads();
    let root = tempfile::tempdir().unwrap();
    let quick = Path::new(env!("CARGO_MANIFEST_DIR")).join("agents/quick/seed_4");
    let hcfg = musclepat::harvest::HarvestConfig {
        episodes: 1,
        threads: Some(1),
        ..Default::default()
    };
    let lib = root.path().join("lib.json");
    let h = musclepat::harvest::harvest_runs(std::slice::from_ref(&quick), &hcfg, musclepat::agent::DOOR).unwrap();
    h.library.save(&lib).unwrap();
    // SAC over the jogger's patterns on its own env.
    let quick_cfg = musclepat::ddpg::TrainConfig::load_saved(&quick.join("config.toml")).unwrap();
    let mut c = SacTrainConfig {
        env: "runner".into(),
        runner: quick_cfg.runner.clone(),
        library: Some(lib.clone()),
        total_steps: 400,
        checkpoint_every: 200,
        ..Default::default()
    };
    (c.sac.learning_starts, c.sac.batch_size, c.sac.hidden, c.sac.action_repeat) = (100, 16, vec![32], quick_cfg.ddpg.action_repeat);
    let dir = root.path().join("sac");
    train(&c, &dir, false, false).unwrap();
    let agent = musclepat::agent::open_agent(&dir, false).unwrap();
    assert_eq!((agent.learner(), agent.action_set().unwrap().len()), ("sac", h.library.len()));
    // Harvested: every decision is one of its patterns.
    let mine = musclepat::harvest::harvest_runs(std::slice::from_ref(&dir), &hcfg, musclepat::agent::DOOR).unwrap();
    assert!(mine.library.patterns().iter().all(|p| h.library.count(p) > 0));
    // A ladder's rung, named by its learner.
    let cfg = musclepat::ladder::LadderConfig {
        episodes: 1,
        ..Default::default()
    };
    let rungs = musclepat::ladder::ladder(&quick, &lib, std::slice::from_ref(&dir), &cfg).unwrap();
    assert_eq!(rungs.last().unwrap().rung, "sac");
    // The figures' trace: its greedy patterns, min(Q1, Q2) of each and its range over its set.
    let t = musclepat::figures::episode::trace(&dir, 0, Some(&h.library), false).unwrap();
    assert_eq!(
        (t.variant, t.q_actor.len(), t.q_max.len()),
        ("sac", t.outputs.len(), t.outputs.len())
    );
    assert!(t.q_min.iter().zip(&t.q_actor).zip(&t.q_max).all(|((lo, q), hi)| lo <= q && q <= hi));
    // A bad setting is named.
    let bad = SacTrainConfig {
        sac: musclepat::sac::SacConfig { tau: 0.0, ..c.sac.clone() },
        ..c.clone()
    };
    let err = format!("{:#}", train(&bad, &root.path().join("bad"), false, false).unwrap_err());
    assert!(err.contains("sac.tau"), "{err}");
}
