//! Physics checks of the runner: collapse without excitation, energy bookkeeping, single-muscle
//! directions, mirror symmetry, determinism and blow-up handling.
use musclepat::env::runner::model::Model;
use musclepat::env::runner::muscles::{LegFrames, path_length};
use musclepat::env::runner::tracking_error;
use musclepat::env::{Env, FibreSolver, MuscleCoupling, RunEnv, RunnerConfig};
use rand::Rng;

fn runner(difficulty: u32) -> RunEnv {
    RunEnv::new(RunnerConfig {
        difficulty,
        ..Default::default()
    })
}

/// The physics of the runs saved before the implicit coupling became the default: held
/// tension at two substeps, regula falsi fibres.
fn held(difficulty: u32) -> RunnerConfig {
    RunnerConfig {
        difficulty,
        ..RunnerConfig::held_physics()
    }
}

#[test]
fn no_excitation_collapses_within_3_s_and_never_gains_energy() {
    collapses_without_excitation(runner(0));
    collapses_without_excitation(RunEnv::new(RunnerConfig::rigid_physics()));
    collapses_without_excitation(RunEnv::new(held(0)));
}

/// Mechanical energy and what the Hunt-Crossley floor holds (0 with rigid contact): the 2017
/// start's sunk spheres hand their ~22 J back to the skeleton.
fn energy(env: &RunEnv) -> f64 {
    env.mechanical_energy() + env.floor_energy()
}

fn collapses_without_excitation(mut env: RunEnv) {
    env.reset(Some(0));
    let e0 = energy(&env);
    let mut max_gain = f64::NEG_INFINITY;
    let mut fell_at = None;
    for t in 1..=300 {
        let s = env.step(&[0.0; 18]).unwrap();
        // Until the fall's impact (pelvis below 0.8 m), which sinks the feet deep: there the
        // linearised floor stores a little more than the Hertz potential counts.
        if s.observation[2] > 0.8 {
            max_gain = max_gain.max(energy(&env) - e0);
        }
        assert!(!s.info.blew_up, "blew up at step {t}");
        if s.terminated {
            fell_at = Some(t);
            break;
        }
    }
    let t = fell_at.expect("no collapse within 3 s") as f64 * 0.01;
    assert!((0.3..=3.0).contains(&t), "collapsed after {t} s");
    // Contacts and limit dampers only dissipate; muscles at minimum activation hardly work.
    assert!(max_gain < 1.0, "mechanical energy (with the floor's) rose by {max_gain:.2} J");
}

/// Regression: rapier's `reset_forces` leaves torques in place, so muscle torques used to pile
/// up substep after substep; the chain gained ~90 J in its first 10 ms while the muscles did
/// ~1 J of work, and every episode blew up within 0.1-0.3 s.
#[test]
fn energy_gain_is_bounded_by_muscle_work() {
    // The default implicit coupling books its springs' muscle share as muscle work.
    energy_gain_bounded_by_muscle_work(runner(0));
    energy_gain_bounded_by_muscle_work(RunEnv::new(RunnerConfig::rigid_physics()));
    energy_gain_bounded_by_muscle_work(RunEnv::new(held(0)));
}

fn energy_gain_bounded_by_muscle_work(mut env: RunEnv) {
    env.reset(Some(3));
    let e0 = energy(&env);
    let mut rng = musclepat::util::rng(3, 0);
    for t in 0..60 {
        let a: Vec<f32> = (0..18).map(|_| rng.random::<f32>()).collect();
        let s = env.step(&a).unwrap();
        let gain = energy(&env) - e0;
        assert!(
            gain <= env.muscle_work() + 2.0,
            "step {t}: energy +{gain:.1} J, muscle work {:.1} J",
            env.muscle_work()
        );
        if s.terminated || s.truncated {
            break;
        }
    }
}

/// Also a regression test: with one substep a muscle force held for 10 ms flung the foot to
/// 150-300 rad/s and 1-2% of episodes blew up; two substeps of held tension, or the default
/// implicit coupling at one, keep every joint physiological.
#[test]
fn random_excitations_never_blow_up_and_joint_speeds_stay_physiological() {
    random_excitations_stay_sound(RunnerConfig {
        difficulty: 2,
        ..Default::default()
    });
    random_excitations_stay_sound(held(2));
}

