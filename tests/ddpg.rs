//! DDPG: real learning at small scale, bit-for-bit determinism and resume, clear errors.
use musclepat::ddpg::{self, TrainConfig};
use musclepat::env::RunnerConfig;
use musclepat::run::tensorboard::{EVENT_FILE, read_scalars};

fn small(seed: u64, steps: u64) -> TrainConfig {
    let mut c = TrainConfig::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("presets/pendulum.toml")).unwrap();
    c.seed = seed;
    c.total_steps = steps;
    c.checkpoint_every = 1000;
    c
}

/// The error a config's training stops with at once (a fresh folder).
fn refused(cfg: &TrainConfig) -> String {
    ddpg::train(cfg, tempfile::tempdir().unwrap().path(), false, false)
        .unwrap_err()
        .to_string()
}

fn file(p: &std::path::Path) -> Vec<u8> {
    std::fs::read(p).unwrap()
}

#[test]
fn learns_pendulum_at_small_scale() {
    musclepat::init_threads();
    let dir = tempfile::tempdir().unwrap();
    let cfg = small(1, 8000);
    ddpg::train(&cfg, dir.path(), false, false).unwrap();
    let s = ddpg::evaluate(dir.path(), 5).unwrap();
    // A random policy scores about -1200; a swing-up policy better than -400.
    assert!(s.mean_return > -400.0, "eval mean return {} after 8k steps", s.mean_return);
    let log = std::fs::read_to_string(dir.path().join("train.csv")).unwrap();
    assert!(log.starts_with(ddpg::train::CSV_HEADER));
    assert_eq!(log.lines().count(), 1 + 40);
    let sat = s.saturation.expect("DDPG evaluation reports saturation");
    assert!((0.0..=1.0).contains(&sat), "saturation {sat}");
    // The Polyak-averaged target actor is another network (it lags ~1/tau updates) that has
    // learned the swing-up too.
    let t = ddpg::evaluate_in(dir.path(), 5, ddpg::EvalActor::Target, &musclepat::run::EvalEnv::default()).unwrap();
    assert_ne!(t.mean_return, s.mean_return);
    assert!(t.mean_return > -400.0, "target actor's eval mean return {}", t.mean_return);
}

/// Validation keeps the best weights as an agent folder of their own, and its score is the
/// best row of `validation.csv`.
#[test]
fn validation_keeps_the_best_weights() {
    musclepat::init_threads();
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = small(2, 6000);
    cfg.eval_every = 1500;
    cfg.eval_episodes = 2;
    ddpg::train(&cfg, dir.path(), false, false).unwrap();
    let log = std::fs::read_to_string(dir.path().join("validation.csv")).unwrap();
    let rows: Vec<(u64, f64)> = log
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].parse().unwrap(), f[1].parse().unwrap())
        })
        .collect();
    assert_eq!(rows.len(), 4, "{log}");
    let best = rows.iter().map(|r| r.1).fold(f64::MIN, f64::max);
    let score: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join("best/score.json")).unwrap()).unwrap();
    assert!((score["score"].as_f64().unwrap() - best).abs() < 1e-4, "{score} vs {best}");
    // best/ is an agent folder: evaluate it directly, or through evaluate_best.
    let a = ddpg::evaluate(&dir.path().join("best"), 2).unwrap();
    let b = ddpg::evaluate_best(dir.path(), 2).unwrap();
    assert_eq!(a.mean_return, b.mean_return);
    let err = ddpg::evaluate_best(&dir.path().join("best"), 1).unwrap_err().to_string();
    assert!(err.contains("no best weights"), "{err}");
}

fn quick_preset() -> TrainConfig {
    TrainConfig::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("presets/quick.toml")).unwrap()
}

/// The runner's learning aids reach the learner: features and the frame stack size the
/// networks, the shaping is learned from and logged apart from the true return (1 per second
/// alive, nothing else here).
#[test]
fn runner_shaping_is_learned_from_and_logged_apart() {
    musclepat::init_threads();
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = quick_preset();
    cfg.total_steps = 1500;
    cfg.ddpg.learning_starts = 500;
    cfg.runner.shaping = musclepat::env::runner::Shaping {
        alive: 1.0,
        ..Default::default()
    };
    ddpg::train(&cfg, dir.path(), false, false).unwrap();
    let (agent, _) = ddpg::train::load_agent(dir.path()).unwrap();
    assert_eq!(cfg.runner.observation.history, 1, "the quick preset stacks one earlier frame");
    assert_eq!(agent.actor.in_dim(), 2 * musclepat::env::runner::features::FRAME_SIZE);
    let mut rd = csv::Reader::from_path(dir.path().join("train.csv")).unwrap();
    let mut rows = 0;
    for r in rd.deserialize::<std::collections::HashMap<String, String>>() {
        let r = r.unwrap();
        let f = |k: &str| r[k].parse::<f64>().unwrap();
        let (len, diff) = (f("length"), f("shaped_return") - f("return"));
        // 0.01 per env step alive; the last repeat of 4 may stop early at a fall.
        assert!(
            diff >= 0.01 * (4.0 * (len - 1.0) + 1.0) - 1e-4 && diff <= 0.04 * len + 1e-4,
            "len {len}, shaping {diff}"
        );
        rows += 1;
    }
    assert!(rows > 5);
}

