//! The shipped agents (`agents/`) reproduce the figures agents/README.md gives.
use std::path::Path;

#[test]
fn shipped_quick_agents_run_their_distances() {
    musclepat::init_threads();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("agents");
    // Difficulty 0: one deterministic episode, so one evaluation episode is the 100-episode mean.
    for (name, metres) in [("quick-seed0", 22.33), ("quick-seed3", 18.07), ("quick-seed4", 11.65)] {
        let s = musclepat::ddpg::evaluate(&root.join(name), 1).unwrap();
        let d = s.mean_distance.unwrap();
        assert!((d - metres).abs() < 0.005 && s.falls == 0, "{name}: {d:.3} m, {} falls", s.falls);
    }
}

/// `agents/quick`, the `quick` preset's five seeds as one run folder: each one's deterministic
/// distance (agents/README.md), and from ten perturbed starts a gait past 8 m on average.
#[test]
fn shipped_quick_run_folder_runs_on_every_seed() {
    musclepat::init_threads();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("agents/quick");
    let perturbed = musclepat::run::EvalEnv {
        reset_noise_scale: Some(0.005),
    };
    for (seed, metres) in [(0, 13.65), (1, 10.91), (2, 12.30), (3, 12.09), (4, 17.66)] {
        let dir = root.join(format!("seed_{seed}"));
        let s = musclepat::ddpg::evaluate(&dir, 1).unwrap();
        let d = s.mean_distance.unwrap();
        assert!(
            (d - metres).abs() < 0.005 && s.falls == 0,
            "seed {seed}: {d:.3} m, {} falls",
            s.falls
        );
        let p = musclepat::ddpg::evaluate_in(&dir, 10, musclepat::ddpg::EvalActor::Online, &perturbed).unwrap();
        assert!(p.std_return > 0.0, "seed {seed}: ten perturbed starts, one trajectory");
        assert!(p.mean_distance.unwrap() >= 8.0, "seed {seed}: {p:?}");
    }
}

/// The shipped `paper` agent at difficulty 2, where each episode draws its own obstacles and
/// psoas strengths: the 100-episode figure of agents/README.md, to the printed digit.
#[test]
fn shipped_paper_agent_runs_its_difficulty_2_figure() {
    musclepat::init_threads();
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("agents/paper-seed5");
    let s = musclepat::ddpg::evaluate(&dir, 100).unwrap();
    let d = s.mean_distance.unwrap();
    assert!(
        (d - 11.10).abs() < 0.005 && s.falls == 51,
        "paper-seed5: {d:.3} m, {} falls",
        s.falls
    );
}

/// `agents/paper-seed1`, the best difficulty-2 agent: its 100-episode figure of agents/README.md.
#[test]
fn shipped_paper_seed1_runs_its_difficulty_2_figure() {
    musclepat::init_threads();
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("agents/paper-seed1");
    let s = musclepat::ddpg::evaluate(&dir, 100).unwrap();
    let d = s.mean_distance.unwrap();
    assert!(
        (d - 14.96).abs() < 0.005 && s.falls == 22,
        "paper-seed1: {d:.3} m, {} falls",
        s.falls
    );
}

/// The perturbed-start evaluation (`eval --reset-noise`): each episode starts from its own
/// pose, so a gait is shown on more than one trajectory. agents/README.md gives the figures of
/// 100 episodes; 10 are enough to see the start differ and the gait hold on most of them.
#[test]
fn shipped_quick_agents_survive_perturbed_starts() {
    musclepat::init_threads();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("agents");
    let perturbed = musclepat::run::EvalEnv {
        reset_noise_scale: Some(0.005),
    };
    // The best of ten episodes, against each agent's deterministic 22.33 / 18.07 / 11.65 m.
    for (name, best) in [("quick-seed0", 15.0), ("quick-seed3", 15.0), ("quick-seed4", 10.0)] {
        let s = musclepat::ddpg::evaluate_in(&root.join(name), 10, musclepat::ddpg::EvalActor::Online, &perturbed).unwrap();
        let (mean, max) = (s.mean_distance.unwrap(), s.max_distance.unwrap());
        assert!(s.std_return > 0.0, "{name}: ten perturbed starts, one trajectory");
        assert!(
            mean >= 8.0 && max >= best,
            "{name}: {mean:.2} m mean, {max:.2} m best, {} falls",
            s.falls
        );
    }
    let bad = musclepat::run::EvalEnv {
        reset_noise_scale: Some(-1.0),
    };
    let err = musclepat::ddpg::evaluate_in(&root.join("quick-seed0"), 1, musclepat::ddpg::EvalActor::Online, &bad).unwrap_err();
    assert!(format!("{err:#}").contains("reset_noise_scale"), "{err:#}");
}
