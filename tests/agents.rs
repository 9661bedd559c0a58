//! The shipped agents (`agents/`) reproduce the figures agents/README.md gives.
use std::path::Path;

/// Every shipped `quick` agent (the five seeds of `agents/quick` and the earlier recipe's three)
/// runs its agents/README.md distance without a fall.
#[test]
fn shipped_quick_agents_run_their_distances() {
    musclepat::init_threads();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("agents");
    // Difficulty 0: one deterministic episode, so one evaluation episode is the 100-episode mean.
    let agents = [
        ("quick/seed_0", 13.65),
        ("quick/seed_1", 10.91),
        ("quick/seed_2", 12.30),
        ("quick/seed_3", 12.09),
        ("quick/seed_4", 17.66),
        ("quick-seed0", 22.33),
        ("quick-seed3", 18.07),
        ("quick-seed4", 11.65),
    ];
    for (name, metres) in agents {
        let s = musclepat::ddpg::evaluate(&root.join(name), 1).unwrap();
        let d = s.mean_distance.unwrap();
        assert!((d - metres).abs() < 0.005 && s.falls == 0, "{name}: {d:.3} m, {} falls", s.falls);
    }
}

/// The shipped `paper` agents at difficulty 2, where each episode draws its own obstacles and
/// psoas strengths: the 100-episode figures of agents/README.md, to the printed digit.
/// `paper/seed_S` are the preset's own runs (its config, with the seed) on the rigid physics
/// they were trained on, which their saved configs keep.
#[test]
fn shipped_paper_agents_run_their_difficulty_2_figures() {
    musclepat::init_threads();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("agents");
    let preset = musclepat::presets::train("paper").unwrap();
    for seed in 0..4 {
        let file = root.join(format!("paper/seed_{seed}/config.toml"));
        let saved = musclepat::ddpg::TrainConfig::load_saved(&file).unwrap();
        let mut on_theirs = musclepat::ddpg::TrainConfig { seed, ..preset.clone() };
        on_theirs.runner = musclepat::env::RunnerConfig {
            substeps: preset.runner.substeps,
            fibre_solver: preset.runner.fibre_solver,
            muscle_coupling: preset.runner.muscle_coupling,
            ..musclepat::env::RunnerConfig::rigid_physics()
        };
        on_theirs.runner.difficulty = preset.runner.difficulty;
        on_theirs.runner.observation = preset.runner.observation.clone();
        on_theirs.runner.shaping = preset.runner.shaping.clone();
        on_theirs.runner.max_obstacles = preset.runner.max_obstacles;
        on_theirs.runner.reset_noise_scale = preset.runner.reset_noise_scale;
        assert_eq!(saved, on_theirs, "{}", file.display());
    }
    let agents = [
        ("paper/seed_0", 19.77, 16),
        ("paper/seed_1", 14.21, 40),
        ("paper/seed_2", 14.12, 35),
        ("paper/seed_3", 14.79, 25),
        ("paper-seed5", 11.10, 51),
        ("paper-seed1", 16.31, 37),
    ];
    for (name, metres, falls) in agents {
        let s = musclepat::ddpg::evaluate(&root.join(name), 100).unwrap();
        let d = s.mean_distance.unwrap();
        assert!(
            (d - metres).abs() < 0.005 && s.falls == falls,
            "{name}: {d:.3} m, {} falls",
            s.falls
        );
    }
}

