//! Runner control steps per second: random excitations (each muscle redrawn with probability
//! 0.2 per step, so the gait is not a pure chatter), difficulty 2, one thread, episodes reset
//! as they end. Prints the measured rate beside the reference figures measured on this machine
//! type (the original OpenSim `RunEnv`, MuJoCo, MyoSuite; docs/results.md) and
//! the time split between muscles and rapier. Also runs other settings, among them the rigid
//! physics of the agents saved before the 2017 dynamics (`rigid`: the default must run at
//! no less than 0.8x its rate) and the held tension of earlier versions (`held_substeps2`), each with its
//! speed against the default's in the same run (`ratio_vs_default`), the spread of joint speeds
//! and its joint-angle error from a finer simulation of the same contact
//! (`angle_rms_error_vs_reference_rad`), as measures of how far each is from converged.
//!
//! `cargo bench --bench runner [-- --json] [NAME ...]` (names pick settings beside the default,
//! e.g. `held_substeps2`)
use musclepat::env::runner::tracking_error;
use musclepat::env::{Env, FibreSolver, RunEnv, RunnerConfig};
use rand::Rng;
use std::time::Instant;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

const OPENSIM: f64 = 52.0;
const MUJOCO_WALKER: f64 = 6000.0;
const MYOSUITE: f64 = 750.0;
const TARGET: f64 = 50_000.0;

struct Measured {
    steps_per_s: f64,
    muscles: f64,
    physics: f64,
    episodes: u64,
    blowups: u64,
    qd_p99: f64,
    qd_max: f64,
}

fn measure(cfg: RunnerConfig, secs: f64) -> Measured {
    let mut env = RunEnv::new(cfg);
    let mut rng = musclepat::util::rng(7, 0);
    env.reset(Some(7));
    let mut a = vec![0.5f32; 18];
    let mut step = |env: &mut RunEnv, rng: &mut musclepat::util::Rng, episodes: &mut u64| {
        for v in a.iter_mut() {
            if rng.random::<f32>() < 0.2 {
                *v = rng.random::<f32>();
            }
        }
        let s = env.step(&a).unwrap();
        if s.terminated || s.truncated {
            *episodes += 1;
            env.reset(None);
        }
    };
    let mut episodes = 0;
    for _ in 0..2000 {
        step(&mut env, &mut rng, &mut episodes);
    }
    // Untimed pass for the rate, then a timed pass for the split (the clock reads cost a little).
    let (t0, mut n) = (Instant::now(), 0u64);
    while t0.elapsed().as_secs_f64() < secs {
        for _ in 0..500 {
            step(&mut env, &mut rng, &mut episodes);
        }
        n += 500;
    }
    let steps_per_s = n as f64 / t0.elapsed().as_secs_f64();
    env.set_timing(true);
    let mut speeds = Vec::with_capacity(60_000);
    for _ in 0..10_000 {
        step(&mut env, &mut rng, &mut episodes);
        speeds.extend(env.joint_speeds().iter().flatten().map(|v| v.abs()));
    }
    let t = env.timing().unwrap();
    speeds.sort_by(f64::total_cmp);
    Measured {
        steps_per_s,
        muscles: t.muscles_s / t.total_s,
        physics: t.physics_s / t.total_s,
        episodes,
        blowups: env.blowups(),
        qd_p99: speeds[speeds.len() * 99 / 100],
        qd_max: speeds[speeds.len() - 1],
    }
}