#[test]
fn newton_fibre_solver_is_as_sound_and_tracks_the_regula_falsi() {
    random_excitations_stay_sound(RunnerConfig {
        fibre_solver: FibreSolver::Newton,
        ..held(2)
    });
    // Both solve the same equation to 1e-7 lopt: over the first 0.3 s of a random gait (before
    // chaos amplifies the difference) positions and angles agree to ~6e-6 and speeds, which the
    // rigid contact and limit solve in rapier's f32 passes on sharply, to ~1.3e-3.
    let mut envs =
        [FibreSolver::RegulaFalsi, FibreSolver::Newton].map(|fibre_solver| RunEnv::new(RunnerConfig { fibre_solver, ..held(2) }));
    let [a, b] = &mut envs;
    let (oa, ob) = (a.reset(Some(5)), b.reset(Some(5)));
    assert_eq!(oa, ob);
    let mut rng = musclepat::util::rng(5, 0);
    for t in 0..30 {
        let act: Vec<f32> = (0..18).map(|_| rng.random::<f32>()).collect();
        let (sa, sb) = (a.step(&act).unwrap(), b.step(&act).unwrap());
        let diff = |idx: &[usize]| {
            idx.iter()
                .map(|&i| (sa.observation[i] - sb.observation[i]).abs())
                .fold(0.0f32, f32::max)
        };
        let positions: Vec<usize> = (0..3).chain(6..12).chain(18..20).collect();
        let (p, all) = (diff(&positions), diff(&(0..41).collect::<Vec<_>>()));
        assert!(p < 1e-4, "step {t}: positions and angles differ by {p}");
        assert!(all < 1e-2, "step {t}: observations (speeds) differ by {all}");
    }
}

/// One substep with the tension held for 10 ms flung the foot to ~300 rad/s and blew up 1-2%
/// of episodes; the default implicit coupling at one substep stays as sound as held tension at
/// two (max |qd| ~14 rad/s in the benchmark), and it follows a 16x finer simulation (held
/// tension at 16 substeps, 2 iterations) more closely than two substeps of held tension do: RMS
/// joint-angle error over the first 0.3 s of 20 random gaits ~18 mrad, against ~23 mrad
/// (`benches/runner.rs` prints both).
#[test]
fn implicit_coupling_at_one_substep_is_sound_and_tracks_a_fine_simulation_better_than_held_tension() {
    // On the rigid contact, which held tension runs on.
    let implicit = RunnerConfig {
        difficulty: 2,
        ..RunnerConfig::rigid_physics()
    };
    assert_eq!((implicit.substeps, implicit.muscle_coupling), (1, MuscleCoupling::Implicit));
    let reference = RunnerConfig {
        substeps: 16,
        solver_iterations: 2,
        ..held(2)
    };
    // 20 starts, the first 0.3 s: the benchmark's measure.
    let error = |cfg: &RunnerConfig| tracking_error(cfg, &reference, 20, 30).unwrap();
    let (implicit, held_two) = (error(&implicit), error(&held(2)));
    let held_one = error(&RunnerConfig { substeps: 1, ..held(2) });
    assert!(
        implicit < held_two,
        "implicit, 1 substep: {implicit:.4} rad; held, 2 substeps: {held_two:.4} rad"
    );
    assert!(
        held_one > 3.0 * held_two,
        "held tension, 1 substep: {held_one:.4} rad; 2 substeps: {held_two:.4} rad"
    );
}

fn random_excitations_stay_sound(cfg: RunnerConfig) {
    let mut env = RunEnv::new(cfg);
    let mut rng = musclepat::util::rng(11, 0);
    env.reset(Some(11));
    let (mut episodes, mut steps) = (0, 0);
    while steps < 6000 {
        let a: Vec<f32> = (0..18).map(|_| rng.random::<f32>()).collect();
        let s = env.step(&a).unwrap();
        steps += 1;
        assert!(!s.info.blew_up, "blow-up after {steps} steps");
        assert!(s.observation.iter().all(|v| v.is_finite()));
        let fastest = env.joint_speeds().iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(fastest < 40.0, "a joint turns at {fastest:.0} rad/s after {steps} steps");
        if s.terminated || s.truncated {
            episodes += 1;
            env.reset(None);
        }
    }
    assert!(episodes > 10, "random excitations should fall quickly ({episodes} episodes)");
    assert_eq!(env.blowups(), 0);
}