/// A stall ends a training episode that has not advanced `min_distance` in `window`
/// decisions as a termination; a non-finite threshold is an error naming the field.
#[test]
fn a_stalled_training_episode_ends_as_a_termination() {
    musclepat::init_threads();
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = quick_preset();
    cfg.total_steps = 600;
    cfg.ddpg.learning_starts = 10_000; // uniform-random actions: no gait, so every window stalls
    cfg.restart = Default::default();
    cfg.stall = musclepat::run::StallConfig {
        window: 20,
        min_distance: 0.5,
    };
    ddpg::train(&cfg, dir.path(), false, false).unwrap();
    let mut rd = csv::Reader::from_path(dir.path().join("train.csv")).unwrap();
    let rows: Vec<std::collections::HashMap<String, String>> = rd.deserialize().map(|r| r.unwrap()).collect();
    assert!(rows.len() >= 600 / 20 - 1, "{} episodes", rows.len());
    for r in &rows {
        let len: u64 = r["length"].parse().unwrap();
        assert!(len <= 20, "an episode of {len} decisions outlived its first stall check");
        if len == 20 {
            assert_eq!(r["terminated"], "1");
        }
    }
    assert!(rows.iter().filter(|r| r["length"] == "20").count() >= rows.len() / 2);
    cfg.stall.min_distance = f64::INFINITY;
    let err = ddpg::train(&cfg, tempfile::tempdir().unwrap().path(), false, false).unwrap_err();
    assert!(format!("{err:#}").contains("stall.min_distance"), "{err:#}");
}

/// `mirror_replay` stores each decision twice, the second time as its mirror image, with
/// the same reward and end; n-step windows are built for each image apart.
#[test]
fn mirror_replay_stores_each_transition_and_its_mirror_image() {
    musclepat::init_threads();
    for n_step in [1, 3] {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = quick_preset();
        cfg.total_steps = 400;
        cfg.eval_every = 0;
        cfg.restart = Default::default();
        cfg.ddpg.mirror_replay = true;
        cfg.ddpg.n_step = n_step;
        ddpg::train(&cfg, dir.path(), false, false).unwrap();
        let t = candle_core::safetensors::load(dir.path().join("checkpoint/replay.safetensors"), &candle_core::Device::Cpu).unwrap();
        let obs: Vec<Vec<f32>> = t["obs"].to_vec2().unwrap();
        let next: Vec<Vec<f32>> = t["next_obs"].to_vec2().unwrap();
        let act: Vec<Vec<f32>> = t["act"].to_vec2().unwrap();
        let rew: Vec<f32> = t["rew"].to_vec1().unwrap();
        let done: Vec<f32> = t["done"].to_vec1().unwrap();
        let (_, env) = ddpg::train::agent_for(&cfg).unwrap();
        let m = musclepat::env::Env::mirror(&env).unwrap();
        // An episode stores all its decisions when it ends in a fall, all but the last
        // n_step - 1 when the run's end cuts it.
        let log = std::fs::read_to_string(dir.path().join("train.csv")).unwrap();
        let stored: usize = log
            .lines()
            .skip(1)
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                let len: usize = f[3].parse().unwrap();
                if f[4] == "1" { len } else { len.saturating_sub(n_step - 1) }
            })
            .sum();
        assert_eq!(obs.len(), 2 * stored, "n_step {n_step}");
        // Originals and images are interleaved as their windows complete: find each row's image.
        for i in 0..obs.len() {
            let (o, a, x) = (m.obs(&obs[i]), m.act(&act[i]), m.obs(&next[i]));
            let found = (0..obs.len()).any(|j| obs[j] == o && act[j] == a && next[j] == x && rew[j] == rew[i] && done[j] == done[i]);
            assert!(found, "n_step {n_step}: row {i} has no mirror image in the replay");
        }
    }
}

/// The `quick` preset learns a gait on every seed (docs/locomotion.md): seeds 0-4's
/// validation-kept weights run at least 10 m in 10 s at difficulty 0, and at least 8 m on
/// average from 100 perturbed starts (600k decisions per seed, 4-10 minutes each on one core
/// depending on the machine; one seed per core, 15-30 minutes in all).
/// `cargo test --release -- --ignored quick_preset_learns_a_gait_on_every_seed`
#[test]
#[ignore]
fn quick_preset_learns_a_gait_on_every_seed() {
    musclepat::init_threads();
    let dir = tempfile::tempdir().unwrap();
    let seeds = [0, 1, 2, 3, 4];
    ddpg::train_many(&quick_preset(), &seeds, dir.path(), false, false).unwrap();
    let perturbed = musclepat::run::EvalEnv::reset_noise(Some(0.005));
    for seed in seeds {
        let best = dir.path().join(format!("seed_{seed}/best"));
        let d = ddpg::evaluate(&best, 1).unwrap().mean_distance.unwrap();
        assert!(d >= 10.0, "quick preset seed {seed}: {d:.2} m");
        let p = ddpg::evaluate_in(&best, 100, ddpg::EvalActor::Online, &perturbed)
            .unwrap()
            .mean_distance
            .unwrap();
        assert!(p >= 8.0, "quick preset seed {seed}: {p:.2} m from perturbed starts");
    }
}

#[test]
fn same_seed_same_weights_and_resume_is_bit_for_bit() {
    resume_is_bit_for_bit(small(3, 2400));
}

fn td3(mut cfg: TrainConfig) -> TrainConfig {
    cfg.ddpg.twin_critics = true;
    cfg.ddpg.target_noise = 0.2;
    cfg.ddpg.policy_delay = 2;
    cfg
}

/// TD3's switches (twin critics, target smoothing, policy delay) learn the swing-up, resume
/// bit for bit (the second critic, its optimizer and the smoothing noise's RNG are in the
/// checkpoint), and a DDPG checkpoint is not silently loaded into a TD3 agent.
#[test]
fn td3_learns_pendulum_and_resumes_bit_for_bit() {
    musclepat::init_threads();
    let dir = tempfile::tempdir().unwrap();
    let cfg = td3(small(1, 8000));
    ddpg::train(&cfg, dir.path(), false, false).unwrap();
    let s = ddpg::evaluate(dir.path(), 5).unwrap();
    assert!(s.mean_return > -400.0, "TD3 eval mean return {} after 8k steps", s.mean_return);
    let plain = tempfile::tempdir().unwrap();
    ddpg::train(&small(0, 300), plain.path(), false, false).unwrap();
    let (mut agent, _) = ddpg::train::agent_for(&cfg).unwrap();
    let err = agent
        .load(&plain.path().join("checkpoint/model.safetensors"), true)
        .unwrap_err()
        .to_string();
    assert!(err.contains("critic2"), "{err}");
    resume_is_bit_for_bit(td3(small(3, 2400)));
}