/// The perturbed-start evaluation (`eval --reset-noise`): each episode starts from its own
/// pose, so a gait is shown on more than one trajectory. agents/README.md gives the figures of
/// 100 episodes; 10 are enough to see the start differ and the gait hold on most of them.
#[test]
fn shipped_quick_agents_survive_perturbed_starts() {
    musclepat::init_threads();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("agents");
    let perturbed = musclepat::run::EvalEnv::reset_noise(Some(0.005));
    // The best of ten episodes, against each agent's deterministic distance (the test above).
    let agents = [
        ("quick/seed_0", 10.0),
        ("quick/seed_1", 10.0),
        ("quick/seed_2", 10.0),
        ("quick/seed_3", 10.0),
        ("quick/seed_4", 10.0),
        ("quick-seed0", 15.0),
        ("quick-seed3", 15.0),
        ("quick-seed4", 10.0),
    ];
    for (name, best) in agents {
        let s = musclepat::ddpg::evaluate_in(&root.join(name), 10, musclepat::ddpg::EvalActor::Online, &perturbed).unwrap();
        let (mean, max) = (s.mean_distance.unwrap(), s.max_distance.unwrap());
        assert!(s.std_return > 0.0, "{name}: ten perturbed starts, one trajectory");
        assert!(
            mean >= 8.0 && max >= best,
            "{name}: {mean:.2} m mean, {max:.2} m best, {} falls",
            s.falls
        );
    }
    let bad = musclepat::run::EvalEnv::reset_noise(Some(-1.0));
    let err = musclepat::ddpg::evaluate_in(&root.join("quick-seed0"), 1, musclepat::ddpg::EvalActor::Online, &bad).unwrap_err();
    assert!(format!("{err:#}").contains("reset_noise_scale"), "{err:#}");
    // Other conditions: a difficulty and runner settings, each checked and named.
    let round2 = musclepat::run::EvalEnv {
        difficulty: Some(2),
        sets: vec![
            "runner.max_obstacles=10".into(),
            "runner.left_psoas=glut_max_l".into(),
            "runner.obstacle_radius=osim2017".into(),
        ],
        ..Default::default()
    };
    let r = round2.apply(&musclepat::env::RunnerConfig::default()).unwrap();
    assert_eq!((r.difficulty, r.max_obstacles), (2, 10));
    assert_eq!(
        (r.left_psoas, r.obstacle_radius),
        (musclepat::env::LeftPsoas::GlutMaxL, musclepat::env::ObstacleRadius::Osim2017)
    );
    // The same by name, recorded as such.
    let named = musclepat::run::EvalEnv {
        conditions: Some(musclepat::env::Conditions::Round2),
        ..Default::default()
    };
    assert_eq!(named.apply(&musclepat::env::RunnerConfig::default()).unwrap(), r);
    assert!(musclepat::env::Conditions::Round2.holds(&r));
    assert_eq!(named.record()["conditions"], "round2");
    let s = musclepat::ddpg::evaluate_in(&root.join("paper/seed_0"), 1, musclepat::ddpg::EvalActor::Online, &named).unwrap();
    assert!(s.mean_distance.is_some());
    for (sets, needle) in [
        (vec!["ddpg.gamma=0.5"], "only runner."),
        (vec!["runner.no_such_key=1"], "no_such_key"),
    ] {
        let e = musclepat::run::EvalEnv {
            sets: sets.into_iter().map(String::from).collect(),
            ..Default::default()
        };
        let err = e.apply(&musclepat::env::RunnerConfig::default()).unwrap_err();
        assert!(format!("{err:#}").contains(needle), "{err:#}");
    }
}

/// The shipped pattern agents (`agents/dqn-paper/seed_S`, one per `agents/paper` source, and
/// `agents/dqn-merged` over the four sources' merged library), final and kept weights: their
/// first 10 difficulty-2 episodes give the distances of their committed 100-episode
/// `eval.json` (the same evaluation seeds), and agents/README.md prints that file's figures.
#[test]
fn shipped_pattern_agents_reproduce_their_eval_json() {
    musclepat::init_threads();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("agents/README.md")).unwrap();
    let names = [
        "dqn-paper/seed_0",
        "dqn-paper/seed_1",
        "dqn-paper/seed_2",
        "dqn-paper/seed_3",
        "dqn-merged",
    ];
    for name in names {
        // The config names its library relative to the repository root, where the README's
        // commands run and cargo runs its tests.
        reproduces_eval_json(root, name, &readme, None);
    }
}

/// The pattern agent taught by `agents/opensim-race/seed_1` (`agents/dqn-race/seed_0`: its
/// advantage fitted to the teacher, then DQfD's margin; docs/lab/2026-12-pattern-agents.md,
/// section 9): the config names the teacher, the library and the fit, and its round-2 figures.
#[test]
fn shipped_race_pattern_agent_reproduces_its_round2_eval_json() {
    musclepat::init_threads();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("agents/README.md")).unwrap();
    let name = "dqn-race/seed_0";
    let cfg = musclepat::dqn::DqnTrainConfig::load_saved(&root.join("agents").join(name).join("config.toml")).unwrap();
    assert_eq!(cfg.demo.as_deref(), Some(Path::new("agents/opensim-race/seed_1/best")));
    assert_eq!(cfg.library.as_deref(), Some(Path::new("agents/dqn-race/seed_0/library.json")));
    assert!(cfg.init_critic.is_none() && cfg.dqn.advantage_fit == 20_000 && cfg.dqn.branch_advantage);
    let teacher = musclepat::agent::open_agent(&root.join("agents/opensim-race/seed_1/best"), false).unwrap();
    cfg.runner
        .check_same_physics(&teacher.env().runner, Path::new("agents/opensim-race/seed_1/best/config.toml"))
        .unwrap();
    reproduces_eval_json(root, name, &readme, Some(musclepat::env::Conditions::Round2));
}

