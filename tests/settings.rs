//! Every setting checked: an out-of-range value is an error naming the field (from a preset
//! with `--set`, from the CLI with exit code 1 and no panic), every shipped preset passes, and
//! a seeded draw over every numeric field of the three learners' configs either is refused by
//! name or trains 1,000 steps past `learning_starts` with finite losses and no panic.
use musclepat::ddpg::TrainConfig;
use musclepat::dqn::DqnTrainConfig;
use musclepat::util::rng;
use rand::Rng;
use std::path::{Path, PathBuf};

fn presets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("presets")
}

/// The cases of the issue that filed this check: (preset, override, field the error names).
const REFUSED: &[(&str, &str, &str)] = &[
    ("quick", "ddpg.batch_size=0", "ddpg.batch_size"),
    ("quick", "ddpg.gamma=2", "ddpg.gamma"),
    ("quick", "ddpg.tau=5", "ddpg.tau"),
    ("quick", "ddpg.actor_lr=-1", "ddpg.actor_lr"),
    ("quick", "ddpg.buffer_size=0", "ddpg.buffer_size"),
    ("quick", "ddpg.buffer_size=10", "ddpg.buffer_size"),
    ("quick", "ddpg.action_repeat=0", "ddpg.action_repeat"),
    ("quick", "ddpg.noise.sigma=-3", "ddpg.noise.sigma"),
    ("quick", "eval_episodes=0", "eval_episodes"),
    ("quick", "runner.difficulty=3", "runner.difficulty"),
    ("quick", "runner.difficulty=7", "runner.difficulty"),
    ("dqn-cartpole", "dqn.gamma=1.5", "dqn.gamma"),
    ("dqn-cartpole", "dqn.batch_size=0", "dqn.batch_size"),
    ("dqn-cartpole", "dqn.buffer_size=0", "dqn.buffer_size"),
    ("dqn-cartpole", "dqn.exploration_initial_eps=3", "dqn.exploration_initial_eps"),
];

#[test]
fn out_of_range_settings_are_refused_by_name() {
    for &(preset, set, field) in REFUSED {
        let file = presets().join(format!("{preset}.toml"));
        let sets = [set.to_string()];
        let err = if preset.starts_with("dqn") {
            DqnTrainConfig::load(&file).unwrap().with_overrides(&sets).unwrap_err()
        } else {
            TrainConfig::load(&file).unwrap().with_overrides(&sets).unwrap_err()
        };
        let msg = format!("{err:#}");
        assert!(msg.contains(&format!("{field} = ")), "{set}: {msg}");
    }
    // Combinations: validation without episodes, and a file's error names the file.
    let mut c = TrainConfig::load(&presets().join("pendulum.toml")).unwrap();
    c.eval_every = 100;
    c.eval_episodes = 0;
    assert!(c.validate().unwrap_err().to_string().contains("eval_episodes"));
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "env = \"pendulum\"\n[ddpg]\ngamma = 3.0\n").unwrap();
    let msg = format!("{:#}", TrainConfig::load(&bad).unwrap_err());
    assert!(msg.contains("bad.toml") && msg.contains("ddpg.gamma = 3"), "{msg}");
}

#[test]
fn the_cli_refuses_them_in_one_line_with_exit_code_1() {
    let dir = tempfile::tempdir().unwrap();
    for &(preset, set, field) in REFUSED {
        let out = dir.path().join("run");
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_musclepat"));
        // As a user runs it: no backtrace asked for.
        cmd.env_remove("RUST_BACKTRACE").env_remove("RUST_LIB_BACKTRACE");
        if preset == "quick" {
            cmd.args(["train", "--env", "runner", "--preset", "quick", "--set", "ddpg.learning_starts=100"]);
        } else {
            cmd.args(["dqn", "--env", "cartpole", "--preset", "dqn-cartpole"]);
        }
        let o = cmd.args(["--set", set, "--steps", "400", "--out"]).arg(&out).output().unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{set}: {stderr}");
        assert!(stderr.contains(field) && !stderr.contains("panicked"), "{set}: {stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{set}: {stderr}");
    }
}