/// n-step returns learn the swing-up, store one transition per decision except the last
/// `n_step - 1` of each time-limited episode, and resume bit for bit (checkpoints fall
/// between episodes, where no window is open).
#[test]
fn n_step_returns_learn_pendulum_and_resume_bit_for_bit() {
    musclepat::init_threads();
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = small(1, 8000);
    cfg.ddpg.n_step = 3;
    ddpg::train(&cfg, dir.path(), false, false).unwrap();
    let s = ddpg::evaluate(dir.path(), 5).unwrap();
    assert!(s.mean_return > -400.0, "3-step eval mean return {} after 8k steps", s.mean_return);
    // 40 episodes of 200 decisions, each ending at the time limit.
    let replay = musclepat::run::ReplayBuffer::load(&dir.path().join("checkpoint/replay.safetensors"), 3, 1).unwrap();
    assert_eq!(replay.len(), 40 * (200 - 2));
    let mut resumed = small(3, 2400);
    resumed.ddpg.n_step = 3;
    resume_is_bit_for_bit(resumed);
    cfg.ddpg.n_step = 0;
    let err = refused(&cfg);
    assert!(err.contains("ddpg.n_step"), "{err}");
}

/// Prioritized replay (`ddpg.per_alpha`) learns the swing-up on both update paths (the dense
/// one and candle's autograd), saves its priorities with the replay and resumes bit for bit,
/// and a bad exponent is refused by name.
#[test]
fn prioritized_replay_learns_pendulum_and_resumes_bit_for_bit() {
    musclepat::init_threads();
    let per = |mut c: TrainConfig| {
        c.ddpg.per_alpha = 0.6;
        c
    };
    for candle in [false, true] {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = per(small(1, 8000));
        cfg.ddpg.candle_autograd = candle;
        ddpg::train(&cfg, dir.path(), false, false).unwrap();
        let s = ddpg::evaluate(dir.path(), 5).unwrap();
        assert!(
            s.mean_return > -400.0,
            "prioritized (candle: {candle}) eval mean return {} after 8k steps",
            s.mean_return
        );
        let replay = musclepat::run::ReplayBuffer::load(&dir.path().join("checkpoint/replay.safetensors"), 3, 1).unwrap();
        assert_eq!(replay.priority_alpha(), Some(0.6));
    }
    resume_is_bit_for_bit(per(small(3, 2400)));
    let mut bad = small(0, 300);
    bad.ddpg.per_alpha = 1.5;
    let err = refused(&bad);
    assert!(err.contains("ddpg.per_alpha"), "{err}");
}

/// Bootstrapped heads (`ddpg.heads`, THU-JGeek's DB-DDPG) learn the swing-up, save every
/// head with the agent and resume bit for bit; a file of three heads does not load into a
/// one-head agent, and the combination with prioritized replay is refused by name.
#[test]
fn bootstrapped_heads_learn_pendulum_and_resume_bit_for_bit() {
    musclepat::init_threads();
    let heads = |mut c: TrainConfig| {
        c.ddpg.heads = 3;
        c
    };
    let dir = tempfile::tempdir().unwrap();
    ddpg::train(&heads(small(1, 8000)), dir.path(), false, false).unwrap();
    let s = ddpg::evaluate(dir.path(), 5).unwrap();
    assert!(
        s.mean_return > -400.0,
        "three heads: eval mean return {} after 8k steps",
        s.mean_return
    );
    let saved = std::fs::read_to_string(dir.path().join("config.toml")).unwrap();
    assert!(saved.contains("heads = 3"), "{saved}");
    let model = dir.path().join("checkpoint/model.safetensors");
    let (mut agent, _) = ddpg::train::agent_for(&heads(small(1, 8000))).unwrap();
    agent.load(&model, true).unwrap();
    assert_eq!(agent.head_count(), 3);
    let (mut single, _) = ddpg::train::agent_for(&small(1, 8000)).unwrap();
    let err = single.load(&model, false).unwrap_err().to_string();
    assert!(err.contains("bootstrapped heads"), "{err}");
    resume_is_bit_for_bit(heads(small(3, 2400)));
    let mut bad = heads(small(0, 300));
    bad.ddpg.per_alpha = 0.6;
    let err = refused(&bad);
    assert!(err.contains("ddpg.heads") && err.contains("ddpg.per_alpha"), "{err}");
}

/// A finished run trains on when resumed with a larger `total_steps` (SB3's `learn(...,
/// reset_num_timesteps=False)`); its first steps keep their bytes, and a total below the
/// checkpoint is refused by name.
#[test]
fn a_resume_with_more_total_steps_extends_a_finished_run() {
    musclepat::init_threads();
    let dir = tempfile::tempdir().unwrap();
    let short = small(2, 1200);
    ddpg::train(&short, dir.path(), false, false).unwrap();
    let first = std::fs::read_to_string(dir.path().join("train.csv")).unwrap();
    let longer = TrainConfig {
        total_steps: 2400,
        ..short.clone()
    };
    let s = ddpg::train(&longer, dir.path(), true, false).unwrap();
    assert_eq!(s.steps, 2400);
    let log = std::fs::read_to_string(dir.path().join("train.csv")).unwrap();
    assert_eq!(log.lines().count(), 1 + 12, "pendulum's 200-step episodes to 2400 steps");
    let key = |l: &str| l.split(',').take(7).collect::<Vec<_>>().join(",");
    assert!(first.lines().map(key).eq(log.lines().take(first.lines().count()).map(key)));
    let saved = std::fs::read_to_string(dir.path().join("config.toml")).unwrap();
    assert!(saved.contains("total_steps = 2400"), "{saved}");
    let err = ddpg::train(&short, dir.path(), true, false).unwrap_err().to_string();
    assert!(err.contains("total_steps = 1200") && err.contains("2400"), "{err}");
}