/// `eval --action-repeat` and `harvest --action-repeat`: an agent evaluated or harvested at
/// another decision interval does what a copy whose `config.toml` says that interval does,
/// and the interval is recorded (the eval JSON's `action_repeat`, the library's provenance).
#[test]
fn another_action_repeat_is_the_agent_with_that_repeat() {
    musclepat::init_threads();
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("agents/quick/seed_1");
    let dir = tempfile::tempdir().unwrap();
    let copy = dir.path().join("ar2");
    std::fs::create_dir_all(copy.join("checkpoint")).unwrap();
    std::fs::copy(src.join("checkpoint/model.safetensors"), copy.join("checkpoint/model.safetensors")).unwrap();
    let cfg = std::fs::read_to_string(src.join("config.toml")).unwrap();
    assert!(cfg.contains("action_repeat = 4\n"), "the quick recipe decides every 4 steps");
    std::fs::write(copy.join("config.toml"), cfg.replace("action_repeat = 4\n", "action_repeat = 2\n")).unwrap();
    let at2 = musclepat::run::EvalEnv {
        reset_noise_scale: Some(0.005),
        action_repeat: Some(2),
        ..Default::default()
    };
    let online = musclepat::ddpg::EvalActor::Online;
    let a = musclepat::ddpg::evaluate_in(&src, 3, online, &at2).unwrap();
    let b = musclepat::ddpg::evaluate_in(&copy, 3, online, &musclepat::run::EvalEnv::reset_noise(Some(0.005))).unwrap();
    let c = musclepat::ddpg::evaluate_in(&src, 3, online, &musclepat::run::EvalEnv::reset_noise(Some(0.005))).unwrap();
    assert_eq!(a.episode_scores, b.episode_scores);
    assert_ne!(a.episode_scores, c.episode_scores, "the repeat reached the env");
    assert_eq!(at2.record()["action_repeat"], 2);
    let zero = musclepat::run::EvalEnv {
        action_repeat: Some(0),
        ..Default::default()
    };
    let err = musclepat::ddpg::evaluate_in(&src, 1, online, &zero).unwrap_err();
    assert!(format!("{err:#}").contains("action_repeat = 0"), "{err:#}");
    // The harvest: the same counts, the repeat in the provenance.
    let h = |dir: &Path, repeat| {
        let cfg = musclepat::harvest::HarvestConfig {
            episodes: 2,
            threads: Some(1),
            reset_noise_scale: Some(0.005),
            action_repeat: repeat,
            ..Default::default()
        };
        musclepat::harvest::harvest_runs(&[dir.to_path_buf()], &cfg, musclepat::agent::DOOR)
            .unwrap()
            .library
    };
    let (la, lb) = (h(&src, Some(2)), h(&copy, None));
    let counts = |l: &musclepat::harvest::PatternLibrary| l.patterns().iter().map(|p| (p.bits(), l.count(p))).collect::<Vec<_>>();
    assert_eq!(counts(&la), counts(&lb));
    assert!(la.total_steps() > 0);
    let repeats: Vec<Option<usize>> = la.sources().values().map(|s| s.action_repeat).collect();
    assert_eq!(repeats, vec![Some(2)]);
}

