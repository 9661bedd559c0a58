use musclepat::env::{Env, RunEnv, RunnerConfig};
use rand::Rng;
fn main() {
    let sub: usize = std::env::var("SUB").map(|s| s.parse().unwrap()).unwrap_or(4);
    let it: usize = std::env::var("IT").map(|s| s.parse().unwrap()).unwrap_or(1);
    let cfg = RunnerConfig { difficulty: 2, substeps: sub, solver_iterations: it, ..Default::default() };
    let mut env = RunEnv::new(cfg.clone());
    env.reset(Some(0));
    let e0 = env.mechanical_energy();
    let mut out = String::new();
    for t in 0..300 {
        let s = env.step(&[0.0; 18]).unwrap();
        if t % 25 == 0 || s.terminated || s.truncated {
            out += &format!(" t{}:y{:.3},dE{:.1}{}", t, s.observation[2], env.mechanical_energy()-e0, if s.info.blew_up {"BLOW"} else {""});
        }
        if s.terminated || s.truncated { break; }
    }
    println!("sub={sub} it={it} zero-excitation:{out}");
    let mut rng = musclepat::util::rng(1, 0);
    let t0 = std::time::Instant::now();
    let mut n = 0; let mut ep = 0; let mut blow = 0;
    env.reset(Some(1));
    while n < 10000 {
        let a: Vec<f32> = (0..18).map(|_| rng.random::<f32>()).collect();
        let s = env.step(&a).unwrap(); n += 1;
        if s.info.blew_up { blow += 1; }
        if s.terminated || s.truncated { ep += 1; env.reset(None); }
    }
    let dt = t0.elapsed().as_secs_f64();
    println!("   random: {:.0} steps/s, {} episodes, {} blowups, {:.1} steps/ep", n as f64 / dt, ep, blow, n as f64/ ep as f64);
}