/// Each muscle, fully excited from the default pose, turns every joint it crosses (moment arm
/// above 5 mm) in the direction the arm's sign says. The pelvis and the leg's other joints are
/// held, so inertial coupling cannot mask the muscle's own torque, and the speed is compared
/// with the same 50 ms without excitation, so gravity and passive forces cancel out.
#[test]
fn each_muscle_turns_its_joints_the_way_its_moment_arm_says() {
    let m = Model::get();
    let run = |muscle: Option<usize>, side: usize, joint: usize| {
        // Enough solver iterations for the locks (joint limits of zero width) to hold.
        let mut env = RunEnv::new(RunnerConfig {
            substeps: 10,
            solver_iterations: 10,
            ..Default::default()
        });
        env.reset(Some(0));
        env.set_pose([0.0, 0.0, 1.5], [[0.0; 3]; 2]);
        env.fix_pelvis();
        for c in 0..3 {
            if c != joint {
                env.lock_joint(side, c);
            }
        }
        let mut a = [0.0f32; 18];
        if let Some(i) = muscle {
            a[i] = 1.0;
        }
        for _ in 0..5 {
            env.step(&a).unwrap();
        }
        env.joint_speeds()[side][joint]
    };
    let fr = LegFrames::new(m, [0.0; 3]);
    let mut checked = 0;
    for i in 0..18 {
        let side = i / 9;
        let (_, dl) = path_length(&m.muscles[i], &fr);
        for (c, dl_c) in dl.iter().enumerate() {
            let arm = -dl_c;
            if arm.abs() < 0.005 {
                continue;
            }
            let dqd = run(Some(i), side, c) - run(None, side, c);
            assert!(
                dqd * arm > 0.0,
                "{}: joint {c} moment arm {arm:+.3} m but speed change {dqd:+.3} rad/s",
                m.muscles[i].name
            );
            checked += 1;
        }
    }
    // 12 per leg: hamstrings, rect_fem and gastroc cross two joints, the other six one.
    assert_eq!(checked, 24, "muscle-joint pairs checked");
}

/// The model, its muscles and the mirror maps are left/right symmetric. Rapier solves the four
/// foot contacts one after another (projected Gauss-Seidel), which breaks exact symmetry, more so
/// with few solver iterations; with 8 substeps of 4 iterations it stays within 0.05 for 0.2 s
/// (the default settings drift apart faster, see `examples/runner_diagnostics.rs`).
#[test]
fn mirrored_actions_give_mirrored_observations() {
    let mirror = musclepat::env::runner::runner_mirror();
    let cfg = RunnerConfig {
        substeps: 8,
        solver_iterations: 4,
        ..Default::default()
    };
    let mut a_env = RunEnv::new(cfg.clone());
    let mut b_env = RunEnv::new(cfg);
    let oa = a_env.reset(Some(5));
    let ob = b_env.reset(Some(5));
    assert_eq!(mirror.obs(&oa), ob, "the start is symmetric");
    let mut rng = musclepat::util::rng(5, 0);
    let mut a = vec![0.5f32; 18];
    for t in 0..20 {
        for v in a.iter_mut() {
            if rng.random::<f32>() < 0.2 {
                *v = rng.random::<f32>();
            }
        }
        let sa = a_env.step(&a).unwrap();
        let sb = b_env.step(&mirror.act(&a)).unwrap();
        let ma = mirror.obs(&sa.observation);
        for (j, (x, y)) in ma.iter().zip(&sb.observation).enumerate() {
            assert!((x - y).abs() < 0.05, "step {t}, obs {j}: mirrored {x} vs {y}");
        }
        assert_eq!(sa.terminated, sb.terminated);
        if sa.terminated {
            break;
        }
    }
}

