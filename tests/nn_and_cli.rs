//! Networks (seeded init, heads, layer norm, activations) and the CLI's env tools.
use musclepat::nn::{Activation, Head, Mlp, MlpConfig};
use musclepat::util::rng;
use std::path::Path;
use std::process::Command;

fn cfg(act: Activation, ln: bool, head: Head) -> MlpConfig {
    MlpConfig {
        hidden: vec![16, 16],
        activation: act,
        layer_norm: ln,
        layer_norm_primitives: false,
        head,
        final_init: 3e-3,
    }
}

#[test]
fn same_seed_same_network_every_activation_and_head() {
    for act in [Activation::Relu, Activation::Elu, Activation::Selu, Activation::Tanh] {
        for ln in [false, true] {
            let c = cfg(act, ln, Head::Sigmoid);
            let a = Mlp::new(5, 3, &c, &mut rng(7, 0)).unwrap();
            let b = Mlp::new(5, 3, &c, &mut rng(7, 0)).unwrap();
            let x = [0.3, -1.0, 2.0, 0.5, 0.0];
            let (ya, yb) = (a.forward_row(&x).unwrap(), b.forward_row(&x).unwrap());
            assert_eq!(ya, yb);
            assert!(
                ya.iter().all(|v| (0.0..=1.0).contains(v)),
                "{act:?} sigmoid head out of range: {ya:?}"
            );
        }
    }
    let tanh = cfg(
        Activation::Relu,
        false,
        Head::Tanh {
            low: vec![-2.0],
            high: vec![4.0],
        },
    );
    let net = Mlp::new(2, 1, &tanh, &mut rng(1, 0)).unwrap();
    let y = net.forward_row(&[100.0, -100.0]).unwrap()[0];
    assert!((-2.0..=4.0).contains(&y));
    assert!(
        Mlp::new(2, 2, &tanh, &mut rng(1, 0)).is_err(),
        "bounds of the wrong width are an error"
    );
}

#[test]
fn gradients_flow_through_layer_norm_and_selu() {
    let c = cfg(Activation::Selu, true, Head::Linear);
    let net = Mlp::new(4, 1, &c, &mut rng(3, 0)).unwrap();
    let x = candle_core::Tensor::from_slice(&[0.1f32, 0.2, -0.3, 0.4, 1.0, 0.0, 0.5, -0.5], (2, 4), &candle_core::Device::Cpu).unwrap();
    let loss = net.forward(&x).unwrap().sqr().unwrap().mean_all().unwrap();
    let g = loss.backward().unwrap();
    for (name, v) in net.named_vars() {
        assert!(g.get(v.as_tensor()).is_some(), "no gradient for {name}");
    }
}

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_musclepat"))
}

#[test]
fn env_info_and_rollout_work_for_every_env() {
    let out = bin().args(["env", "info", "--env", "runner"]).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success());
    let row = |i: usize, name: &str| format!("\n{i:>5}  {name}");
    assert!(
        text.starts_with("runner: 41 observations, 18 continuous actions")
            && text.contains(&row(2, "pelvis_ty"))
            && text
                .lines()
                .any(|l| l.starts_with("    0  hamstrings_r") && l.ends_with("  0 to 1"))
            && text.contains(&row(17, "tib_ant_l"))
            && !text.contains("Box {"),
        "{text}"
    );
    let out = bin()
        .args(["env", "info", "--env", "runner", "--features", "--history", "1", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let obs = v["observations"].as_array().unwrap();
    assert_eq!(
        (obs.len(), obs[1].as_str(), obs[97].as_str()),
        (98, Some("pelvis_y"), Some("prev_obstacle_r_t-4"))
    );
    assert_eq!(v["actions"]["names"].as_array().unwrap().len(), 18);
    assert_eq!(v["actions"]["space"]["high"][17], 1.0);
    let out = bin().args(["env", "info", "--env", "cartpole", "--json"]).output().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["actions"]["space"]["discrete"], 2);
    let dir = tempfile::tempdir().unwrap();
    let acts = dir.path().join("a.csv");
    std::fs::write(&acts, "torque\n0.5\n-1\n2\n").unwrap();
    let obs = dir.path().join("obs.csv");
    let st = bin()
        .args(["env", "rollout", "--env", "pendulum", "--seed", "3", "--actions"])
        .arg(&acts)
        .arg("--out")
        .arg(&obs)
        .status()
        .unwrap();
    assert!(st.success());
    let csv = std::fs::read_to_string(&obs).unwrap();
    assert!(csv.starts_with("step,cos_theta,sin_theta,theta_dot,reward"));
    assert_eq!(csv.lines().count(), 1 + 1 + 3);
    // Bad input: NaN action row and a missing file are errors naming the file.
    std::fs::write(&acts, "NaN\n").unwrap();
    let out = bin()
        .args(["env", "rollout", "--env", "pendulum", "--actions"])
        .arg(&acts)
        .arg("--out")
        .arg(&obs)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("a.csv"));
    let out = bin()
        .args(["env", "rollout", "--env", "cartpole", "--actions", "/no/such.csv", "--out"])
        .arg(&obs)
        .output()
        .unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("/no/such.csv"));
    let out = bin().args(["env", "info", "--env", "mujoco"]).output().unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("unknown env"));
}