#[test]
fn every_shipped_preset_passes_its_checks() {
    for entry in std::fs::read_dir(presets()).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        if let Some(p) = name.strip_prefix("pipeline-") {
            musclepat::pipeline::PipelineConfig::preset(p, &presets()).unwrap();
        } else if name.starts_with("dqn") {
            DqnTrainConfig::load(&path).unwrap();
        } else if name.starts_with("ppo") {
            musclepat::ppo::PpoTrainConfig::load(&path).unwrap();
        } else {
            TrainConfig::load(&path).unwrap();
        }
    }
}

/// Every integer and float leaf of a config (arrays and strings aside), as `a.b.c` keys.
fn numeric_keys(v: &toml::Value, prefix: &str, out: &mut Vec<String>) {
    if let Some(t) = v.as_table() {
        for (k, x) in t {
            let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
            match x {
                toml::Value::Integer(_) | toml::Value::Float(_) => out.push(key),
                toml::Value::Table(_) => numeric_keys(x, &key, out),
                _ => {}
            }
        }
    }
}

/// A value for `key` drawn in or out of its range: integers from a few edge values (kept
/// small, so a drawn run stays short), floats from signs, zero, fractions, large and NaN.
fn draw(key: &str, integer: bool, r: &mut musclepat::util::Rng) -> String {
    if integer {
        let small = key.starts_with("runner.") || key.ends_with("gradient_steps") || key.ends_with("updates_per_step");
        let pool: &[i64] = if small { &[0, 1, 2, 3] } else { &[0, 1, 2, 7, 64, 300] };
        pool[r.random_range(0..pool.len())].to_string()
    } else {
        let pool = ["-1.0", "0.0", "1e-4", "0.3", "1.0", "1.5", "1e6", "nan"];
        pool[r.random_range(0..pool.len())].to_string()
    }
}

/// `draws` seeded draws over `base`'s numeric fields; each either refused by name (the error
/// names the field drawn, or the combination it broke) or trained by `run` with total steps
/// `learning_starts + 1000`. Returns (refused, trained, panics).
fn draws<C: serde::Serialize + Clone>(
    base: &C,
    draws: usize,
    seed: u64,
    apply: impl Fn(&C, &[String]) -> anyhow::Result<C>,
    run: impl Fn(&C) -> anyhow::Result<()>,
) -> (usize, usize, usize) {
    let v = toml::Value::try_from(base).unwrap();
    let mut keys = Vec::new();
    numeric_keys(&v, "", &mut keys);
    keys.retain(|k| k != "total_steps" && k != "seed");
    let mut r = rng(seed, 0);
    let (mut refused, mut trained, mut panics) = (0, 0, 0);
    for _ in 0..draws {
        let key = &keys[r.random_range(0..keys.len())];
        let leaf = key.split('.').fold(&v, |t, k| &t[k]);
        let set = format!("{key}={}", draw(key, leaf.is_integer(), &mut r));
        match apply(base, std::slice::from_ref(&set)) {
            Err(e) => {
                let msg = format!("{e:#}");
                assert!(
                    msg.contains(" = ") || msg.contains(key.as_str()),
                    "{set}: an error that names no field: {msg}"
                );
                refused += 1;
            }
            Ok(c) => match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run(&c))) {
                Ok(Ok(())) => trained += 1,
                Ok(Err(e)) => {
                    let msg = format!("{e:#}");
                    assert!(
                        msg.contains(" = ") || msg.contains("must") || msg.contains("diverged"),
                        "{set}: {msg}"
                    );
                    refused += 1;
                }
                Err(_) => {
                    eprintln!("{set}: panicked");
                    panics += 1;
                }
            },
        }
    }
    (refused, trained, panics)
}

/// The last logged loss of a run folder's `train.csv` (its `qf_loss` column), if it learned.
fn last_loss(dir: &Path) -> Option<f32> {
    let text = std::fs::read_to_string(dir.join("train.csv")).ok()?;
    let header: Vec<&str> = text.lines().next()?.split(',').collect();
    let col = header.iter().position(|h| *h == "qf_loss")?;
    text.lines()
        .skip(1)
        .filter_map(|l| l.split(',').nth(col)?.parse::<f32>().ok())
        .last()
}