fn resume_is_bit_for_bit(cfg: TrainConfig) {
    musclepat::init_threads();
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    ddpg::train(&cfg, a.path(), false, false).unwrap();
    // b: stop at 1200 steps (a checkpoint), then resume to 2400 with the full config.
    let half = TrainConfig {
        total_steps: 1200,
        ..cfg.clone()
    };
    ddpg::train(&half, b.path(), false, false).unwrap();
    std::fs::write(b.path().join("config.toml"), toml::to_string_pretty(&cfg).unwrap()).unwrap();
    ddpg::train(&cfg, b.path(), true, false).unwrap();
    let m = |d: &std::path::Path| d.join("checkpoint/model.safetensors");
    assert_eq!(
        file(&m(a.path())),
        file(&m(b.path())),
        "resumed weights differ from an uninterrupted run"
    );
    let r = |d: &std::path::Path| d.join("checkpoint/replay.safetensors");
    assert_eq!(file(&r(a.path())), file(&r(b.path())));
    let rows = |d: &std::path::Path| {
        std::fs::read_to_string(d.join("train.csv"))
            .unwrap()
            .lines()
            .map(|l| l.split(',').take(7).collect::<Vec<_>>().join(","))
            .collect::<Vec<_>>()
    };
    assert_eq!(rows(a.path()), rows(b.path()));
    // The event file: the same scalars at the same steps, none twice (SPS is wall-clock).
    let events = |d: &std::path::Path| {
        read_scalars(&d.join(EVENT_FILE))
            .unwrap()
            .into_iter()
            .filter(|s| s.tag != "charts/SPS")
            .map(|s| (s.tag, s.step, s.value))
            .collect::<Vec<_>>()
    };
    assert_eq!(events(a.path()), events(b.path()));
}

/// The TensorBoard event file beside `train.csv`: each column under CleanRL's tag with one
/// point per row and the row's value, validation under `eval/` at its steps; off, no file.
#[test]
fn the_event_file_holds_train_csv_and_validation() {
    musclepat::init_threads();
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = small(0, 1400);
    cfg.eval_every = 400;
    cfg.eval_episodes = 1;
    ddpg::train(&cfg, dir.path(), false, false).unwrap();
    let scalars = read_scalars(&dir.path().join(EVENT_FILE)).unwrap();
    let series = |tag: &str| {
        scalars
            .iter()
            .filter(|s| s.tag == tag)
            .map(|s| (s.step, s.value))
            .collect::<Vec<_>>()
    };
    let column = |file: &str, col: &str| {
        let text = std::fs::read_to_string(dir.path().join(file)).unwrap();
        let mut lines = text.lines();
        let i = lines.next().unwrap().split(',').position(|c| c == col).unwrap();
        lines
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                (f[0].parse::<i64>().unwrap(), f[i].parse::<f32>().unwrap())
            })
            .filter(|(_, v)| v.is_finite())
            .collect::<Vec<_>>()
    };
    for (col, tag) in [
        ("return", "charts/episodic_return"),
        ("length", "charts/episodic_length"),
        ("qf_loss", "losses/qf_loss"),
    ] {
        let want = column("train.csv", col);
        // 7 episodes of 200 steps; the loss from the first update (learning_starts = 1000).
        assert_eq!(want.len(), if col == "qf_loss" { 2 } else { 7 }, "{col}");
        assert_eq!(series(tag), want, "{tag}");
    }
    assert_eq!(series("charts/SPS").len(), 7);
    assert_eq!(series("eval/mean_return"), column("validation.csv", "mean_return"));
    assert_eq!(series("eval/mean_return").len(), 3);
    assert_eq!(series("eval/falls").len(), 3);
    let off = tempfile::tempdir().unwrap();
    cfg.tensorboard = false;
    ddpg::train(&cfg, off.path(), false, false).unwrap();
    assert!(!off.path().join(EVENT_FILE).exists());
    // A new run without the file, in the folder of one with it, leaves no stale file.
    ddpg::train(&cfg, dir.path(), false, false).unwrap();
    assert!(!dir.path().join(EVENT_FILE).exists());
    assert!(!std::fs::read_to_string(off.path().join("config.toml")).unwrap().is_empty());
}

#[test]
fn checkpoint_shape_mismatch_names_the_tensor() {
    musclepat::init_threads();
    let dir = tempfile::tempdir().unwrap();
    let cfg = small(0, 300);
    ddpg::train(&cfg, dir.path(), false, false).unwrap();
    let mut other = cfg.clone();
    other.ddpg.actor_hidden = vec![32, 32];
    let (mut agent, _) = ddpg::train::agent_for(&other).unwrap();
    let err = agent
        .load(&dir.path().join("checkpoint/model.safetensors"), true)
        .unwrap_err()
        .to_string();
    assert!(err.contains("actor.l0.w") && err.contains("shape"), "{err}");
    let err = ddpg::evaluate(&dir.path().join("missing"), 1).unwrap_err().to_string();
    assert!(err.contains("config.toml"), "{err}");
}

#[test]
fn malformed_config_and_overrides_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.toml");
    std::fs::write(&p, "env = \"pendulum\"\n[ddpg]\nactor_lr = \"fast\"\n").unwrap();
    let err = format!("{:#}", TrainConfig::load(&p).unwrap_err());
    assert!(err.contains("bad.toml") && err.contains("actor_lr"), "{err}");
    let c = TrainConfig::default();
    assert!(c.with_overrides(&["ddpg.nope=1".into()]).is_err());
    let c2 = c
        .with_overrides(&["ddpg.actor_lr=3e-4".into(), "runner.difficulty=2".into()])
        .unwrap();
    assert_eq!(c2.ddpg.actor_lr, 3e-4);
    assert_eq!(
        c2.runner,
        RunnerConfig {
            difficulty: 2,
            ..Default::default()
        }
    );
}