#[test]
fn same_seed_and_actions_give_a_bit_identical_trajectory() {
    for cfg in [
        RunnerConfig {
            difficulty: 2,
            ..Default::default()
        },
        held(2),
    ] {
        same_seed_same_trajectory(cfg);
    }
}

fn same_seed_same_trajectory(cfg: RunnerConfig) {
    let roll = || {
        let mut env = RunEnv::new(cfg.clone());
        let mut obs = vec![env.reset(Some(9))];
        let mut rng = musclepat::util::rng(9, 0);
        for _ in 0..100 {
            let a: Vec<f32> = (0..18).map(|_| rng.random::<f32>()).collect();
            let s = env.step(&a).unwrap();
            obs.push(s.observation);
            if s.terminated || s.truncated {
                break;
            }
        }
        obs
    };
    assert_eq!(roll(), roll());
}

#[test]
fn nan_excitation_is_an_error_and_feet_start_on_the_floor() {
    let mut env = runner(0);
    let obs = env.reset(Some(0));
    let mut a = [0.5f32; 18];
    a[4] = f32::NAN;
    let err = env.step(&a).unwrap_err().to_string();
    assert!(err.contains("NaN") || err.contains("nan") || err.contains("finite"), "{err}");
    // The 2017 start on the Hunt-Crossley floor: pelvis at 0.91 m, the spheres sunk as in
    // OpenSim (the model file's centres: heels 2.8 cm deep, toes 3.9 cm).
    let sk = env.skeleton();
    let (heel, toe) = (sk.legs[0][3][1], sk.legs[0][4][1]);
    assert!(
        (heel - 0.021943).abs() < 1e-5 && (toe - 0.011009).abs() < 1e-5,
        "heel {heel}, toe {toe}"
    );
    assert!((obs[2] - 0.91).abs() < 1e-6, "pelvis y {}", obs[2]);
    // Rigid contact lifts the model until its lowest sphere centre rests at its radius.
    let mut rigid = RunEnv::new(RunnerConfig::rigid_physics());
    let obs = rigid.reset(Some(0));
    let sk = rigid.skeleton();
    let lowest = sk.legs.iter().flat_map(|l| [l[3][1], l[4][1]]).fold(f64::INFINITY, f64::min);
    assert!((lowest - 0.05).abs() < 1e-6, "lowest sphere centre {lowest}");
    assert!(obs[2] > 0.91 && obs[2] < 0.96, "pelvis y {}", obs[2]);
}

/// The 2017 final's two quirks (osim-rl v1.5 on OpenSim) are settings: the "left psoas"
/// strength weakens glut_max_l, and every obstacle is physically a 0.1 m sphere whatever radius
/// the observation reports.
#[test]
fn the_2017_quirks_are_settings_off_by_default() {
    use musclepat::env::runner::{LeftPsoas, ObstacleRadius};
    let base = RunnerConfig {
        difficulty: 2,
        ..Default::default()
    };
    let quirks = RunnerConfig {
        left_psoas: LeftPsoas::GlutMaxL,
        obstacle_radius: ObstacleRadius::Osim2017,
        ..base.clone()
    };
    let (mut a, mut b) = (RunEnv::new(base), RunEnv::new(quirks));
    let (oa, ob) = (a.reset(Some(3)), b.reset(Some(3)));
    let (sa, sb) = (*a.strengths(), *b.strengths());
    // The same draw, on the other muscle; the observation reports the one weakened.
    assert!(sa[12] != 1.0 && sa[11] == 1.0, "{sa:?}");
    assert_eq!((sb[11], sb[12], sb[3]), (sa[12], 1.0, sa[3]));
    let left = a.observation_names().iter().position(|n| n == "strength_iliopsoas_l").unwrap();
    assert_eq!((oa[left], ob[left]), (sa[12] as f32, sb[11] as f32));
    // The same obstacles reported; bodies of 0.1 m.
    let drawn = a.obstacle_bodies();
    assert!(drawn.iter().any(|o| (o[2] - 0.1).abs() > 1e-3), "{drawn:?}");
    assert!(b.obstacle_bodies().iter().zip(&drawn).all(|(q, d)| q[..2] == d[..2] && q[2] == 0.1));
    assert_eq!(oa, ob, "the same course observed: the quirks are in the physics only");
}

