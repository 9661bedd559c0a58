//! Where the runner and the 2017 env part on one open-loop rollout recorded with
//! `python -m musclepat.opensim record --internals`: per step, the joint angles, each muscle's
//! activation and fibre length here beside OpenSim's.
//!
//! `cargo run --release --example opensim_internals -- ROLLOUT.json [STEPS] [--set runner.KEY=VALUE]...`
use anyhow::{Context, Result};
use musclepat::env::runner::reference::ReferenceRollout;
use musclepat::env::{Env, RunEnv, RunnerConfig};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args.first().context("give a rollout file")?;
    if path == "--air" {
        // The pelvis held 1.5 m up (no contact): joint angles here beside OpenSim's under the
        // same excitations (`--air ACTIONS.csv OPENSIM.json`, the OpenSim side written by a
        // replay with the pelvis coordinates locked).
        let text = std::fs::read_to_string(args.get(1).context("actions csv")?)?;
        let acts: Vec<Vec<f32>> = text
            .lines()
            .map(|l| l.split(',').filter_map(|x| x.trim().parse().ok()).collect())
            .collect();
        let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(args.get(2).context("opensim json")?)?)?;
        let sets: Vec<String> = args.iter().skip(3).filter(|a| *a != "--set").cloned().collect();
        let cfg = runner_with(&sets)?;
        let mut env = RunEnv::new(cfg);
        env.set_stop_at_falls(false);
        env.reset(Some(0));
        env.set_pose([-0.05, 0.0, 1.5], [[0.0; 3]; 2]);
        env.fix_pelvis();
        let (mut sq, mut n) = (0.0, 0);
        for (k, row) in v["q"].as_array().context("q")?.iter().enumerate() {
            env.step(&acts[k])?;
            let q = env.joint_angles();
            let theirs: Vec<f64> = row.as_array().context("row")?.iter().filter_map(|x| x.as_f64()).collect();
            let ours = [q[0][0], q[0][1], q[0][2], q[1][0], q[1][1], q[1][2]];
            if k < 30 {
                sq += (0..6).map(|i| (theirs[i] - ours[i]).powi(2)).sum::<f64>();
                n += 6;
            }
            if k % 5 == 4 {
                let j: Vec<String> = (0..6).map(|i| format!("{:+.3}/{:+.3}", theirs[i], ours[i])).collect();
                println!("step {:>3}: {}", k + 1, j.join(" "));
            }
        }
        println!("joint RMS over 0.3 s in the air: {:.4} rad", (sq / n as f64).sqrt());
        return Ok(());
    }
    if path == "--knee" {
        // The right knee alone (pelvis held in the air, every other joint locked) under one
        // muscle at full excitation, beside OpenSim's (`--knee OPENSIM.json [--set ..]`).
        let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(args.get(1).context("opensim json")?)?)?;
        let sets: Vec<String> = args.iter().skip(2).filter(|a| *a != "--set").cloned().collect();
        let cfg = runner_with(&sets)?;
        for (mus, trace) in v.as_object().context("object")? {
            let m: i64 = mus.parse()?;
            let mut env = RunEnv::new(cfg.clone());
            env.set_stop_at_falls(false);
            env.reset(Some(0));
            env.set_pose([-0.05, 0.0, 1.5], [[0.0; 3]; 2]);
            env.fix_pelvis();
            for (side, joint) in [(0, 0), (0, 2), (1, 0), (1, 1), (1, 2)] {
                env.lock_joint(side, joint);
            }
            let mut a = [0.0f32; 18];
            if m >= 0 {
                a[m as usize] = 1.0;
            }
            let shown = m.max(1) as usize;
            let rows = trace.as_array().context("trace")?;
            for (k, row) in rows.iter().enumerate() {
                env.step(&a)?;
                // A row: the knee angle alone, or [knee, knee speed, fibre, tendon force, activation, fibre speed].
                let t: Vec<f64> = row.as_array().map_or_else(
                    || vec![row.as_f64().unwrap_or(f64::NAN)],
                    |r| r.iter().filter_map(|x| x.as_f64()).collect(),
                );
                if ![4, 9, 14, 19, 29, 59].contains(&k) {
                    continue;
                }
                let (q, qd) = (env.joint_angles()[0][1], env.joint_speeds()[0][1]);
                let mut line = format!("muscle {m:>2} step {:>2}: knee {:+.4}/{q:+.4}", k + 1, t[0]);
                if t.len() >= 5 {
                    line += &format!(
                        "  speed {:+.3}/{qd:+.3}  fibre({shown}) {:.4}/{:.4}  act {:.3}/{:.3}  tendon(OpenSim) {:.1} N",
                        t[1],
                        t[2],
                        env.fibre_lengths()[shown],
                        t[4],
                        env.activations()[shown],
                        t[3]
                    );
                }
                println!("{line}");
            }
        }
        return Ok(());
    }
    if path == "--fv" {
        // Fibre velocity from force balance here at OpenSim's muscle states (activation, fibre
        // and musculotendon lengths) beside OpenSim's own `getFiberVelocity`.
        let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(args.get(1).context("a states file")?)?)?;
        let model = musclepat::env::runner::model::Model::get();
        let names = musclepat::env::runner::muscle_names();
        let mut worst = vec![(0.0f64, 0usize, 0.0f64, 0.0f64); 18];
        for row in v.as_array().context("an array")? {
            let g = |k: &str| row[k].as_f64().unwrap_or(f64::NAN);
            let m = row["m"].as_u64().unwrap_or(0) as usize;
            let ours = musclepat::env::runner::muscles::fibre_velocity(&model.muscles[m], g("a"), g("lm"), g("lmt"));
            let d = (ours - g("v")).abs();
            if d > worst[m].0 {
                worst[m] = (d, row["step"].as_u64().unwrap_or(0) as usize, g("v"), ours);
            }
        }
        for (m, (d, step, theirs, ours)) in worst.iter().enumerate() {
            println!(
                "{:<12} largest |ours - OpenSim| {d:.4} m/s at step {step} ({theirs:+.4} / {ours:+.4})",
                names[m]
            );
        }
        return Ok(());
    }
    if path == "--limits" {
        // The joint-limit torques here at the (joint, q, qd) of a file beside OpenSim's.
        let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(args.get(1).context("a limits file")?)?)?;
        let model = musclepat::env::runner::model::Model::get();
        for row in v.as_array().context("an array")? {
            let (j, q, qd) = (
                row["joint"].as_u64().unwrap_or(0) as usize,
                row["q"].as_f64().unwrap_or(0.0),
                row["qd"].as_f64().unwrap_or(0.0),
            );
            let ours = musclepat::env::runner::limit_torque(&model.limits[j], q, qd);
            println!(
                "joint {j} q {q:+.2} qd {qd:+.1}: OpenSim {:+9.3} ours {ours:+9.3}",
                row["f"].as_f64().unwrap_or(f64::NAN)
            );
        }
        return Ok(());
    }
    if path == "--lengths" {
        // Path lengths here at the poses of a file of `{"q": [hip, knee, ankle], "L": [9]}`
        // (OpenSim's right-leg lengths), side by side.
        let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(args.get(1).context("a lengths file")?)?)?;
        let model = musclepat::env::runner::model::Model::get();
        for row in v.as_array().context("an array")? {
            let q: Vec<f64> = row["q"].as_array().context("q")?.iter().filter_map(|x| x.as_f64()).collect();
            let frames = musclepat::env::runner::muscle_path::LegFrames::new(model, [q[0], q[1], q[2]]);
            let line: Vec<String> = (0..9)
                .map(|m| {
                    let (l, _) = musclepat::env::runner::muscle_path::path_length(&model.muscles[m], &frames);
                    format!("{:+.4}", l - row["L"][m].as_f64().unwrap_or(f64::NAN))
                })
                .collect();
            println!("{:.2} {:+.2}  ours - OpenSim: {}", q[0], q[1], line.join(" "));
            if let Some(r) = row["R"].as_array() {
                let arms: Vec<String> = (0..9)
                    .map(|m| {
                        let (_, dl) = musclepat::env::runner::muscle_path::path_length(&model.muscles[m], &frames);
                        let axis = row["axis"].as_u64().unwrap_or(1) as usize;
                        format!("{:+.4}/{:+.4}", r[m].as_f64().unwrap_or(f64::NAN), -dl[axis])
                    })
                    .collect();
                println!("      moment arms OpenSim/ours: {}", arms.join(" "));
            }
        }
        return Ok(());
    }
    let steps: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(20);
    let sets: Vec<String> = args.iter().skip_while(|a| *a != "--set").skip(1).step_by(2).cloned().collect();
    #[derive(serde::Serialize, serde::Deserialize)]
    struct RunnerOnly {
        runner: RunnerConfig,
    }
    let cfg = musclepat::util::apply_overrides(
        &RunnerOnly {
            runner: RunnerConfig::default(),
        },
        &sets,
    )?
    .runner;
    let r = ReferenceRollout::load(path.as_ref())?;
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path)?)?;
    let mut env = RunEnv::new(RunnerConfig { difficulty: 0, ..cfg });
    env.set_stop_at_falls(false);
    env.reset(Some(0));
    let names = musclepat::env::runner::muscle_names();
    for k in 0..steps.min(r.actions.len()) {
        let s = env.step(&r.actions[k])?;
        let o = &s.observation;
        let theirs = &r.observations[k + 1];
        let int = &v["steps"][k]["internals"];
        println!(
            "step {:>3}  pelvis x {:.3}/{:.3} vx {:.2}/{:.2}  joints (OpenSim/ours):",
            k + 1,
            theirs[1],
            o[1],
            theirs[4],
            o[4]
        );
        let j: Vec<String> = (6..12).map(|i| format!("{:+.3}/{:+.3}", theirs[i], o[i])).collect();
        println!("    {}", j.join("  "));
        if int.is_null() {
            continue;
        }
        let model = musclepat::env::runner::model::Model::get();
        let q_os = [[theirs[6], theirs[7], theirs[8]], [theirs[9], theirs[10], theirs[11]]];
        for m in 0..18 {
            let mus = &model.muscles[m];
            let frames = musclepat::env::runner::muscle_path::LegFrames::new(model, q_os[mus.side]);
            let (lmt, _) = musclepat::env::runner::muscle_path::path_length(mus, &frames);
            let l_os = int["fibre_length"][m].as_f64().unwrap_or(f64::NAN);
            let ours_at_os = mus.fmax * musclepat::env::runner::muscles::tendon_force_norm(mus, l_os, lmt);
            let a = int["activation"][m].as_f64().unwrap_or(f64::NAN);
            let l = int["fibre_length"][m].as_f64().unwrap_or(f64::NAN);
            let f = int["tendon_force"][m].as_f64().unwrap_or(f64::NAN);
            println!(
                "    {:<12} u {:.0}  act {:.3}/{:.3}  fibre {:.4}/{:.4}  tendon OpenSim {:>7.1} N, ours at its state {:>7.1} N",
                names[m],
                r.actions[k][m],
                a,
                env.activations()[m],
                l,
                env.fibre_lengths()[m],
                f,
                ours_at_os
            );
        }
        println!(
            "    contact (OpenSim, on the ground) r {:?} l {:?}",
            int["contact_force"][0], int["contact_force"][1]
        );
        // Ours as the law gives it at our state, on the ground as OpenSim reports it.
        let law = env.contact_law(env.config().foot_release);
        let foot = |s: usize| {
            let [h, t] = law[s];
            format!(
                "[{:+.1}, {:+.1}] (heel {:+.0} N slip {:+.3} m/s, toe {:+.0} N slip {:+.3} m/s)",
                -(h.0[0] + t.0[0]),
                -(h.0[1] + t.0[1]),
                h.0[1],
                h.1,
                t.0[1],
                t.1
            )
        };
        println!("    contact (ours, on the ground)    r {} l {}", foot(0), foot(1));
    }
    Ok(())
}

/// The default runner with `runner.KEY=VALUE` settings, as a training config names them.
fn runner_with(sets: &[String]) -> Result<RunnerConfig> {
    #[derive(serde::Serialize, serde::Deserialize)]
    struct R {
        runner: RunnerConfig,
    }
    let r = R {
        runner: RunnerConfig::default(),
    };
    Ok(musclepat::util::apply_overrides(&r, sets)?.runner)
}