/// A run folder saved before `fibre_solver` or `muscle_coupling` existed ran on the regula
/// falsi and held tension: it loads with that physics (so evaluating or resuming it stays on
/// its own integrator), while a saved config that names its physics, and a hand-written config
/// that leaves it out, get what they say and the defaults.
#[test]
fn saved_configs_that_predate_a_physics_setting_load_with_the_physics_they_ran_on() {
    use musclepat::env::{FibreSolver, MuscleCoupling};
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("config.toml");
    let mut table: toml::Table = toml::from_str(&toml::to_string_pretty(&TrainConfig::default()).unwrap()).unwrap();
    let runner = table["runner"].as_table_mut().unwrap();
    // A config of that age predates the 2017 dynamics' settings too.
    for key in [
        "fibre_solver",
        "muscle_coupling",
        "fibre_substeps",
        "contact",
        "activation",
        "limits",
        "muscle_start",
        "start_pose",
        "body_velocities",
        "root_frame",
        "moving_points",
        "obstacle_contact",
        "foot_release",
    ] {
        runner.remove(key);
    }
    runner.insert("substeps".into(), toml::Value::Integer(2));
    std::fs::write(&p, toml::to_string_pretty(&table).unwrap()).unwrap();
    let old = TrainConfig::load_saved(&p).unwrap().runner;
    assert_eq!(old, RunnerConfig::held_physics());
    assert_eq!(
        (old.fibre_solver, old.muscle_coupling),
        (FibreSolver::RegulaFalsi, MuscleCoupling::Held)
    );
    let hand_written = TrainConfig::load(&p).unwrap().runner;
    assert_eq!(
        (hand_written.fibre_solver, hand_written.muscle_coupling),
        (FibreSolver::Newton, MuscleCoupling::Implicit)
    );
    std::fs::write(&p, toml::to_string_pretty(&TrainConfig::default()).unwrap()).unwrap();
    assert_eq!(TrainConfig::load_saved(&p).unwrap(), TrainConfig::default());
    // A run saved on 2026-12-24 names its activation and fibre substeps but not the patella.
    let mut dec24 = TrainConfig::default();
    dec24.runner = dec24.runner.on_physics_of_2026_12_24();
    let mut table: toml::Table = toml::from_str(&toml::to_string_pretty(&dec24).unwrap()).unwrap();
    table["runner"].as_table_mut().unwrap().remove("moving_points");
    std::fs::write(&p, toml::to_string_pretty(&table).unwrap()).unwrap();
    assert_eq!(TrainConfig::load_saved(&p).unwrap(), dec24);
    assert_eq!(
        TrainConfig::load(&p).unwrap().runner.moving_points,
        musclepat::env::runner::MovingPoints::Clamped
    );
    std::fs::write(&p, "env = \"runner\"\n[runner]\nmuscle_coupling = \"glued\"\n").unwrap();
    let err = format!("{:#}", TrainConfig::load_saved(&p).unwrap_err());
    assert!(err.contains("config.toml") && err.contains("glued"), "{err}");
}

/// The two parameter-noise probes: measured against a fresh perturbation of the current actor
/// (`param_noise_probe = "fresh"`, Plappert et al.) the scale settles where a perturbation
/// moves the actions by the target distance; against the episode's perturbed copy (the
/// default), which ages as the actor learns, the learning counts as perturbation and the scale
/// shrinks (to 1e-8 after 600k runner decisions).
#[test]
fn parameter_noise_settles_at_its_target_distance() {
    use musclepat::ddpg::ParamNoiseProbe;
    use rand::Rng;
    musclepat::init_threads();
    let mut scales = Vec::new();
    for probe in [ParamNoiseProbe::Fresh, ParamNoiseProbe::Episode] {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = small(2, 4000);
        cfg.ddpg.noise.param_noise_prob = 1.0;
        cfg.ddpg.noise.param_noise_adapt_every = 1;
        cfg.ddpg.noise.param_noise_probe = probe;
        ddpg::train(&cfg, dir.path(), false, false).unwrap();
        let state: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.path().join("checkpoint/state.json")).unwrap()).unwrap();
        let std = state["param_noise"]["std"].as_f64().unwrap();
        if probe == ParamNoiseProbe::Fresh {
            // The distance a perturbation of that scale makes, on pendulum states, in half
            // action ranges (pendulum: [-2, 2]), averaged over draws.
            let (mut agent, _) = ddpg::train::agent_for(&cfg).unwrap();
            agent.load(&dir.path().join("checkpoint/model.safetensors"), false).unwrap();
            let mut rng = musclepat::util::rng(9, 0);
            let states: Vec<[f32; 3]> = (0..256)
                .map(|_| {
                    let th: f32 = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
                    [th.cos(), th.sin(), rng.random_range(-8.0..8.0)]
                })
                .collect();
            let mut d2 = 0.0;
            for _ in 0..20 {
                let p = agent.perturbed_actor(std, &mut rng).unwrap();
                for s in &states {
                    let (a, b) = (agent.actor.forward_row(s).unwrap()[0], p.forward_row(s).unwrap()[0]);
                    d2 += f64::from((a - b) / 2.0).powi(2);
                }
            }
            let distance = (d2 / (20.0 * 256.0)).sqrt();
            let target = cfg.ddpg.noise.param_noise_target;
            assert!(
                (target / 2.5..target * 2.5).contains(&distance),
                "scale {std:.3e} moves the actions by {distance:.3} (target {target})"
            );
        }
        scales.push(std);
    }
    // 0.050 (fresh) vs 0.020 (episode) after these 4k steps; the gap grows with training.
    assert!(scales[1] < scales[0] / 1.5, "the episode probe should shrink the scale: {scales:?}");
}

fn binary_from(src: &std::path::Path, seed: u64, steps: u64) -> TrainConfig {
    let mut c = small(seed, steps);
    c.ddpg.binary_actions = true;
    c.ddpg.learning_starts = 300;
    c.init_from = Some(src.to_path_buf());
    c
}