/// `env rollout --set runner.KEY=VALUE` replays on other runner physics (here the implicit
/// coupling at one substep, a different trajectory); an unknown key is an error naming it.
#[test]
fn env_rollout_takes_runner_settings() {
    let dir = tempfile::tempdir().unwrap();
    let roll = |name: &str, sets: &[&str]| {
        let out = dir.path().join(name);
        let mut cmd = bin();
        cmd.args([
            "env",
            "rollout",
            "--env",
            "runner",
            "--difficulty",
            "2",
            "--seed",
            "4",
            "--steps",
            "20",
            "--out",
        ])
        .arg(&out);
        for s in sets {
            cmd.args(["--set", s]);
        }
        let o = cmd.output().unwrap();
        (
            o.status.success(),
            String::from_utf8_lossy(&o.stderr).to_string(),
            std::fs::read_to_string(&out).ok(),
        )
    };
    let (ok, err, default) = roll("default.csv", &[]);
    assert!(ok, "{err}");
    // Held tension sets its limits at the substep's start: the other value is refused by name.
    let (ok, err, _) = roll("held.csv", &["runner.substeps=2", "runner.muscle_coupling=held"]);
    assert!(!ok && err.contains("runner.limits"), "{err}");
    let (ok, err, held) = roll(
        "held.csv",
        &["runner.substeps=2", "runner.muscle_coupling=held", "runner.limits=substep_start"],
    );
    assert!(ok, "{err}");
    let (default, held) = (default.unwrap(), held.unwrap());
    assert_eq!(default.lines().next(), held.lines().next(), "same columns");
    assert_ne!(
        default, held,
        "held tension is another integrator than the default implicit coupling"
    );
    let (ok, err, _) = roll("bad.csv", &["runner.no_such=1"]);
    assert!(!ok && err.contains("runner.no_such"), "{err}");
    let (ok, err, _) = roll("bad2.csv", &["runner.muscle_coupling=bogus"]);
    assert!(!ok && err.contains("bogus"), "{err}");
}

/// `env compare DIR` replays the shipped OpenSim rollouts: the tables, one JSON object per
/// measurement, another physics by `--set`, and a missing folder named.
#[test]
fn env_compare_prints_the_fidelity_tables() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/opensim");
    let o = bin().args(["env", "compare"]).arg(&dir).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && text.contains("zeros_200") && text.contains("signs agreeing"),
        "{text}"
    );
    let o = bin()
        .args(["env", "compare", "--json", "--set", "runner.contact=rigid"])
        .arg(&dir)
        .output()
        .unwrap();
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(o.status.success() && lines.len() > 100, "{} measurements", lines.len());
    assert!(lines.iter().all(|m| m["name"].is_string() && m["unit"].is_string()));
    let o = bin().args(["env", "compare", "no/such/folder"]).output().unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("no/such/folder"));
}

