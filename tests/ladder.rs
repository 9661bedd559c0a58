//! The ladder: each rung runs what it names, on the common evaluation protocol.
use musclepat::ddpg::{self, TrainConfig};
use musclepat::harvest::{HarvestConfig, harvest_runs};
use musclepat::ladder::{LadderConfig, ladder};

fn tiny_runner(seed: u64, steps: u64) -> TrainConfig {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("presets/quick.toml");
    let mut c = TrainConfig::load(&p).unwrap();
    c.seed = seed;
    c.total_steps = steps;
    c.checkpoint_every = steps;
    c.eval_every = 0;
    c.ddpg.learning_starts = 500;
    c
}

/// One harvest episode of `agent` into `lib` (at difficulty 0 it holds every pattern the
/// agent's episode meets).
fn harvest_one_episode(agent: &std::path::Path, lib: &std::path::Path) {
    let cfg = HarvestConfig {
        episodes: 1,
        ..Default::default()
    };
    harvest_runs(&[agent.to_path_buf()], &cfg, musclepat::agent::DOOR)
        .unwrap()
        .library
        .save(lib)
        .unwrap();
}

#[test]
fn ladder_rungs_run_what_they_name() {
    musclepat::init_threads();
    let root = tempfile::tempdir().unwrap();
    let cont = root.path().join("cont");
    ddpg::train(&tiny_runner(0, 1500), &cont, false, false).unwrap();
    // A binary fine-tune of it: its own evaluation is the pattern policy.
    let bin = root.path().join("bin");
    let mut b = tiny_runner(0, 800);
    b.ddpg.binary_actions = true;
    b.init_from = Some(cont.clone());
    ddpg::train(&b, &bin, false, false).unwrap();
    // Difficulty 0 is deterministic: a one-episode harvest holds every pattern of the episode.
    let lib = root.path().join("lib.json");
    harvest_one_episode(&bin, &lib);
    let rungs = ladder(
        &bin,
        &lib,
        &[],
        &LadderConfig {
            episodes: 2,
            ..Default::default()
        },
    )
    .unwrap();
    let names: Vec<&str> = rungs.iter().map(|r| r.rung.as_str()).collect();
    assert_eq!(names, ["continuous", "binarized", "nearest", "critic"]);
    let own = ddpg::evaluate(&bin, 2).unwrap();
    let by = |n: &str| rungs.iter().find(|r| r.rung == n).unwrap();
    assert_eq!(by("binarized").stats.mean_distance, own.mean_distance);
    assert_eq!(by("binarized").agreement, Some(1.0));
    // Every pattern it meets is in the library, so the nearest one is the pattern itself.
    assert_eq!(by("nearest").agreement, Some(1.0));
    assert_eq!(by("nearest").stats.mean_distance, own.mean_distance);
    assert!(by("continuous").agreement.is_none());
    let a = by("critic").agreement.unwrap();
    assert!((0.0..=1.0).contains(&a));
    // A later rung may be any learner's agent: named by its learner, it runs that agent's policy.
    let cfg = LadderConfig {
        episodes: 2,
        ..Default::default()
    };
    let rungs = ladder(&bin, &lib, std::slice::from_ref(&cont), &cfg).unwrap();
    let last = rungs.last().unwrap();
    assert_eq!(last.rung, "ddpg");
    assert_eq!(last.stats.episode_scores, ddpg::evaluate(&cont, 2).unwrap().episode_scores);
}

/// The pattern-agent recipe end to end on `quick` seed 0 (~15 minutes on one core): DDPG, binary
/// fine-tuning, its one-episode harvest, a DQN over it; the pattern policy keeps >= 90% of the
/// continuous actor's kept distance and the DQN's kept weights reach at least the DDPG agent's,
/// without falling (docs/lab/2026-12-pattern-agents.md). `cargo test --release --test ladder -- --ignored`
#[test]
#[ignore]
fn pattern_agent_keeps_the_gait() {
    musclepat::init_threads();
    let presets = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("presets");
    let root = tempfile::tempdir().unwrap();
    let ddpg_dir = root.path().join("ddpg");
    ddpg::train(&TrainConfig::load(&presets.join("quick.toml")).unwrap(), &ddpg_dir, false, false).unwrap();
    let kept = ddpg::evaluate_best(&ddpg_dir, 1).unwrap().mean_distance.unwrap();
    let bin = root.path().join("bin");
    let mut b = TrainConfig::load(&presets.join("quick-binary.toml")).unwrap();
    b.init_from = Some(ddpg_dir.join("best"));
    ddpg::train(&b, &bin, false, false).unwrap();
    let pattern = ddpg::evaluate_best(&bin, 1).unwrap();
    assert!(
        pattern.mean_distance.unwrap() >= 0.9 * kept,
        "pattern policy {pattern:?} vs continuous {kept}"
    );
    let lib = root.path().join("lib.json");
    harvest_one_episode(&bin.join("best"), &lib);
    let mut d = musclepat::dqn::DqnTrainConfig::load(&presets.join("dqn-quick.toml")).unwrap();
    d.library = Some(lib);
    d.init_critic = Some(bin.join("best"));
    d.demo = Some(bin.join("best"));
    let q = root.path().join("dqn");
    musclepat::dqn::train(&d, &q, false, false, musclepat::agent::DOOR).unwrap();
    let s = musclepat::dqn::evaluate_best(&q, 1).unwrap();
    assert!(
        s.mean_distance.unwrap() >= kept && s.falls == 0,
        "DQN kept {s:?} vs DDPG kept {kept}"
    );
}
