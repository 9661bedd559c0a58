//! Behaviours of OpenSim 4.6 (the simulator of the 2017 env as `musclepat.opensim` runs it)
//! measured there and held here as physics regression tests: each number below was read off
//! OpenSim 4.6 with the 2017 model (`python/musclepat/opensim/`), and docs/opensim.md tells how.
use musclepat::env::runner::model::Model;
use musclepat::env::runner::muscle_path::KNEE_RANGE;
use musclepat::env::runner::muscles::{LegFrames, activation_step_continuous, activation_step_floored, path_length};
use musclepat::env::runner::{Course, FrameInput, features};
use musclepat::env::{Env, RunEnv, RunnerConfig};

/// `vasti_r`'s activation (OpenSim's `getActivation`, and its state variable) from the 2017
/// start (0.05) under zero excitation, after 10, 50, 100 and 200 ms, then after 400 ms.
const OPENSIM_OFF: [(usize, f64); 4] = [(1, 0.0433605945), (5, 0.0250189788), (10, 0.0129403123), (20, 0.01)];
const OPENSIM_STATE_400MS: f64 = -0.0260579024;

#[test]
fn a_muscle_switched_off_relaxes_to_its_floor_as_in_opensim_46() {
    let mus = &Model::get().muscles[5];
    let (mut s, mut used) = (0.05, 0.05);
    for k in 1..=40 {
        let step = activation_step_floored(mus, s, 0.0, 0.01);
        (s, used) = (step.0, step.1.max(mus.min_activation));
        if let Some(&(_, want)) = OPENSIM_OFF.iter().find(|(at, _)| *at == k) {
            let got = s.max(mus.min_activation);
            assert!((got - want).abs() < 2e-4, "step {k}: {got} against OpenSim's {want}");
        }
    }
    // The state goes on below the floor (OpenSim's -0.0261 at 400 ms), the muscle uses the floor.
    assert!((s - OPENSIM_STATE_400MS).abs() < 0.003, "state at 400 ms {s}");
    assert_eq!(used, mus.min_activation);
    // The clamped excitation of the default dynamics stays 0.007 above OpenSim at 100 ms.
    let mut a = 0.05;
    for _ in 0..10 {
        a = activation_step_continuous(mus, a, 0.0, 0.01).0;
    }
    assert!(a - OPENSIM_OFF[2].1 > 0.005, "continuous: {a}");
    // Rising again from below the floor costs a fraction of a millisecond (OpenSim: 0.6143 after
    // 10 ms at full excitation from the 400 ms state, 0.6222 from a = 0.025).
    let from_below = activation_step_floored(mus, OPENSIM_STATE_400MS, 1.0, 0.01).0;
    assert!((from_below - 0.6143).abs() < 0.005, "{from_below}");
    let from_above = activation_step_floored(mus, 0.02502, 1.0, 0.01).0;
    assert!((from_above - 0.6222).abs() < 0.002, "{from_above}");
}

#[test]
fn past_the_knee_range_the_patella_stays_where_opensim_46_puts_it() {
    let m = Model::get();
    // OpenSim's lengths (m) of rect_fem_r and vasti_r at hip 0, ankle 0, knee angles in and past
    // the range's end (+0.1745 rad).
    let opensim = [
        (0.1, 0.4056, 0.1775),
        (0.17, 0.4028, 0.1747),
        (0.3, 0.3936, 0.1660),
        (0.5, 0.3807, 0.1540),
    ];
    for (knee, rect_fem, vasti) in opensim {
        let fr = LegFrames::new(m, [0.0, knee, 0.0]).with_points_clamped();
        let l4 = path_length(&m.muscles[4], &fr).0;
        let l5 = path_length(&m.muscles[5], &fr).0;
        assert!((l4 - rect_fem).abs() < 1e-4 && (l5 - vasti).abs() < 1e-4, "knee {knee}: {l4} {l5}");
        // Extrapolating the splines (the default) is the same within the range, and longer past it.
        let ext = path_length(&m.muscles[5], &LegFrames::new(m, [0.0, knee, 0.0])).0;
        if knee <= KNEE_RANGE[1] {
            assert!((ext - l5).abs() < 1e-9);
        } else {
            assert!(ext - l5 > 0.003, "knee {knee}: extrapolated {ext}");
        }
    }
}

#[test]
fn clamped_moving_points_hold_the_knee_where_opensim_46_holds_it() {
    // The right knee alone (pelvis held 1.5 m up, the other joints locked), vasti_r at full
    // excitation: OpenSim settles at +0.336 rad (limit torque against the vasti's).
    let settle = |moving_points: &str| -> f64 {
        let cfg: RunnerConfig = toml::from_str(&format!("moving_points = \"{moving_points}\"\nsubsteps = 1")).unwrap();
        let mut env = RunEnv::new(cfg);
        env.reset(Some(0));
        env.set_pose([-0.05, 0.0, 1.5], [[0.0; 3]; 2]);
        env.fix_pelvis();
        for (side, joint) in [(0, 0), (0, 2), (1, 0), (1, 1), (1, 2)] {
            env.lock_joint(side, joint);
        }
        let mut a = [0.0f32; 18];
        a[5] = 1.0;
        for _ in 0..60 {
            env.step(&a).unwrap();
        }
        env.joint_angles()[0][1]
    };
    let clamped = settle("clamped");
    let extrapolated = settle("extrapolated");
    assert!((clamped - 0.336).abs() < 0.01, "clamped: {clamped}");
    assert!(extrapolated - 0.336 > 0.05, "extrapolated: {extrapolated}");
}