/// Regression (2026-12-25): under Hunt-Crossley contact the obstacles sat on the floor's body,
/// which the feet's contact joints join to the feet with contacts disabled, so the feet passed
/// through them. They are felt now; `obstacle_contact = "legacy"` (every run saved before)
/// keeps the old build, bit for bit a course without obstacles.
#[test]
fn the_feet_meet_the_obstacles_under_compliant_contact() {
    use musclepat::env::runner::{ContactModel, ObstacleContact};
    let trace = |cfg: RunnerConfig, obstacles: Vec<[f64; 3]>| {
        let mut env = RunEnv::new(cfg);
        env.set_course(Some(musclepat::env::runner::Course {
            obstacles,
            muscles: [1.0; 18],
        }))
        .unwrap();
        env.reset(Some(0));
        let mut out = Vec::new();
        for _ in 0..40 {
            let s = env.step(&[0.0; 18]).unwrap();
            out.push(s.observation);
            if s.terminated || s.truncated {
                break;
            }
        }
        out
    };
    let under = vec![[0.1, 0.0, 0.15]];
    let felt = RunnerConfig::default();
    assert_eq!(
        (felt.contact, felt.obstacle_contact),
        (ContactModel::HuntCrossley, ObstacleContact::Felt)
    );
    let legacy = RunnerConfig {
        obstacle_contact: ObstacleContact::Legacy,
        ..Default::default()
    };
    let none = trace(felt.clone(), vec![]);
    assert_ne!(trace(felt, under.clone())[..2], none[..2], "the obstacle under the feet is felt");
    // The legacy build: not felt at all (only the observation's obstacle entries differ).
    let passed = trace(legacy.clone(), under.clone());
    let skeleton = |o: &Vec<f32>| o[..36].to_vec();
    assert!(passed.iter().zip(&trace(legacy, vec![])).all(|(a, b)| skeleton(a) == skeleton(b)));
    // Saved configs without the field load as the legacy build.
    let mut table: toml::Table = toml::from_str("contact = \"hunt_crossley\"").unwrap();
    musclepat::env::runner::fill_legacy_physics(&mut table);
    assert_eq!(table["obstacle_contact"].as_str(), Some("legacy"));
}

/// `strength_spread` draws every muscle's factor per episode within its bounds (unlike the
/// nominal start), from the episode's seed; a given course and `--conditions` run the nominal
/// strengths; a spread out of range is refused naming the field.
#[test]
fn strength_spread_randomises_each_muscle_per_episode_within_its_bounds() {
    use musclepat::env::runner::Course;
    let cfg = RunnerConfig {
        strength_spread: 0.3,
        ..Default::default()
    };
    let mut env = RunEnv::new(cfg.clone());
    let mut seen = Vec::new();
    for seed in 0..4 {
        env.reset(Some(seed));
        let s = *env.strengths();
        assert!(s.iter().all(|&f| (0.7..=1.3).contains(&f)), "{s:?}");
        assert!(s.iter().any(|&f| (f - 1.0).abs() > 0.05), "seed {seed}: {s:?}");
        seen.push(s);
    }
    assert_ne!(seen[0], seen[1]);
    env.reset(Some(2));
    assert_eq!(*env.strengths(), seen[2], "the same seed, the same strengths");
    // Nominal without it.
    let mut plain = runner(0);
    plain.reset(Some(0));
    assert_eq!(*plain.strengths(), [1.0; 18]);
    // A course gives its own strengths.
    env.set_course(Some(Course {
        obstacles: vec![],
        muscles: [1.0; 18],
    }))
    .unwrap();
    env.reset(Some(0));
    assert_eq!(*env.strengths(), [1.0; 18]);
    // The 2017 rounds ran the nominal muscles.
    assert_eq!(musclepat::env::Conditions::Round2.apply(&cfg).strength_spread, 0.0);
    let err = RunnerConfig {
        strength_spread: 1.5,
        ..Default::default()
    }
    .check()
    .unwrap_err();
    assert!(format!("{err}").contains("runner.strength_spread = 1.5"), "{err}");
}

