//! Pendulum-v1 and CartPole-v1 against gymnasium 1.4 trajectories (tests/data, from shared/).
use musclepat::env::{CartPole, Env, Pendulum};

fn load(name: &str) -> serde_json::Value {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name);
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}
fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

#[test]
fn pendulum_matches_gymnasium_within_1e5() {
    let d = load("pendulum_seed0.json");
    let s0 = floats(&d["initial_state"]);
    let mut env = Pendulum::new();
    let obs0 = env.reset_to_state([s0[0], s0[1]]);
    for (a, b) in obs0.iter().zip(floats(&d["initial_obs"])) {
        assert!((f64::from(*a) - b).abs() < 1e-6);
    }
    let steps = d["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 200);
    for st in steps {
        let a = st["action"].as_f64().unwrap() as f32;
        let s = env.step(&[a]).unwrap();
        for (x, y) in s.observation.iter().zip(floats(&st["obs"])) {
            assert!((f64::from(*x) - y).abs() < 1e-5, "t={} obs {x} vs {y}", st["t"]);
        }
        assert!((s.reward - st["reward"].as_f64().unwrap()).abs() < 1e-5, "t={} reward", st["t"]);
        assert_eq!(s.terminated, st["terminated"].as_bool().unwrap());
        assert_eq!(s.truncated, st["truncated"].as_bool().unwrap(), "t={}", st["t"]);
    }
}

#[test]
fn cartpole_matches_gymnasium_within_1e5() {
    let d = load("cartpole_seed0.json");
    let s0 = floats(&d["initial_state"]);
    let mut env = CartPole::new();
    env.reset_to_state([s0[0], s0[1], s0[2], s0[3]]);
    for st in d["steps"].as_array().unwrap() {
        let a = st["action"].as_f64().unwrap() as f32;
        let s = env.step(&[a]).unwrap();
        for (x, y) in s.observation.iter().zip(floats(&st["obs"])) {
            assert!((f64::from(*x) - y).abs() < 1e-5, "t={} obs {x} vs {y}", st["t"]);
        }
        assert_eq!(s.reward, st["reward"].as_f64().unwrap());
        assert_eq!(s.terminated, st["terminated"].as_bool().unwrap(), "t={}", st["t"]);
        assert_eq!(s.truncated, st["truncated"].as_bool().unwrap());
    }
}

#[test]
fn bad_actions_are_errors_not_panics() {
    let mut p = Pendulum::new();
    p.reset(Some(1));
    assert!(p.step(&[f32::NAN]).unwrap_err().to_string().contains("not finite"));
    assert!(p.step(&[0.0, 1.0]).is_err());
    let mut c = CartPole::new();
    c.reset(Some(1));
    assert!(c.step(&[0.5]).is_err());
    assert!(musclepat::env::make("nope", &Default::default()).is_err());
}

#[test]
fn seeded_resets_repeat() {
    let mut a = Pendulum::new();
    let mut b = Pendulum::new();
    assert_eq!(a.reset(Some(42)), b.reset(Some(42)));
    assert_ne!(a.reset(Some(1)), b.reset(Some(2)));
}