#[test]
fn a_course_given_replaces_the_draw_and_is_checked() {
    let mut env = RunEnv::new(RunnerConfig {
        difficulty: 2,
        max_obstacles: 10,
        ..Default::default()
    });
    let mut muscles = [1.0; 18];
    muscles[11] = 0.8; // the 2017 env's "left psoas" is glut_max_l
    let course = Course {
        obstacles: vec![[3.0, 0.01, 0.07], [1.5, -0.02, 0.12]],
        muscles,
    };
    env.set_course(Some(course.clone())).unwrap();
    for seed in [0, 1] {
        env.reset(Some(seed));
        let xs: Vec<f64> = env.obstacles().iter().map(|o| o.x).collect();
        assert_eq!(xs, vec![1.5, 3.0], "sorted by x, the same every episode");
        assert_eq!(env.strengths()[11], 0.8);
        assert_eq!(env.strengths()[12], 1.0);
    }
    // The 2017 observation reports the obstacle ahead and the iliopsoas strengths.
    let o = env.reset(Some(2));
    assert!((o[38] - (1.5 - o[1])).abs() < 1e-5 && (o[40] - 0.12).abs() < 1e-6);
    env.set_course(None).unwrap();
    env.reset(Some(0));
    assert_eq!(env.obstacles().len(), 10, "drawn again");
    let bad = Course {
        obstacles: vec![[1.0, 0.0, -0.1]],
        muscles: [1.0; 18],
    };
    let e = env.set_course(Some(bad)).unwrap_err().to_string();
    assert!(e.contains("course.obstacles[0]"), "{e}");
    let mut weak = [1.0; 18];
    weak[3] = f64::NAN;
    let e = env
        .set_course(Some(Course {
            obstacles: vec![],
            muscles: weak,
        }))
        .unwrap_err()
        .to_string();
    assert!(e.contains("course.muscles[3]"), "{e}");
}

#[test]
fn the_feature_frame_is_public_and_finds_the_obstacles_around_the_pelvis() {
    let cfg = musclepat::env::runner::ObservationConfig {
        features: true,
        obstacle_radius_ceil: 0.05,
        ..Default::default()
    };
    let obstacles = [
        musclepat::env::runner::Obstacle { x: 1.0, y: 0.0, r: 0.06 },
        musclepat::env::runner::Obstacle { x: 2.0, y: 0.01, r: 0.11 },
    ];
    let (next, prev) = features::obstacles_around(&obstacles, 1.2, &cfg);
    assert_eq!(next, Some([2.0, 0.01, 0.15000000000000002]));
    assert_eq!(prev, Some([1.0, 0.0, 0.1]));
    // Its far edge not yet passed, an obstacle is still ahead.
    assert_eq!(features::obstacles_around(&obstacles, 1.05, &cfg).0.map(|o| o[0]), Some(1.0));
    let x = FrameInput {
        pelvis: [0.0, 1.2, 0.9, 0.0, 2.0, 0.0],
        next,
        prev,
        ..Default::default()
    };
    let f = features::frame(&x);
    assert_eq!(f.len(), features::FRAME_SIZE);
    assert_eq!(f[3], 1.0, "pelvis_vx / 2");
    let names = features::frame_names();
    let at = |n: &str| f[names.iter().position(|m| m == n).unwrap()];
    assert!((at("next_obstacle_dx") - 0.8 / 1.5).abs() < 1e-6);
    assert!((at("prev_obstacle_r") - 1.0).abs() < 1e-6);
    // The same JSON the Python bridge sends.
    let parsed: FrameInput = serde_json::from_str(r#"{"pelvis": [0, 1.2, 0.9, 0, 2, 0]}"#).unwrap();
    assert_eq!(parsed.pelvis, x.pelvis);
    assert!(
        serde_json::from_str::<FrameInput>(r#"{"pelvs": [0, 0, 0, 0, 0, 0]}"#).is_err(),
        "unknown fields are errors"
    );
}

#[test]
fn an_episode_on_a_course_still_steps() {
    let mut env = RunEnv::new(RunnerConfig::default());
    env.set_course(Some(Course {
        obstacles: vec![[0.6, 0.0, 0.05]],
        muscles: [1.0; 18],
    }))
    .unwrap();
    env.reset(Some(0));
    for _ in 0..20 {
        env.step(&[0.3; 18]).unwrap();
    }
    assert_eq!(env.obstacles().len(), 1);
}