/// `env rollout --actions-out` -> `harvest --from-actions` -> `patterns show/stats/merge`.
#[test]
fn harvest_and_patterns_commands() {
    let dir = tempfile::tempdir().unwrap();
    let acts = dir.path().join("taken.csv");
    let obs = dir.path().join("obs.csv");
    let st = bin()
        .args(["env", "rollout", "--env", "runner", "--seed", "1", "--steps", "30", "--out"])
        .arg(&obs)
        .arg("--actions-out")
        .arg(&acts)
        .status()
        .unwrap();
    assert!(st.success());
    let lib = dir.path().join("lib.json");
    let out = bin()
        .arg("harvest")
        .arg("--from-actions")
        .arg(&acts)
        .arg("--out")
        .arg(&lib)
        .arg("--json")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let steps = v["total_steps"].as_u64().unwrap();
    assert!((1..=30).contains(&steps), "{v}");
    for key in [
        "unique",
        "folded_unique",
        "legs_unique",
        "singletons",
        "top8_share",
        "pareto_exponent",
        "saturation",
    ] {
        assert!(v.get(key).is_some(), "missing {key} in {v}");
    }
    let out = bin().args(["patterns", "stats", "--json"]).arg(&lib).output().unwrap();
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(s["total_steps"].as_u64(), Some(steps));
    let paper = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("patterns/paper-top8.json");
    let out = bin().args(["patterns", "show", "--top", "2"]).arg(&paper).output().unwrap();
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(table.contains("| 1 | `110100001101001110` | 8.1 | 8.1 |"), "{table}");
    assert!(table.contains("| 2 | `110100001100000110` | 4.5 | 12.6 |"), "{table}");
    assert!(!table.contains("| 3 |"));
    let out = bin()
        .args(["patterns", "show", "--legs", "--format", "csv"])
        .arg(&paper)
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("id,pattern,count,percent,cumulative_percent\n1,110100001,"));
    let merged = dir.path().join("merged.json");
    let st = bin()
        .args(["patterns", "merge"])
        .arg(&lib)
        .arg(&paper)
        .arg("--out")
        .arg(&merged)
        .status()
        .unwrap();
    assert!(st.success());
    let out = bin().args(["patterns", "stats", "--json"]).arg(&merged).output().unwrap();
    let m: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(m["total_steps"].as_u64(), Some(steps + 1000));
    assert_eq!(m["partial"].as_bool(), Some(true));
    // Bad input: a run folder that does not exist, a malformed library.
    let out = bin().args(["harvest", "/no/such/run", "--out"]).arg(&lib).output().unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("/no/such/run"));
    std::fs::write(&lib, "{\"format\": \"musclepat-pattern-library\", \"version\": 1}").unwrap();
    let out = bin().args(["patterns", "show"]).arg(&lib).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("lib.json"), "{err}");
}

/// The DQN, plot and pipeline commands parse and run (CartPole, the shipped library).
#[test]
fn dqn_plot_and_pipeline_commands() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("cp");
    let out = bin()
        .args([
            "dqn",
            "--env",
            "cartpole",
            "--steps",
            "1500",
            "--set",
            "dqn.learning_starts=200",
            "--out",
        ])
        .arg(&run)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("seed 0: 1500 decisions (each held 1 env steps)"));
    let out = bin()
        .args(["eval", "--episodes", "2", "--json", "--run"])
        .arg(&run)
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["agent"], "dqn");
    assert_eq!(v["unit"], "return");
    assert!(v["value"].as_f64().unwrap() > 0.0);
    // A DQN has no actor: asking for its target actor is an error naming the folder.
    let out = bin().args(["eval", "--target-actor", "--run"]).arg(&run).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("--target-actor is for DDPG") && err.contains("cp"),
        "{err}"
    );
    let paper = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("patterns/paper-top8.json");
    let png = dir.path().join("p.png");
    let st = bin()
        .args(["plot", "pareto", "--fold", "--library"])
        .arg(&paper)
        .arg("--out")
        .arg(&png)
        .status()
        .unwrap();
    assert!(st.success() && png.exists());
    let md = dir.path().join("t.md");
    let st = bin()
        .args(["plot", "table", "--library"])
        .arg(&paper)
        .arg("--out")
        .arg(&md)
        .status()
        .unwrap();
    assert!(st.success() && md.exists() && dir.path().join("t.csv").exists());
    let curves = dir.path().join("c.svg");
    let st = bin().args(["plot", "curves"]).arg(&run).arg("--out").arg(&curves).status().unwrap();
    assert!(st.success() && curves.exists());
    // A continuous env needs a library; an unknown pipeline preset is an error.
    let out = bin()
        .args(["dqn", "--env", "runner", "--steps", "10", "--out"])
        .arg(dir.path().join("x"))
        .output()
        .unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("--library"));
    let out = bin()
        .args(["pipeline", "--preset", "nope", "--out"])
        .arg(dir.path().join("y"))
        .output()
        .unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("nope"));
    // MUSCLEPAT_PRESETS names a folder to read presets from; set but empty, it is unset.
    let unknown = |presets: &std::ffi::OsStr| {
        let out = bin()
            .env("MUSCLEPAT_PRESETS", presets)
            .args(["pipeline", "--preset", "nope", "--out"])
            .arg(dir.path().join("y"))
            .output()
            .unwrap();
        assert!(!out.status.success());
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let err = unknown("".as_ref());
    assert!(err.contains("unknown preset \"pipeline-nope\" (shipped:"), "{err}");
    let err = unknown(dir.path().as_os_str());
    assert!(err.contains("MUSCLEPAT_PRESETS") && err.contains("pipeline-nope.toml"), "{err}");
}