fn main() {
    musclepat::init_threads();
    let json = std::env::args().any(|a| a == "--json");
    // Bare arguments pick variants by name (cargo passes `--bench` itself).
    let only: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    // The default: the 2017 dynamics (Hunt-Crossley feet, continuous activation, ...) on
    // implicit coupling, one substep, Newton fibres.
    let base = RunnerConfig {
        difficulty: 2,
        ..Default::default()
    };
    // The rigid physics of every agent saved before the 2017 dynamics, on its own coupling and
    // on held tension with the regula falsi (the physics of runs older still).
    let rigid = RunnerConfig {
        difficulty: 2,
        ..RunnerConfig::rigid_physics()
    };
    let held = |substeps: usize, solver_iterations: usize| RunnerConfig {
        difficulty: 2,
        substeps,
        solver_iterations,
        ..RunnerConfig::held_physics()
    };
    // The default, its variants, the rigid physics and its variants, held tension (two
    // substeps, the least that is sound; one, which is not) and finer references: the
    // joint-speed spread (p99, max of |qd| over the timed steps) and the tracking error against
    // a finer simulation of the same contact show how far each is from converged.
    let variants = [
        ("default", base.clone()),
        // The default of 2026-12-24: no activation floor, the patella extrapolated, 4 fibre substeps.
        ("physics_2026_12_24", base.clone().on_physics_of_2026_12_24()),
        (
            "substeps2",
            RunnerConfig {
                substeps: 2,
                ..base.clone()
            },
        ),
        (
            "default_substeps4",
            RunnerConfig {
                substeps: 4,
                ..base.clone()
            },
        ),
        ("rigid", rigid.clone()),
        (
            "implicit_regula_falsi",
            RunnerConfig {
                fibre_solver: FibreSolver::RegulaFalsi,
                ..rigid.clone()
            },
        ),
        (
            "implicit_iterations2",
            RunnerConfig {
                solver_iterations: 2,
                ..rigid.clone()
            },
        ),
        (
            "implicit_substeps2",
            RunnerConfig {
                substeps: 2,
                ..rigid.clone()
            },
        ),
        ("held_substeps2", held(2, 1)),
        (
            "held_substeps2_newton",
            RunnerConfig {
                fibre_solver: FibreSolver::Newton,
                ..held(2, 1)
            },
        ),
        ("held_substeps1", held(1, 1)),
        ("held_substeps4", held(4, 1)),
        ("held_substeps16_reference", held(16, 2)),
    ];
    // The Hunt-Crossley variants against themselves at 8 substeps; the rigid variants against
    // held tension at 16 substeps and 2 iterations.
    let rigid_reference = held(16, 2);
    let mut default_rate = 0.0;
    let mut rigid_rate = None;
    for (name, cfg) in variants {
        // The default always runs: it is every other setting's baseline (`ratio_vs_default`).
        if name != "default" && !only.is_empty() && !only.iter().any(|o| o == name) {
            continue;
        }
        let (sub, it) = (cfg.substeps, cfg.solver_iterations);
        // 20 starts, the first 0.3 s (see `tracking_error`).
        let reference = if cfg.contact == musclepat::env::ContactModel::HuntCrossley {
            RunnerConfig {
                substeps: 8,
                ..cfg.clone()
            }
        } else {
            rigid_reference.clone()
        };
        let angle_error = tracking_error(&cfg, &reference, 20, 30).unwrap();
        let m = measure(cfg, 4.0);
        if name == "default" {
            default_rate = m.steps_per_s;
        }
        if name == "rigid" {
            rigid_rate = Some(m.steps_per_s);
        }
        if json {
            println!(
                "{}",
                serde_json::json!({"name": format!("runner_{name}"), "value": m.steps_per_s, "unit": "steps/s", "steps_per_s": m.steps_per_s,
                    "substeps": sub, "solver_iterations": it, "difficulty": 2, "muscle_share": m.muscles, "physics_share": m.physics,
                    "episodes": m.episodes, "blowups": m.blowups, "joint_speed_p99": m.qd_p99, "joint_speed_max": m.qd_max, "angle_rms_error_vs_reference_rad": angle_error, "ratio_vs_opensim": m.steps_per_s / OPENSIM,
                    "ratio_vs_mujoco_walker2d": m.steps_per_s / MUJOCO_WALKER, "ratio_vs_target": m.steps_per_s / TARGET,
                    "ratio_vs_default": m.steps_per_s / default_rate})
            );
        } else {
            println!(
                "{name:<26} (substeps {sub}, iterations {it}): {:>7.0} steps/s ({:.2}x the default) | {:.0}x OpenSim RunEnv ({OPENSIM}), {:.1}x MuJoCo Walker2d ({MUJOCO_WALKER}), {:.0}x MyoSuite ({MYOSUITE}), {:.2}x the 50k target | time: muscles {:.0}%, rapier {:.0}%, rest {:.0}% | |qd| p99 {:.1}, max {:.1} rad/s | first 0.3 s vs reference: {:.2} mrad RMS | {} episodes, {} blow-ups",
                m.steps_per_s,
                m.steps_per_s / default_rate,
                m.steps_per_s / OPENSIM,
                m.steps_per_s / MUJOCO_WALKER,
                m.steps_per_s / MYOSUITE,
                m.steps_per_s / TARGET,
                100.0 * m.muscles,
                100.0 * m.physics,
                100.0 * (1.0 - m.muscles - m.physics),
                m.qd_p99,
                m.qd_max,
                1e3 * angle_error,
                m.episodes,
                m.blowups
            );
        }
    }
    // The issue-53 measure: the 2017 dynamics' speed against the rigid physics they replaced.
    if let Some(r) = rigid_rate {
        let ratio = default_rate / r;
        if json {
            println!(
                "{}",
                serde_json::json!({"name": "runner_default_vs_rigid", "value": ratio, "unit": "x", "default_steps_per_s": default_rate,
                    "rigid_steps_per_s": r, "target": 0.8})
            );
        } else {
            println!("the default (2017 dynamics) runs at {ratio:.2}x the rigid physics' control steps per second (target 0.8x)");
        }
    }
}