/// Replays the first 10 episodes of an agent's committed 100-episode `eval.json` (final
/// weights) and `best/eval.json` (kept weights), under `conditions` when the files were
/// evaluated under them, and finds each file's mean and falls in agents/README.md.
fn reproduces_eval_json(root: &Path, name: &str, readme: &str, conditions: Option<musclepat::env::Conditions>) {
    let dir = root.join("agents").join(name);
    for best in [false, true] {
        let file = if best { dir.join("best/eval.json") } else { dir.join("eval.json") };
        let saved: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
        assert_eq!(saved["conditions"].as_str(), conditions.map(|c| c.name()), "{}", file.display());
        let scores: Vec<f64> = saved["episode_scores"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!((scores.len(), saved["episodes"].as_u64()), (100, Some(100)), "{}", file.display());
        let opts = musclepat::evaluate::EvalOptions {
            episodes: 10,
            best,
            env: musclepat::run::EvalEnv {
                conditions,
                ..Default::default()
            },
            ..Default::default()
        };
        let (_, s) = musclepat::evaluate::evaluate(&dir, &opts).unwrap();
        for (i, (got, want)) in s.episode_scores.iter().zip(&scores).enumerate() {
            assert!(
                (got - want).abs() < 1e-4,
                "{name} (best: {best}) episode {i}: {got} m, eval.json {want} m"
            );
        }
        let row = format!(
            "{:.2} m, {} falls",
            saved["mean_distance"].as_f64().unwrap(),
            saved["falls"].as_u64().unwrap()
        );
        assert!(readme.contains(&row), "agents/README.md lacks {name}'s {row} (best: {best})");
    }
}

/// The shipped DDPG sprinters (`agents/sprint-ddpg/seed_S`): the `sprint` preset's own runs (its
/// config, with the seed, on the physics of 2026-12-24), and their round-2 figures.
#[test]
fn shipped_ddpg_sprinters_reproduce_their_round2_eval_json() {
    musclepat::init_threads();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("agents/README.md")).unwrap();
    let preset = musclepat::presets::train("sprint").unwrap();
    for seed in 0..4 {
        let name = format!("sprint-ddpg/seed_{seed}");
        for file in [format!("{name}/config.toml"), format!("{name}/best/config.toml")] {
            let saved = musclepat::ddpg::TrainConfig::load_saved(&root.join("agents").join(&file)).unwrap();
            let mut want = musclepat::ddpg::TrainConfig { seed, ..preset.clone() };
            want.runner = want.runner.on_physics_of_2026_12_24();
            assert_eq!(saved, want, "{file}");
        }
        reproduces_eval_json(root, &name, &readme, Some(musclepat::env::Conditions::Round2));
    }
}

/// Shipped PPO agents `agents/{folder}/seed_0..3`: each config (final and kept) is `preset`'s
/// with the seed, `init_from(seed)`, one thread and the physics of 2026-12-24, and each replays
/// its round-2 figures.
fn shipped_ppo_runs_reproduce_their_round2_eval_json(folder: &str, preset: &str, init_from: impl Fn(u64) -> Option<std::path::PathBuf>) {
    musclepat::init_threads();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("agents/README.md")).unwrap();
    let preset = musclepat::presets::ppo(preset).unwrap();
    for seed in 0..4 {
        let name = format!("{folder}/seed_{seed}");
        for file in [format!("{name}/config.toml"), format!("{name}/best/config.toml")] {
            let saved = musclepat::ppo::PpoTrainConfig::load_saved(&root.join("agents").join(&file)).unwrap();
            let mut want = musclepat::ppo::PpoTrainConfig {
                seed,
                init_from: init_from(seed),
                ..preset.clone()
            };
            want.ppo.threads = 1;
            want.runner = before_the_opensim_recipe(want.runner).on_physics_of_2026_12_24();
            assert_eq!(saved, want, "{file}");
        }
        reproduces_eval_json(root, &name, &readme, Some(musclepat::env::Conditions::Round2));
    }
}

/// The shipped Bernoulli PPO agents (`agents/ppo-bernoulli/seed_S`): the `ppo-runner` preset's
/// own runs (its config with the seed, trained on one thread each), and their round-2 figures.
#[test]
fn shipped_ppo_agents_reproduce_their_round2_eval_json() {
    shipped_ppo_runs_reproduce_their_round2_eval_json("ppo-bernoulli", "ppo-runner", |_| None);
}

/// The shipped PPO racers (`agents/ppo-race/seed_S`): the `ppo-race` preset's second stages
/// from `agents/ppo-bernoulli/seed_S/best` (its config with the seed, the source and one
/// thread), and their round-2 figures.
#[test]
fn shipped_ppo_racers_reproduce_their_round2_eval_json() {
    shipped_ppo_runs_reproduce_their_round2_eval_json("ppo-race", "ppo-race", |seed| {
        Some(format!("agents/ppo-bernoulli/seed_{seed}/best").into())
    });
}