/// `--resume` alone continues on the config the run saved; a different preset is refused.
#[test]
fn a_bare_resume_continues_on_the_saved_config() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("cp");
    let first = bin()
        .args([
            "ppo",
            "--env",
            "cartpole",
            "--steps",
            "4096",
            "--set",
            "checkpoint_every=2048",
            "--out",
        ])
        .arg(&run)
        .output()
        .unwrap();
    assert!(first.status.success(), "{}", String::from_utf8_lossy(&first.stderr));
    let csv = std::fs::read(run.join("seed_0/train.csv")).unwrap();
    let again = bin().args(["ppo", "--resume", "--out"]).arg(&run).output().unwrap();
    assert!(again.status.success(), "{}", String::from_utf8_lossy(&again.stderr));
    assert!(String::from_utf8_lossy(&again.stdout).contains("seed 0: 4096 env steps (a decision every"));
    assert_eq!(std::fs::read(run.join("seed_0/train.csv")).unwrap(), csv);
    let other = bin()
        .args(["ppo", "--resume", "--preset", "ppo-pendulum", "--out"])
        .arg(&run)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&other.stderr);
    assert!(!other.status.success() && err.contains("config differs"), "{err}");
}

#[test]
fn a_closed_stdout_ends_quietly_instead_of_panicking() {
    // `musclepat env info | head -1`: the reader goes away after one line.
    let mut child = bin()
        .args(["env", "info", "--env", "runner", "--features", "--history", "1"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert_ne!(out.status.code(), Some(101), "{err}");
}

#[test]
fn a_folder_written_as_one_unit_survives_a_crash_between_its_renames() {
    use musclepat::util::{recover_folder, write_folder_atomic};
    let root = tempfile::tempdir().unwrap();
    let ck = root.path().join("checkpoint");
    let write = |step: &str| {
        write_folder_atomic(&ck, |tmp| {
            std::fs::write(tmp.join("model"), step)?;
            std::fs::write(tmp.join("state"), step)?;
            Ok(())
        })
    };
    write("1").unwrap();
    write("2").unwrap();
    assert_eq!(std::fs::read_to_string(ck.join("model")).unwrap(), "2");
    let names: Vec<_> = std::fs::read_dir(root.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names, vec![std::ffi::OsString::from("checkpoint")], "no leftovers");
    // A crash after the old copy moved aside and before the new one moved in.
    std::fs::rename(&ck, root.path().join(".checkpoint.old")).unwrap();
    std::fs::create_dir(root.path().join(".checkpoint.new")).unwrap();
    std::fs::write(root.path().join(".checkpoint.new/model"), "3").unwrap();
    recover_folder(&ck).unwrap();
    assert_eq!(std::fs::read_to_string(ck.join("model")).unwrap(), "2");
    assert_eq!(std::fs::read_to_string(ck.join("state")).unwrap(), "2");
    // A crash in `fill` leaves the last whole copy in place; the next write replaces the half one.
    let err = write_folder_atomic(&ck, |tmp| {
        std::fs::write(tmp.join("model"), "4")?;
        anyhow::bail!("killed")
    });
    assert!(err.is_err());
    assert_eq!(std::fs::read_to_string(ck.join("model")).unwrap(), "2");
    write("5").unwrap();
    assert_eq!(std::fs::read_to_string(ck.join("state")).unwrap(), "5");
    assert!(!root.path().join(".checkpoint.new").exists());
}

/// One grammar: contradictions refused naming both flags, bad input named, `--run` / `--library`
/// accepted where a folder or library was positional, and `train` taking any learner's preset.
#[test]
fn the_cli_refuses_contradictions_and_names_bad_input() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let fails_with = |args: &[&str], needles: &[&str]| {
        let out = bin().args(args).current_dir(root).env("RUST_BACKTRACE", "0").output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        for n in needles {
            assert!(err.contains(n), "{args:?}: {err} lacks {n:?}");
        }
    };
    let out = dir.path().join("x");
    let out = out.to_str().unwrap();
    fails_with(
        &[
            "eval",
            "--run",
            "agents/quick/seed_0",
            "--conditions",
            "round2",
            "--difficulty",
            "0",
        ],
        &["--conditions", "--difficulty"],
    );
    fails_with(
        &["ppo", "--preset", "ppo-runner", "--config", "presets/ppo-runner.toml", "--out", out],
        &["--preset", "--config"],
    );
    fails_with(
        &["eval", "--run", "agents/quick/seed_0", "--against", "/no/such/agent"],
        &["--against /no/such/agent"],
    );
    fails_with(
        &[
            "eval",
            "--run",
            "agents/quick/seed_0",
            "--episodes",
            "1",
            "--set",
            "runner.max_obstacles=abc",
        ],
        &["runner.max_obstacles=abc"],
    );
    fails_with(
        &["train", "--preset", "pipeline-quick", "--out", out],
        &["musclepat pipeline --preset quick"],
    );
    fails_with(
        &[
            "train",
            "--preset",
            "dqn-cartpole",
            "--init-from",
            "agents/quick/seed_0",
            "--out",
            out,
        ],
        &["--init-from"],
    );
    let narrow = dir.path().join("narrow.csv");
    std::fs::write(&narrow, "0.1,0.9\n").unwrap();
    fails_with(
        &["harvest", "--from-actions", narrow.to_str().unwrap(), "--out", out],
        &["narrow.csv: line 1 has 2 numbers, expected 18"],
    );
    // A preset knows its learner: `train --preset ppo-cartpole` trains PPO.
    let st = bin()
        .args([
            "train",
            "--preset",
            "ppo-cartpole",
            "--steps",
            "512",
            "--no-tensorboard",
            "--out",
            out,
        ])
        .status()
        .unwrap();
    assert!(st.success());
    let cfg = std::fs::read_to_string(dir.path().join("x/seed_0/config.toml")).unwrap();
    assert!(cfg.starts_with("learner = \"ppo\""), "{cfg}");
    // `--library` where the library was positional, and the positional form still.
    for args in [
        ["patterns", "stats", "--library", "patterns/sprint0-r2.json"],
        ["patterns", "stats", "patterns/sprint0-r2.json", "--json"],
    ] {
        let out = bin().args(args).current_dir(root).output().unwrap();
        assert!(
            out.status.success() && String::from_utf8_lossy(&out.stdout).contains("unique"),
            "{args:?}"
        );
    }
    // A config file may rely on the command's flags (its jump start on `--demo`): validated
    // once the flags are in, and an error names the file.
    let cfg_path = dir.path().join("jump.toml");
    let teacher = std::fs::read_to_string(root.join("agents/sprint-felt/seed_0/config.toml")).unwrap();
    // Its physics as saved (a saved config predating `foot_release` ran each sphere on its own).
    let runner = teacher[teacher.find("[runner]").unwrap()..teacher.find("[ppo]").unwrap()].replacen(
        "[runner]\n",
        "[runner]\nfoot_release = \"per_sphere\"\n",
        1,
    );
    std::fs::write(
        &cfg_path,
        format!(
            "env = \"runner\"\ntotal_steps = 20\ncheckpoint_every = 20\n{runner}\n[dqn]\naction_repeat = 4\nlearning_starts = 1000\njump_start = 5\n"
        ),
    )
    .unwrap();
    let cfg_arg = cfg_path.to_str().unwrap();
    let jump = dir.path().join("jump");
    let jump = jump.to_str().unwrap();
    fails_with(
        &["dqn", "--config", cfg_arg, "--library", "patterns/sprint0-r2.json", "--out", jump],
        &[
            "jump.toml with the command's flags",
            "dqn.jump_start = 5: must be 0 unless a demonstrator",
        ],
    );
    let st = bin()
        .args(["dqn", "--config", cfg_arg, "--library", "patterns/sprint0-r2.json", "--out", jump])
        .args(["--demo", "agents/sprint-felt/seed_0/best", "--no-tensorboard"])
        .current_dir(root)
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(st.success());
    assert!(dir.path().join("jump/seed_0/train.csv").exists());
}