#[test]
fn a_heel_rising_in_the_floor_releases_its_toe_as_simbody_does() {
    // The state after six steps of the `sprint_seed_2-best` rollout's excitations on each
    // sphere's own law (16 substeps): the left heel 2.2 cm in the floor and rising at 0.46 m/s,
    // past 1 / (1.5 c) = 0.44, the toe 3.5 cm in and sinking. OpenSim 4.6 put in this state
    // (docs/opensim.md, "The heel releases the toe") gives the left foot no force at all, and
    // 578 N with the heel taken out of its HuntCrossleyForce.
    use musclepat::env::runner::FootRelease;
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/opensim-agents/sprint_seed_2-best.json");
    let rollout: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let mut env = RunEnv::new(RunnerConfig {
        substeps: 16,
        foot_release: FootRelease::PerSphere,
        ..RunnerConfig::default()
    });
    env.reset(Some(0));
    for row in rollout["actions"].as_array().unwrap().iter().take(6) {
        let a: Vec<f32> = row.as_array().unwrap().iter().map(|x| x.as_f64().unwrap() as f32).collect();
        env.step(&a).unwrap();
    }
    let own = env.contact_law(FootRelease::PerSphere);
    let [(heel, _), (toe, _)] = own[1];
    assert_eq!(heel[1], 0.0, "the rising heel pushes nothing on its own");
    assert!((450.0..650.0).contains(&toe[1]), "the toe alone: {} N", toe[1]);
    let simbody = env.contact_law(FootRelease::Simbody);
    assert_eq!(simbody[1], [([0.0, 0.0], own[1][0].1), ([0.0, 0.0], own[1][1].1)], "released");
    // The right foot's heel is not rising past the threshold: the same either way.
    assert_eq!(simbody[0], own[0]);
}

#[test]
fn release_rebounds_are_counted_and_the_shaping_charges_each() {
    // Agents' recorded excitations: where a heel hovers at the release threshold, its toe's
    // force switches on and off within 10 ms; `shaping.release_rebound` charges each such
    // switch and leaves the physics and the true reward alone.
    use musclepat::env::runner::{FootRelease, Shaping};
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/opensim-agents");
    let cfg = |penalty: f64, release: FootRelease| RunnerConfig {
        substeps: 8,
        foot_release: release,
        shaping: Shaping {
            release_rebound: penalty,
            ..Shaping::default()
        },
        ..RunnerConfig::default()
    };
    let mut rebounds_seen = 0;
    for name in [
        "sprint_seed_0-best.json",
        "sprint_seed_2-best.json",
        "ppo-bernoulli_seed_0-best.json",
    ] {
        let rollout: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join(name)).unwrap()).unwrap();
        let mut charged = RunEnv::new(cfg(0.5, FootRelease::Simbody));
        let mut free = RunEnv::new(cfg(0.0, FootRelease::Simbody));
        let mut per_sphere = RunEnv::new(cfg(0.0, FootRelease::PerSphere));
        for env in [&mut charged, &mut free, &mut per_sphere] {
            env.reset(Some(0));
            env.set_stop_at_falls(false);
        }
        let mut charge = 0.0;
        for row in rollout["actions"].as_array().unwrap() {
            let a: Vec<f32> = row.as_array().unwrap().iter().map(|x| x.as_f64().unwrap() as f32).collect();
            let (c, f) = (charged.step(&a).unwrap(), free.step(&a).unwrap());
            per_sphere.step(&a).unwrap();
            assert_eq!(
                (&c.observation, c.reward),
                (&f.observation, f.reward),
                "{name}: the charge changes no physics"
            );
            charge += f.info.shaping - c.info.shaping;
        }
        let n = charged.release_rebounds();
        assert!((charge - 0.5 * n as f64).abs() < 1e-9, "{name}: charged {charge} for {n} rebounds");
        assert!(n <= charged.release_switches(), "{name}");
        assert_eq!(per_sphere.release_switches(), 0, "{name}: no release per sphere");
        rebounds_seen += n;
    }
    assert!(rebounds_seen > 0, "the sprinters' excitations chatter somewhere");
}
