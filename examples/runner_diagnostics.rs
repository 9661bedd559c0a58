//! Runner stability diagnostics: zero-excitation collapse with an energy and work audit, then
//! random excitations (episode length, blow-ups, steps/s) for the default physics and for held
//! tension (earlier versions' physics) at several substep settings.
//!
//! `cargo run --release --example runner_diagnostics`
use musclepat::env::{Env, RunEnv, RunnerConfig};
use rand::Rng;

fn main() {
    let held = |substeps: usize, solver_iterations: usize| RunnerConfig {
        difficulty: 2,
        substeps,
        solver_iterations,
        ..RunnerConfig::held_physics()
    };
    let settings = [
        (
            "default",
            RunnerConfig {
                difficulty: 2,
                ..Default::default()
            },
        ),
        ("held", held(2, 1)),
        ("held", held(1, 1)),
        ("held", held(4, 2)),
    ];
    for (name, cfg) in settings {
        let (substeps, iters) = (cfg.substeps, cfg.solver_iterations);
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
        println!("{name} substeps={substeps} iterations={iters} zero excitation:{line}");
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
