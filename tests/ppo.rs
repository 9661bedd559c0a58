//! PPO: the loop on CartPole and Pendulum (every head), its run folder, bit-for-bit resume,
//! the runner with mirrored data, and errors that name the field.
use musclepat::ppo::{PpoTrainConfig, evaluate_in, train, train_until};
use std::path::Path;

fn small(env: &str, head: &str, steps: u64) -> PpoTrainConfig {
    let mut c = musclepat::presets::ppo(if env == "cartpole" { "ppo-cartpole" } else { "ppo-pendulum" }).unwrap();
    c.total_steps = steps;
    c.checkpoint_every = steps / 4;
    c.ppo.head = toml::Value::String(head.into()).try_into().unwrap();
    if env == "pendulum" {
        (c.ppo.num_envs, c.ppo.num_steps, c.ppo.num_minibatches, c.ppo.update_epochs) = (2, 256, 4, 2);
    }
    c
}

/// A file's bytes; `train.csv` without its `sps` column (wall clock).
fn bytes(dir: &Path, file: &str) -> Vec<u8> {
    let b = std::fs::read(dir.join(file)).unwrap_or_else(|e| panic!("{}: {e}", dir.join(file).display()));
    if file != "train.csv" {
        return b;
    }
    let text = String::from_utf8(b).unwrap();
    let rows: Vec<String> = text.lines().map(|l| l.rsplit_once(',').unwrap().0.to_string()).collect();
    rows.join("\n").into_bytes()
}