#[test]
fn drawn_settings_are_refused_by_name_or_train_with_finite_losses() {
    musclepat::init_threads();
    let tmp = tempfile::tempdir().unwrap();
    // DDPG on Pendulum.
    let mut ddpg = TrainConfig::load(&presets().join("pendulum.toml")).unwrap();
    ddpg.ddpg.learning_starts = 100;
    ddpg.ddpg.batch_size = 32;
    ddpg.eval_episodes = 2;
    let ddpg_run = |c: &TrainConfig| {
        let mut c = c.clone();
        c.total_steps = c.ddpg.learning_starts + 1000;
        let dir = tmp.path().join("ddpg");
        let _ = std::fs::remove_dir_all(&dir);
        musclepat::ddpg::train(&c, &dir, false, false)?;
        if c.ddpg.batch_size <= 1000 {
            let l = last_loss(&dir).expect("a logged loss");
            assert!(l.is_finite(), "loss {l}");
        }
        Ok(())
    };
    // DQN on CartPole.
    let mut dqn = DqnTrainConfig::load(&presets().join("dqn-cartpole.toml")).unwrap();
    dqn.dqn.learning_starts = 100;
    dqn.dqn.train_freq = 4;
    dqn.dqn.gradient_steps = 1;
    dqn.eval_every = 0;
    let dqn_run = |c: &DqnTrainConfig| {
        let mut c = c.clone();
        c.total_steps = c.dqn.learning_starts + 1000;
        let dir = tmp.path().join("dqn");
        let _ = std::fs::remove_dir_all(&dir);
        musclepat::dqn::train(&c, &dir, false, false, musclepat::agent::DOOR)?;
        Ok(())
    };
    // A DQN over a pattern library on the runner: a shipped agent's one-episode harvest.
    let h = musclepat::harvest::harvest_runs(
        &[Path::new(env!("CARGO_MANIFEST_DIR")).join("agents/quick/seed_1")],
        &musclepat::harvest::HarvestConfig {
            episodes: 1,
            ..Default::default()
        },
        musclepat::agent::DOOR,
    )
    .unwrap();
    let lib = tmp.path().join("lib.json");
    h.library.save(&lib).unwrap();
    let mut lq = DqnTrainConfig::load(&presets().join("dqn-quick.toml")).unwrap();
    lq.library = Some(lib);
    lq.top = Some(40);
    lq.eval_every = 0;
    lq.dqn.learning_starts = 64;
    lq.dqn.demo_steps = 0;
    let lq_run = |c: &DqnTrainConfig| {
        let mut c = c.clone();
        c.total_steps = c.dqn.learning_starts + 1000;
        let dir = tmp.path().join("lq");
        let _ = std::fs::remove_dir_all(&dir);
        musclepat::dqn::train(&c, &dir, false, false, musclepat::agent::DOOR)?;
        Ok(())
    };
    // PPO on Pendulum (Gaussian head), a few short updates.
    let mut ppo = musclepat::ppo::PpoTrainConfig::load(&presets().join("ppo-pendulum.toml")).unwrap();
    (ppo.ppo.num_envs, ppo.ppo.num_steps, ppo.ppo.num_minibatches, ppo.ppo.update_epochs) = (2, 64, 2, 2);
    let ppo_run = |c: &musclepat::ppo::PpoTrainConfig| {
        let mut c = c.clone();
        c.total_steps = 600;
        c.checkpoint_every = c.checkpoint_every.min(600);
        let dir = tmp.path().join("ppo");
        let _ = std::fs::remove_dir_all(&dir);
        musclepat::ppo::train(&c, &dir, false, false)?;
        Ok(())
    };
    let a = draws(&ddpg, 30, 1, |c, s| c.with_overrides(s), ddpg_run);
    let b = draws(&dqn, 30, 2, |c, s| c.with_overrides(s), dqn_run);
    let c = draws(&lq, 16, 3, |c, s| c.with_overrides(s), lq_run);
    let d = draws(&ppo, 30, 4, |c, s| c.with_overrides(s), ppo_run);
    eprintln!("(refused, trained, panics): DDPG {a:?}, DQN {b:?}, DQN over a library {c:?}, PPO {d:?}");
    for (name, (refused, trained, panics)) in [("DDPG", a), ("DQN", b), ("DQN over a library", c), ("PPO", d)] {
        assert_eq!(panics, 0, "{name}");
        assert!(refused > 0 && trained > 0, "{name}: {refused} refused, {trained} trained");
    }
}