/// The shipped sprinters (`agents/sprint/seed_S`): the `ppo-sprint` preset's third stages from
/// `agents/ppo-race/seed_S/best` (its config with the seed, the source and one thread), and
/// their round-2 figures.
#[test]
fn shipped_sprinters_reproduce_their_round2_eval_json() {
    shipped_ppo_runs_reproduce_their_round2_eval_json("sprint", "ppo-sprint", |seed| {
        Some(format!("agents/ppo-race/seed_{seed}/best").into())
    });
}

/// The sprinters trained with the obstacles felt (`agents/sprint-felt/seed_S`): the
/// `ppo-sprint` preset's third stages under round 2's conditions (the 2017 quirks on, one
/// thread) from `runs/v3-race/seed_S/best` (the `ppo-race` stage from `ppo-runner`; the chain is
/// in agents/README.md), and their round-2 figures.
#[test]
fn shipped_felt_sprinters_reproduce_their_round2_eval_json() {
    musclepat::init_threads();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("agents/README.md")).unwrap();
    let preset = musclepat::presets::ppo("ppo-sprint").unwrap();
    for seed in FELT_SPRINTERS {
        let name = format!("sprint-felt/seed_{seed}");
        for file in [format!("{name}/config.toml"), format!("{name}/best/config.toml")] {
            let saved = musclepat::ppo::PpoTrainConfig::load_saved(&root.join("agents").join(&file)).unwrap();
            let mut want = musclepat::ppo::PpoTrainConfig {
                seed,
                init_from: Some(format!("runs/v3-race/seed_{seed}/best").into()),
                ..preset.clone()
            };
            want.ppo.threads = 1;
            want.runner = musclepat::env::Conditions::Round2.apply(&before_the_opensim_recipe(want.runner));
            // Trained before Simbody's foot release was the default.
            want.runner.foot_release = musclepat::env::runner::FootRelease::PerSphere;
            assert_eq!(saved, want, "{file}");
        }
        reproduces_eval_json(root, &name, &readme, Some(musclepat::env::Conditions::Round2));
    }
}

/// A PPO preset's runner table as it was before the presets took the recipe that runs in
/// OpenSim (2026-12-25): one substep, no release charge, neither 2017 quirk; every PPO agent
/// shipped before `agents/opensim-runner` trained from it.
fn before_the_opensim_recipe(runner: musclepat::env::RunnerConfig) -> musclepat::env::RunnerConfig {
    let default = musclepat::env::RunnerConfig::default();
    let mut r = musclepat::env::RunnerConfig {
        substeps: 1,
        left_psoas: default.left_psoas,
        obstacle_radius: default.obstacle_radius,
        ..runner
    };
    r.shaping.release_rebound = 0.0;
    r
}

/// The seeds of `agents/sprint-felt`.
const FELT_SPRINTERS: [u64; 2] = [0, 1];

/// The runners trained off the release chatter (docs/opensim.md, "Trained off the chatter"):
/// `agents/opensim-runner/seed_1`, the `ppo-runner` preset (round 2's conditions, 2 substeps,
/// each release rebound charged) on one thread, then `agents/opensim-race/seed_1` and
/// `agents/opensim-sprint/seed_1`, the `ppo-race` and `ppo-sprint` presets' later stages; their
/// round-2 figures.
#[test]
fn shipped_opensim_runners_reproduce_their_round2_eval_json() {
    musclepat::init_threads();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("agents/README.md")).unwrap();
    for (name, preset, init_from) in [
        ("opensim-runner/seed_1", "ppo-runner", None),
        ("opensim-race/seed_1", "ppo-race", Some("runs/v5-runner/seed_1/best")),
        ("opensim-sprint/seed_1", "ppo-sprint", Some("runs/v5-race/seed_1/best")),
    ] {
        let preset = musclepat::presets::ppo(preset).unwrap();
        for file in [format!("{name}/config.toml"), format!("{name}/best/config.toml")] {
            let saved = musclepat::ppo::PpoTrainConfig::load_saved(&root.join("agents").join(&file)).unwrap();
            let mut want = musclepat::ppo::PpoTrainConfig {
                seed: 1,
                init_from: init_from.map(Into::into),
                ..preset.clone()
            };
            want.ppo.threads = 1;
            // The preset's own recipe since; `--conditions round2` changed nothing more.
            assert_eq!(musclepat::env::Conditions::Round2.apply(&want.runner), want.runner);
            assert_eq!(saved, want, "{file}");
        }
        reproduces_eval_json(root, name, &readme, Some(musclepat::env::Conditions::Round2));
    }
}