/// A CartPole run learns (its last episodes run far longer than a random policy's ~20
/// steps), writes the run folder every learner writes, and the same seed gives the same bytes.
#[test]
fn cartpole_learns_and_writes_its_run_folder_deterministically() {
    musclepat::init_threads();
    let root = tempfile::tempdir().unwrap();
    let mut c = small("cartpole", "categorical", 20_480);
    (c.eval_every, c.eval_episodes) = (10_240, 2);
    let (a, b) = (root.path().join("a"), root.path().join("b"));
    let s = train(&c, &a, false, false).unwrap();
    train(&c, &b, false, false).unwrap();
    assert_eq!(s.steps, 20_480);
    assert!(s.recent_return > 100.0, "recent return {}", s.recent_return);
    for f in [
        "train.csv",
        "updates.csv",
        "config.toml",
        "checkpoint/model.safetensors",
        "checkpoint/state.json",
    ] {
        assert_eq!(bytes(&a, f), bytes(&b, f), "{f}");
    }
    let updates = String::from_utf8(bytes(&a, "updates.csv")).unwrap();
    assert_eq!(updates.lines().count(), 1 + 80, "one row per update");
    let tags: Vec<String> = musclepat::run::tensorboard::read_scalars(&a.join(musclepat::run::tensorboard::EVENT_FILE))
        .unwrap()
        .into_iter()
        .map(|s| s.tag)
        .collect();
    for t in [
        "charts/episodic_return",
        "losses/value_loss",
        "losses/policy_loss",
        "losses/entropy",
        "losses/approx_kl",
        "losses/clipfrac",
        "losses/explained_variance",
    ] {
        assert!(tags.iter().any(|x| x == t), "no {t}");
    }
    let (kind, e) = musclepat::evaluate::evaluate(
        &a,
        &musclepat::evaluate::EvalOptions {
            episodes: 3,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(kind, "ppo");
    assert!(e.mean_return > 100.0, "greedy return {}", e.mean_return);
    // The validation-kept weights: `best/` is an agent folder `eval --best` takes.
    assert_eq!(
        bytes(&a, "best/checkpoint/model.safetensors"),
        bytes(&b, "best/checkpoint/model.safetensors")
    );
    let (kind, kept) = musclepat::evaluate::evaluate(
        &a,
        &musclepat::evaluate::EvalOptions {
            episodes: 3,
            best: true,
            ..Default::default()
        },
    )
    .unwrap();
    let (direct, _) = musclepat::ppo::load_agent(&a.join("best"), false).unwrap();
    let mut env = musclepat::ppo::train::build_env(&c).unwrap();
    let direct = musclepat::run::evaluate_policy(&mut env, 3, |o| direct.act(o)).unwrap();
    assert_eq!((kind.as_str(), &kept.episode_scores), ("ppo-best", &direct.episode_scores));
}

/// Stopped at a checkpoint and resumed, a run ends with the bytes of an uninterrupted one: the
/// envs replayed to where they were, the normalisations and the RNG restored, the TensorBoard
/// file's updates in their place among the episodes.
#[test]
fn a_resumed_run_has_the_uninterrupted_runs_bytes() {
    musclepat::init_threads();
    let root = tempfile::tempdir().unwrap();
    for (env, head) in [("cartpole", "categorical"), ("pendulum", "beta")] {
        let mut c = small(env, head, 4096);
        c.checkpoint_every = 1024;
        c.eval_every = 1024;
        c.eval_episodes = 1;
        c.ppo.norm_obs = true;
        c.ppo.norm_reward = true;
        let (whole, cut) = (root.path().join(format!("{env}-whole")), root.path().join(format!("{env}-cut")));
        train(&c, &whole, false, false).unwrap();
        train_until(&c, &cut, false, false, Some(1500)).unwrap();
        train(&c, &cut, true, false).unwrap();
        for f in [
            "train.csv",
            "updates.csv",
            "validation.csv",
            "checkpoint/model.safetensors",
            "checkpoint/state.json",
            "best/checkpoint/model.safetensors",
        ] {
            assert_eq!(bytes(&whole, f), bytes(&cut, f), "{env}: {f}");
        }
        // TensorBoard's file, rebuilt on resume: the same scalars in the same order.
        let scalars = |dir: &Path| -> Vec<String> {
            musclepat::run::tensorboard::read_scalars(&dir.join(musclepat::run::tensorboard::EVENT_FILE))
                .unwrap()
                .into_iter()
                .filter(|s| s.tag != "charts/SPS")
                .map(|s| format!("{} {} {}", s.tag, s.step, s.value))
                .collect()
        };
        assert_eq!(scalars(&whole), scalars(&cut), "{env}: the event file");
    }
}

/// A finished run trains on when resumed with a larger `total_steps`: the learning rate then
/// anneals over the new total (as SB3's `learn(..., reset_num_timesteps=False)`), and a total
/// below the checkpoint is refused by name.
#[test]
fn a_resume_with_more_total_steps_extends_a_finished_run() {
    musclepat::init_threads();
    let dir = tempfile::tempdir().unwrap();
    let short = small("cartpole", "categorical", 2048);
    train(&short, dir.path(), false, false).unwrap();
    let rows = |f: &str| std::fs::read_to_string(dir.path().join(f)).unwrap().lines().count();
    let before = rows("updates.csv");
    let longer = PpoTrainConfig {
        total_steps: 4096,
        ..short.clone()
    };
    train(&longer, dir.path(), true, false).unwrap();
    assert_eq!(rows("updates.csv"), 2 * (before - 1) + 1, "twice the updates");
    let updates = std::fs::read_to_string(dir.path().join("updates.csv")).unwrap();
    let lr: Vec<f64> = updates
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(2).unwrap().parse().unwrap())
        .collect();
    // The first update after the resume anneals over the new total: halfway, half the rate.
    let half = lr[before - 1];
    assert!((half / lr[0] - 0.5).abs() < 1e-6, "learning rates {lr:?}");
    let err = train(&short, dir.path(), true, false).unwrap_err().to_string();
    assert!(err.contains("total_steps = 2048") && err.contains("4096"), "{err}");
}

/// `init_from` starts a new run (a later stage) from a trained agent's networks and
/// observation normalisation: with a learning rate too small to move them, the new run's
/// greedy policy is the source's; a source of other networks is an error naming it.
#[test]
fn init_from_starts_a_stage_from_a_trained_agent() {
    musclepat::init_threads();
    let root = tempfile::tempdir().unwrap();
    let (src, stage) = (root.path().join("src"), root.path().join("stage"));
    let mut c = small("cartpole", "categorical", 4096);
    c.ppo.norm_obs = true;
    train(&c, &src, false, false).unwrap();
    let next = PpoTrainConfig {
        init_from: Some(src.clone()),
        total_steps: 1024,
        seed: 5,
        ppo: musclepat::ppo::PpoConfig {
            learning_rate: 1e-30,
            ..c.ppo.clone()
        },
        ..c.clone()
    };
    train(&next, &stage, false, false).unwrap();
    let saved = std::fs::read_to_string(stage.join("config.toml")).unwrap();
    assert!(saved.contains("init_from"), "{saved}");
    // The networks carried over (the observation normalisation goes on learning).
    let weights = |dir: &Path| -> Vec<(String, Vec<f32>)> {
        let file = dir.join("checkpoint/model.safetensors");
        let mut m: Vec<_> = candle_core::safetensors::load(&file, &candle_core::Device::Cpu)
            .unwrap()
            .into_iter()
            .collect();
        m.sort_by(|a, b| a.0.cmp(&b.0));
        let nets = m.into_iter().filter(|(k, _)| k.starts_with("actor.") || k.starts_with("critic."));
        nets.map(|(k, t)| (k, t.flatten_all().unwrap().to_vec1().unwrap())).collect()
    };
    assert!(weights(&src) == weights(&stage), "the stage starts from its source's networks");
    let fresh = root.path().join("fresh");
    train(
        &PpoTrainConfig {
            init_from: None,
            ..next.clone()
        },
        &fresh,
        false,
        false,
    )
    .unwrap();
    assert!(weights(&fresh) != weights(&src));
    let env = musclepat::run::EvalEnv::default();
    let (a, f) = (
        evaluate_in(&src, 5, &env, false).unwrap(),
        evaluate_in(&fresh, 5, &env, false).unwrap(),
    );
    assert!(
        a.mean_return > 2.0 * f.mean_return,
        "source {} against a fresh agent {}",
        a.mean_return,
        f.mean_return
    );
    let wider = PpoTrainConfig {
        ppo: musclepat::ppo::PpoConfig {
            hidden: vec![8],
            ..next.ppo.clone()
        },
        ..next.clone()
    };
    let err = format!("{:#}", train(&wider, &root.path().join("wider"), false, false).unwrap_err());
    assert!(err.contains("init_from") && err.contains("src"), "{err}");
    // A stage cut between its checkpoint's two renames, its source gone: the checkpoint is
    // recovered before the source is asked for, and the run resumes to the uninterrupted bytes.
    let cut = root.path().join("cut");
    let longer = PpoTrainConfig {
        total_steps: 2048,
        checkpoint_every: 512,
        ..next.clone()
    };
    train(&longer, &stage.with_file_name("whole"), false, false).unwrap();
    train_until(&longer, &cut, false, false, Some(1024)).unwrap();
    std::fs::rename(cut.join("checkpoint"), cut.join(".checkpoint.old")).unwrap();
    std::fs::rename(&src, root.path().join("moved")).unwrap();
    train(&longer, &cut, true, false).unwrap();
    for f in ["checkpoint/model.safetensors", "checkpoint/state.json", "updates.csv", "train.csv"] {
        assert_eq!(bytes(&cut, f), bytes(&stage.with_file_name("whole"), f), "{f}");
    }
}

/// Every head runs on Pendulum (a box of one torque): finite losses, greedy actions inside
/// the box, and a categorical head refused by name.
#[test]
fn every_box_head_trains_on_pendulum() {
    musclepat::init_threads();
    let root = tempfile::tempdir().unwrap();
    for head in ["gaussian", "beta", "bernoulli"] {
        let dir = root.path().join(head);
        train(&small("pendulum", head, 1024), &dir, false, false).unwrap();
        let text = String::from_utf8(bytes(&dir, "updates.csv")).unwrap();
        for row in text.lines().skip(1) {
            let vals: Vec<f64> = row.split(',').skip(3).take(6).map(|v| v.parse().unwrap()).collect();
            assert!(vals.iter().all(|v| v.is_finite()), "{head}: {row}");
        }
        let (agent, _) = musclepat::ppo::load_agent(&dir, false).unwrap();
        let a = agent.act(&[0.5, 0.5, 0.1]).unwrap();
        assert!(a.len() == 1 && (-2.0..=2.0).contains(&a[0]), "{head}: {a:?}");
    }
    let err = format!(
        "{:#}",
        train(&small("pendulum", "categorical", 1024), &root.path().join("bad"), false, false).unwrap_err()
    );
    assert!(err.contains("ppo.head") && err.contains("categorical"), "{err}");
    let err = format!(
        "{:#}",
        small("cartpole", "bernoulli", 1024)
            .with_overrides(&["ppo.num_minibatches=0".into()])
            .unwrap_err()
    );
    assert!(err.contains("ppo.num_minibatches"), "{err}");
}

/// A policy that diverges (here a learning rate of 100 on Pendulum) stops the run with an
/// error naming the update, before a non-finite weight reaches the env.
#[test]
fn a_diverging_policy_stops_with_an_error_naming_its_update() {
    musclepat::init_threads();
    let root = tempfile::tempdir().unwrap();
    let mut cfg = small("pendulum", "gaussian", 4096);
    (cfg.ppo.learning_rate, cfg.ppo.max_grad_norm) = (100.0, 1000.0);
    let err = format!("{:#}", train(&cfg, &root.path().join("div"), false, false).unwrap_err());
    assert!(
        err.contains(": update ") && err.contains("the loss is not finite") && err.contains("diverged"),
        "{err}"
    );
}

/// Bernoulli muscles on the runner, two envs stepped on two threads, with mirrored data: the
/// greedy policy is a pattern policy (every excitation 0 or 1), and `eval`, `harvest`, the
/// ladder and ACE (as an actor) take the agent.
#[test]
fn bernoulli_muscles_on_the_runner_give_a_pattern_policy() {
    musclepat::init_threads();
    let root = tempfile::tempdir().unwrap();
    let mut c = PpoTrainConfig {
        env: "runner".into(),
        total_steps: 512,
        checkpoint_every: 512,
        ..Default::default()
    };
    c.runner.observation.features = true;
    (c.ppo.num_envs, c.ppo.num_steps, c.ppo.num_minibatches, c.ppo.update_epochs) = (2, 128, 4, 2);
    c.ppo.head = musclepat::ppo::PolicyHead::Bernoulli;
    (c.ppo.mirror, c.ppo.norm_obs, c.ppo.threads) = (true, true, 2);
    let dir = root.path().join("runner");
    train(&c, &dir, false, false).unwrap();
    let (agent, _) = musclepat::ppo::load_agent(&dir, false).unwrap();
    let mut env = musclepat::ppo::train::build_env(&c).unwrap();
    use musclepat::env::Env;
    let a = agent.act(&env.reset(Some(3))).unwrap();
    assert!(a.len() == 18 && a.iter().all(|&x| x == 0.0 || x == 1.0), "{a:?}");
    let (kind, e) = musclepat::evaluate::evaluate(
        &dir,
        &musclepat::evaluate::EvalOptions {
            episodes: 2,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(kind == "ppo" && e.mean_distance.is_some());
    // Its ladder: the greedy rung is `eval`'s policy, the nearest pattern of its own harvest is
    // its own greedy pattern, and sampling executes other patterns some of the time.
    let h = musclepat::harvest::harvest_runs(
        std::slice::from_ref(&dir),
        &musclepat::harvest::HarvestConfig {
            episodes: 2,
            threads: Some(1),
            ..Default::default()
        },
        musclepat::agent::DOOR,
    )
    .unwrap();
    let lib = root.path().join("lib.json");
    h.library.save(&lib).unwrap();
    let cfg = musclepat::ladder::LadderConfig {
        episodes: 2,
        ..Default::default()
    };
    let rungs = musclepat::ladder::ladder(&dir, &lib, &[], &cfg).unwrap();
    let names: Vec<&str> = rungs.iter().map(|r| r.rung.as_str()).collect();
    assert_eq!(names, ["sampled", "greedy", "nearest"]);
    assert_eq!(rungs[1].stats.episode_scores, e.episode_scores);
    assert_eq!((rungs[2].agreement, &rungs[2].stats.episode_scores), (Some(1.0), &e.episode_scores));
    assert!(rungs[0].agreement.unwrap() < 1.0, "{:?}", rungs[0].agreement);
    // ACE takes it as an actor (its greedy action proposes), not as a critic.
    let ace = |critics| musclepat::ace::AceConfig {
        actors: 1,
        critics,
        library: None,
        top: None,
        expansion: musclepat::harvest::Expansion::None,
        episodes: 2,
        conditions: None,
    };
    let (a1c0, _) = musclepat::ace::evaluate_ace(std::slice::from_ref(&dir), &ace(0)).unwrap();
    assert_eq!(a1c0.episode_scores, e.episode_scores);
    let err = format!(
        "{:#}",
        musclepat::ace::evaluate_ace(std::slice::from_ref(&dir), &ace(1)).err().unwrap()
    );
    assert!(err.contains("no Q(s, a) critic"), "{err}");
}
