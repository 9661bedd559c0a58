//! Runner stability diagnostics: zero-excitation collapse with an energy and work audit, then
//! random excitations (episode length, blow-ups, steps/s) for several substep settings.
//!
//! `cargo run --release --example runner_diagnostics`
use musclepat::env::{Env, RunEnv, RunnerConfig};
use rand::Rng;

fn main() {
    for (substeps, iters) in [(2, 1), (1, 1), (4, 2)] {
        let cfg = RunnerConfig {
            difficulty: 2,
            substeps,
            solver_iterations: iters,
            ..Default::default()
        };
        let mut env = RunEnv::new(cfg);
        env.reset(Some(0));
        let e0 = env.mechanical_energy();
        let mut line = String::new();
        for t in 0..300 {
            let s = env.step(&[0.0; 18]).unwrap();
            if t % 25 == 0 || s.terminated || s.truncated {
                let w = [env.muscle_work()];
                line += &format!(
                    " t{t}:y={:.3},dE={:.0}J,W_mus={:.0}J{}",
                    s.observation[2],
                    env.mechanical_energy() - e0,
                    w[0],
                    if s.info.blew_up { ",BLOW-UP" } else { "" }
                );
            }
            if s.terminated || s.truncated {
                break;
            }
        }
        println!("substeps={substeps} iterations={iters} zero excitation:{line}");
        let mut rng = musclepat::util::rng(1, 0);
        let t0 = std::time::Instant::now();
        let (mut n, mut episodes, mut blowups) = (0, 0, 0);
        env.reset(Some(1));
        while n < 5000 {
            let a: Vec<f32> = (0..18).map(|_| rng.random::<f32>()).collect();
            let s = env.step(&a).unwrap();
            n += 1;
            blowups += usize::from(s.info.blew_up);
            if s.terminated || s.truncated {
                episodes += 1;
                env.reset(None);
            }
        }
        println!(
            "  random excitations: {:.0} steps/s, {episodes} episodes, {blowups} blow-ups, {:.1} steps/episode",
            n as f64 / t0.elapsed().as_secs_f64(),
            n as f64 / episodes.max(1) as f64
        );
    }
}