#[test]
fn binary_actions_execute_bounds_and_the_actor_learns_through_the_threshold() {
    musclepat::init_threads();
    let src = tempfile::tempdir().unwrap();
    ddpg::train(&small(0, 1200), src.path(), false, false).unwrap();
    let dst = tempfile::tempdir().unwrap();
    ddpg::train(&binary_from(src.path(), 0, 1200), dst.path(), false, false).unwrap();
    // The replay holds only executed actions, each a bound of the [-2, 2] box.
    let replay = musclepat::run::ReplayBuffer::load(&dst.path().join("checkpoint/replay.safetensors"), 3, 1).unwrap();
    let b = replay.sample(256, &mut musclepat::util::rng(0, 9));
    assert!(b.act.iter().all(|&a| a == -2.0 || a == 2.0), "{:?}", &b.act[..8]);
    // The actor started from the source's weights and moved (straight-through gradients).
    let (a0, _) = ddpg::train::load_agent(src.path()).unwrap();
    let (a1, cfg1) = ddpg::train::load_agent(dst.path()).unwrap();
    let w = |a: &ddpg::Agent| {
        a.actor
            .tensors("actor")
            .into_iter()
            .map(|(_, t)| t.flatten_all().unwrap().to_vec1::<f32>().unwrap())
            .collect::<Vec<_>>()
    };
    assert_ne!(w(&a0), w(&a1), "the actor did not learn");
    // Evaluation and every tool act with the binarized policy.
    assert!(cfg1.ddpg.binary_actions);
    for o in [[1.0f32, 0.0, 0.0], [0.0, 1.0, 3.0], [-1.0, 0.0, -5.0]] {
        let a = a1.act(&o).unwrap();
        let raw = a1.act_continuous(&o).unwrap();
        assert_eq!(a, vec![if raw[0] > 0.0 { 2.0 } else { -2.0 }]);
    }
}

#[test]
fn binary_fine_tuning_resumes_bit_for_bit() {
    let src = tempfile::tempdir().unwrap();
    ddpg::train(&small(4, 1200), src.path(), false, false).unwrap();
    resume_is_bit_for_bit(binary_from(src.path(), 5, 2400));
}

#[test]
fn init_from_a_missing_agent_names_it() {
    let mut c = small(0, 100);
    c.init_from = Some("no/such/agent".into());
    let err = format!(
        "{:#}",
        ddpg::train(&c, tempfile::tempdir().unwrap().path(), false, false).unwrap_err()
    );
    assert!(err.contains("init_from no/such/agent"), "{err}");
}

#[test]
fn overrides_set_unset_optional_fields_and_still_refuse_unknown_ones() {
    let c = small(0, 100).with_overrides(&["init_from=\"runs/x/best\"".into()]).unwrap();
    assert_eq!(c.init_from.as_deref(), Some(std::path::Path::new("runs/x/best")));
    let d = musclepat::dqn::DqnTrainConfig::default()
        .with_overrides(&["dqn.lr_final=0.0".into()])
        .unwrap();
    assert_eq!(d.dqn.lr_final, Some(0.0));
    let err = small(0, 100).with_overrides(&["init_fromm=\"x\"".into()]).unwrap_err().to_string();
    assert!(err.contains("unknown setting \"init_fromm\""), "{err}");
}

#[test]
fn explore_from_best_starts_from_the_kept_weights_and_resumes_without_its_source() {
    musclepat::init_threads();
    let root = tempfile::tempdir().unwrap();
    let run = root.path().join("run");
    let mut c = small(2, 1200);
    c.eval_every = 400;
    c.eval_episodes = 1;
    ddpg::train(&c, &run, false, false).unwrap();
    let out = root.path().join("cont");
    let start = musclepat::explore::ExploreStart::Best;
    let plain = ddpg::ExploreConfig::default();
    let done = musclepat::explore::explore(&run, &out, 600, &plain, start, &[], false).unwrap();
    assert_eq!(done[0].1.steps, 600);
    let out = out.join("run");
    assert_eq!(done[0].0, out);
    let cfg = TrainConfig::load(&out.join("config.toml")).unwrap();
    assert_eq!(cfg.init_from, Some(run.join("best")));
    assert_eq!(cfg.ddpg.noise.sigma, c.ddpg.noise.sigma_final, "the schedule's final noise");
    // The same from an uninterrupted copy, and from a resume whose source is gone.
    let a = root.path().join("a");
    ddpg::train(&cfg, &a, false, false).unwrap();
    assert_eq!(
        file(&a.join("checkpoint/model.safetensors")),
        file(&out.join("checkpoint/model.safetensors"))
    );
    let b = root.path().join("b");
    ddpg::train(
        &TrainConfig {
            total_steps: 300,
            ..cfg.clone()
        },
        &b,
        false,
        false,
    )
    .unwrap();
    std::fs::write(b.join("config.toml"), toml::to_string_pretty(&cfg).unwrap()).unwrap();
    std::fs::rename(run.join("best"), root.path().join("moved")).unwrap();
    ddpg::train(&cfg, &b, true, false).unwrap();
    assert_eq!(
        file(&a.join("checkpoint/model.safetensors")),
        file(&b.join("checkpoint/model.safetensors"))
    );
    // Without kept weights there is nothing to start from.
    let err = musclepat::explore::explore(&run, &root.path().join("x"), 10, &plain, start, &[], false)
        .unwrap_err()
        .to_string();
    assert!(err.contains("no best weights"), "{err}");
}

