//! The bench's accuracy measure: joint-angle error against a finer simulation.

use super::*;

/// How closely a runner setting follows a reference setting (e.g. a much finer simulation):
/// the RMS joint-angle difference (rad) over the first `steps` control steps of `starts`
/// episodes (reset seeds 100, 101, ...), both driven by the same random excitations (each
/// muscle redrawn with probability 0.2 per step, as in `benches/runner.rs`). Short horizons
/// measure the integrator before a gait's chaos takes over; an episode stops at the first
/// fall of either. Deterministic, unlike a speed.
pub fn tracking_error(cfg: &RunnerConfig, reference: &RunnerConfig, starts: u64, steps: usize) -> Result<f64> {
    let (mut sq, mut n) = (0.0, 0usize);
    for ep in 0..starts {
        let (mut env, mut reference_env) = (RunEnv::new(cfg.clone()), RunEnv::new(reference.clone()));
        env.reset(Some(100 + ep));
        reference_env.reset(Some(100 + ep));
        let mut rng = rng(100 + ep, 0);
        let mut a = vec![0.5f32; N_MUSCLES];
        for _ in 0..steps {
            for v in a.iter_mut() {
                if rng.random::<f32>() < 0.2 {
                    *v = rng.random::<f32>();
                }
            }
            let (s, r) = (env.step(&a)?, reference_env.step(&a)?);
            for (q, q_ref) in env
                .joint_angles()
                .iter()
                .flatten()
                .zip(reference_env.joint_angles().iter().flatten())
            {
                sq += (q - q_ref).powi(2);
                n += 1;
            }
            if s.terminated || s.truncated || r.terminated || r.truncated {
                break;
            }
        }
    }
    Ok((sq / n.max(1) as f64).sqrt())
}
