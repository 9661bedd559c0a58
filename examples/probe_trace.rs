use musclepat::env::{Env, RunEnv, RunnerConfig};
fn main() {
    let sub: usize = std::env::var("SUB").map(|s| s.parse().unwrap()).unwrap_or(8);
    let mut env = RunEnv::new(RunnerConfig { substeps: sub, ..Default::default() });
    env.reset(Some(0));
    let e0 = env.mechanical_energy();
    for t in 0..40 {
        let s = env.step(&[0.0; 18]).unwrap();
        let o = &s.observation;
        let sk = env.skeleton();
        println!("t{t} y={:.3} tilt={:.3} q_r=[{:.2},{:.2},{:.2}] qd_r=[{:.1},{:.1},{:.1}] dE={:.1} toe_y={:.3} heel_y={:.3} knee_gap={:.4} work={:?}", o[2], o[0], o[6], o[7], o[8], o[12], o[13], o[14], env.mechanical_energy() - e0, sk.legs[0][4][1], sk.legs[0][3][1], {
            let a = env.joint_gap(); a }, env.work_audit().map(|x| x.round()));
        if s.terminated || s.truncated { break; }
    }
}