/// Found by `fuzz/run.sh checkpoint`: a replay whose `meta` had another rank panicked instead
/// of naming the file; an impossible capacity or position would have panicked later.
#[test]
fn a_corrupt_replay_is_an_error_naming_the_file() {
    use candle_core::{Device, Tensor};
    let dir = tempfile::tempdir().unwrap();
    let mut r = musclepat::run::ReplayBuffer::new(3, 1, 4);
    for i in 0..3 {
        r.push(&[i as f32; 3], &[0.5], 1.0, &[0.0; 3], false);
    }
    let path = dir.path().join("replay.safetensors");
    r.save(&path).unwrap();
    let good = musclepat::nn::io::load_tensors(&path).unwrap();
    let bad_metas: [Tensor; 4] = [
        // The fuzzer's case: rank 2, shape [0, 6].
        Tensor::zeros((0, 6), candle_core::DType::F64, &Device::Cpu).unwrap(),
        Tensor::from_slice(&[4.0f64], 1, &Device::Cpu).unwrap(),
        Tensor::from_slice(&[4.0f64, 7.0], 2, &Device::Cpu).unwrap(),
        Tensor::from_slice(&[2.0f64, 0.0], 2, &Device::Cpu).unwrap(),
    ];
    for (i, meta) in bad_metas.into_iter().enumerate() {
        let mut m = good.clone();
        m.insert("meta".into(), meta);
        let p = dir.path().join(format!("bad{i}.safetensors"));
        musclepat::nn::io::save_tensors(&m, &p).unwrap();
        let err = format!(
            "{:#}",
            musclepat::run::ReplayBuffer::load(&p, 3, 1)
                .err()
                .unwrap_or_else(|| panic!("case {i} loaded"))
        );
        assert!(
            err.contains(&format!("bad{i}.safetensors")) && err.contains("meta"),
            "case {i}: {err}"
        );
    }
    assert_eq!(musclepat::run::ReplayBuffer::load(&path, 3, 1).unwrap().len(), 3);
}

/// `train_freq` learns every n-th agent step: n = 3 makes a third of the critic's updates.
#[test]
fn train_freq_updates_every_nth_step() {
    musclepat::init_threads();
    let updates = |train_freq: usize| {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = small(4, 400);
        cfg.ddpg.learning_starts = 200;
        assert!(cfg.ddpg.batch_size <= 200, "updates start at learning_starts");
        cfg.ddpg.train_freq = train_freq;
        ddpg::train(&cfg, dir.path(), false, false).unwrap();
        let map = candle_core::safetensors::load(dir.path().join("checkpoint/model.safetensors"), &candle_core::Device::Cpu).unwrap();
        map["critic_opt.t"].to_vec1::<f64>().unwrap()[0] as u64
    };
    // Steps 201..=400 learn: 200 updates, or the 67 of them that are multiples of 3.
    assert_eq!(updates(1), 200);
    assert_eq!(updates(3), 67);
    let mut cfg = small(4, 10);
    cfg.ddpg.train_freq = 0;
    let err = ddpg::train(&cfg, tempfile::tempdir().unwrap().path(), false, false).unwrap_err();
    assert!(err.to_string().contains("ddpg.train_freq"), "{err}");
}

/// `eval_reset_noise_scale` perturbs validation's starts and nothing else: training is the same
/// byte for byte, and validation at difficulty 0 sees other trajectories. With
/// `eval_unperturbed_episodes` validation also runs the training env's starts, logs them in two
/// more columns and keeps weights by the lower of the two scores.
#[test]
fn validation_reset_noise_changes_validation_only() {
    musclepat::init_threads();
    let run = |noise: Option<f64>, unperturbed: usize| {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = quick_preset();
        cfg.total_steps = 1200;
        cfg.checkpoint_every = 1200;
        cfg.eval_every = 600;
        cfg.eval_episodes = 3;
        cfg.eval_reset_noise_scale = noise;
        cfg.eval_unperturbed_episodes = unperturbed;
        cfg.ddpg.learning_starts = 300;
        ddpg::train(&cfg, dir.path(), false, false).unwrap();
        let read = |f: &str| std::fs::read_to_string(dir.path().join(f)).unwrap();
        (read("train.csv"), read("validation.csv"), read("best/score.json"))
    };
    let (train_plain, val_plain, _) = run(None, 0);
    let (train_noisy, val_noisy, _) = run(Some(0.02), 0);
    let (train_both, val_both, best_both) = run(Some(0.02), 3);
    use musclepat::run::offpolicy::without_sps_column;
    assert_eq!(without_sps_column(&train_plain), without_sps_column(&train_noisy));
    assert_eq!(without_sps_column(&train_plain), without_sps_column(&train_both));
    assert_ne!(val_plain, val_noisy);
    assert_eq!(val_plain.lines().count(), val_noisy.lines().count());

    let rows = |t: &str| -> Vec<Vec<String>> { t.lines().map(|l| l.split(',').map(String::from).collect()).collect() };
    let (plain, noisy, both) = (rows(&val_plain), rows(&val_noisy), rows(&val_both));
    assert_eq!(both[0][5..], ["unperturbed_distance".to_string(), "unperturbed_falls".into()]);
    assert_eq!(both.len(), noisy.len());
    let mut best = f64::MIN;
    for ((b, n), p) in both.iter().zip(&noisy).zip(&plain).skip(1) {
        assert_eq!(b[..5], n[..], "the perturbed columns are the noisy run's");
        assert_eq!(
            b[5..],
            [p[2].clone(), p[3].clone()],
            "the unperturbed ones are the plain run's distance and falls"
        );
        let score = b[2].parse::<f64>().unwrap().min(b[5].parse().unwrap());
        best = best.max(score);
    }
    let kept: serde_json::Value = serde_json::from_str(&best_both).unwrap();
    assert!(
        (kept["score"].as_f64().unwrap() - best).abs() < 1e-4,
        "{kept} vs the rows' best {best}"
    );
    assert_eq!(kept["episodes"], 6);

    let mut cfg = quick_preset();
    cfg.eval_reset_noise_scale = None;
    cfg.eval_unperturbed_episodes = 1;
    let err = refused(&cfg);
    assert!(
        err.contains("eval_unperturbed_episodes") && err.contains("eval_reset_noise_scale"),
        "{err}"
    );
}

fn restarting(seed: u64, steps: u64) -> TrainConfig {
    let mut cfg = small(seed, steps);
    cfg.eval_every = 400;
    cfg.eval_episodes = 1;
    // A score no pendulum policy reaches: every attempt but the last is given up.
    cfg.restart = musclepat::run::RestartConfig {
        check_after: 800,
        window: 400,
        min_score: 1e9,
        max_attempts: 3,
        ..Default::default()
    };
    cfg
}

/// The rows of `dir/restarts.csv`, checked to be attempts 0 and 1 given up at steps 800 and
/// 1600.
fn restarts_at_800_and_1600(dir: &std::path::Path) -> Vec<Vec<String>> {
    let log = std::fs::read_to_string(dir.join("restarts.csv")).unwrap();
    assert!(log.starts_with(musclepat::run::offpolicy::RESTARTS_HEADER), "{log}");
    let rows: Vec<Vec<String>> = log.lines().skip(1).map(|l| l.split(',').map(String::from).collect()).collect();
    let given_up: Vec<(&str, &str)> = rows.iter().map(|r| (r[0].as_str(), r[1].as_str())).collect();
    assert_eq!(given_up, [("800", "0"), ("1600", "1")], "{log}");
    rows
}

/// A failing attempt starts over with fresh weights at its deadline, `restarts.csv` lists it
/// with the mean return of the episodes it was judged on, the last attempt runs to the end,
/// and a run resumed across a restart is the uninterrupted run byte for byte.
#[test]
fn restarts_give_up_failing_attempts_and_resume_bit_for_bit() {
    musclepat::init_threads();
    let dir = tempfile::tempdir().unwrap();
    ddpg::train(&restarting(4, 2400), dir.path(), false, false).unwrap();
    // Pendulum episodes are 200 steps: the deadlines fall on episode ends.
    let rows = restarts_at_800_and_1600(dir.path());
    // Judged on the two episodes ending in (400, 800]: their mean return, from train.csv.
    let train = std::fs::read_to_string(dir.path().join("train.csv")).unwrap();
    let returns: Vec<f64> = train
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| matches!(f[0], "600" | "800"))
        .map(|f| f[2].parse().unwrap())
        .collect();
    let mean: f64 = rows[0][2].parse().unwrap();
    assert!((mean - (returns[0] + returns[1]) / 2.0).abs() < 1e-3, "{mean} vs {returns:?}");
    // Up to the first restart the run is the run without restarts; after it, not.
    let plain = tempfile::tempdir().unwrap();
    let mut cfg = restarting(4, 2400);
    cfg.restart = Default::default();
    ddpg::train(&cfg, plain.path(), false, false).unwrap();
    let csv = |d: &std::path::Path| std::fs::read_to_string(d.join("train.csv")).unwrap();
    let upto = |text: String, limit: u64| -> Vec<String> {
        text.lines()
            .skip(1)
            .filter(|l| l.split(',').next().unwrap().parse::<u64>().unwrap() <= limit)
            .map(|l| l.split(',').take(7).collect::<Vec<_>>().join(","))
            .collect()
    };
    assert_eq!(upto(csv(dir.path()), 800), upto(csv(plain.path()), 800));
    assert_ne!(upto(csv(dir.path()), 2400), upto(csv(plain.path()), 2400));
    resume_is_bit_for_bit(restarting(4, 2400));
}

/// The validation deadline restarts an attempt whose best validation stays below its bar, and
/// logs that best score.
#[test]
fn a_validation_deadline_restarts_an_attempt_that_does_not_validate() {
    musclepat::init_threads();
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = restarting(6, 2000);
    cfg.restart.check_after = u64::MAX / 2;
    cfg.restart.validate_after = 800;
    cfg.restart.validate_min = 1e9;
    ddpg::train(&cfg, dir.path(), false, false).unwrap();
    let rows = restarts_at_800_and_1600(dir.path());
    // The score logged is the best of the attempt's validations (at 400 and 800).
    let validation = std::fs::read_to_string(dir.path().join("validation.csv")).unwrap();
    let best = validation
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| matches!(f[0], "400" | "800"))
        .map(|f| f[1].parse::<f64>().unwrap())
        .fold(f64::MIN, f64::max);
    let logged: f64 = rows[0][2].parse().unwrap();
    assert!((logged - best).abs() < 1e-3, "{logged} vs {best}: {validation}");
}

/// A warm-started run (`init_from`) that restarts goes back to its source's weights, not to
/// fresh ones: learning waits `learning_starts` after a restart, so a run that ends within
/// that wait ends on the source's weights exactly.
#[test]
fn a_warm_started_run_restarts_from_its_source() {
    musclepat::init_threads();
    let src = tempfile::tempdir().unwrap();
    ddpg::train(&small(2, 1200), src.path(), false, false).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = restarting(4, 1000);
    cfg.init_from = Some(src.path().to_path_buf());
    ddpg::train(&cfg, dir.path(), false, false).unwrap();
    let log = std::fs::read_to_string(dir.path().join("restarts.csv")).unwrap();
    assert_eq!(
        log.lines()
            .skip(1)
            .map(|l| l.split(',').next().unwrap().to_string())
            .collect::<Vec<_>>(),
        ["800"],
        "{log}"
    );
    let tensors = |d: &std::path::Path| musclepat::nn::io::load_tensors(&d.join("checkpoint/model.safetensors")).unwrap();
    let (a, b) = (tensors(src.path()), tensors(dir.path()));
    for name in ["actor.l0.w", "actor.l2.b", "critic.l1.w"] {
        let (x, y): (Vec<f32>, Vec<f32>) = (
            a[name].flatten_all().unwrap().to_vec1().unwrap(),
            b[name].flatten_all().unwrap().to_vec1().unwrap(),
        );
        assert_eq!(x, y, "{name}: the restarted attempt left its source's weights");
    }
}
