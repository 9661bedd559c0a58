//! How muscle tension meets the skeleton each substep: activation and fibre dynamics, the
//! torques they apply, the joint limits, and the muscles' work.

use super::world::v2;
use super::*;

pub(super) fn quintic_step(x: f64, x0: f64, x1: f64) -> f64 {
    let t = ((x - x0) / (x1 - x0)).clamp(0.0, 1.0);
    t * t * t * (10.0 + t * (-15.0 + 6.0 * t))
}

/// The limit that applies at angle `q`: its target, blend weight `w` (0 inside the limits),
/// stiffness and damping.
fn limit_blend(l: &LimitDef, q: f64) -> (f64, f64, f64, f64) {
    let up = quintic_step(q, l.q_up, l.q_up + l.transition);
    let low = 1.0 - quintic_step(q, l.q_low - l.transition, l.q_low);
    let (target, w) = if up > 0.0 { (l.q_up, up) } else { (l.q_low, low) };
    let (kk, dd) = if up > 0.0 { (l.k_up, l.damping) } else { (l.k_low, l.damping) };
    (target, w, kk, dd)
}

/// A fibre moving more than this share of its optimal length in a substep is in a transient
/// (`runner.fibre_substeps`).
const TRANSIENT: f64 = 0.02;

/// The slope of [`quintic_step`] with respect to `x`.
fn quintic_slope(x: f64, x0: f64, x1: f64) -> f64 {
    let t = (x - x0) / (x1 - x0);
    if !(0.0..=1.0).contains(&t) {
        return 0.0;
    }
    30.0 * t * t * (1.0 - t) * (1.0 - t) / (x1 - x0)
}

/// A limit as an implicit spring-damper over a substep: `(rest, stiffness, damping)`, the
/// torque being `-stiffness (q' - rest) - damping qd'`. [`LimitEvaluation::SubstepStart`]
/// takes the ramp's weight at the starting angle `q`; [`LimitEvaluation::SubstepEnd`]
/// linearises the limit torque (its value and exact slope, the ramp's included) at the angle
/// `end` the joint's speed carries it to, and the damping's weight there.
fn limit_spring(l: &LimitDef, q: f64, end: f64, at: LimitEvaluation) -> (f64, f64, f64) {
    match at {
        LimitEvaluation::SubstepStart => {
            let (target, w, kk, dd) = limit_blend(l, q);
            (target, kk * w, dd * w)
        }
        LimitEvaluation::SubstepEnd => {
            let (t0, t1) = (l.q_up, l.q_up + l.transition);
            let (b0, b1) = (l.q_low - l.transition, l.q_low);
            let (up, low) = (quintic_step(end, t0, t1), 1.0 - quintic_step(end, b0, b1));
            let torque = -l.k_up * (end - l.q_up) * up - l.k_low * (end - l.q_low) * low;
            let slope = -l.k_up * (up + (end - l.q_up) * quintic_slope(end, t0, t1))
                - l.k_low * (low - (end - l.q_low) * quintic_slope(end, b0, b1));
            let k = (-slope).max(0.0);
            let rest = if k > 0.0 { end + torque / k } else { end };
            (rest, k, l.damping * (up + low))
        }
    }
}

/// OpenSim CoordinateLimitForce: stiffness ramps in over `transition` past each limit, damping
/// acts only there.
pub fn limit_torque(l: &LimitDef, q: f64, qd: f64) -> f64 {
    let up = quintic_step(q, l.q_up, l.q_up + l.transition);
    let low = 1.0 - quintic_step(q, l.q_low - l.transition, l.q_low);
    -l.k_up * (q - l.q_up) * up - l.k_low * (q - l.q_low) * low - l.damping * qd * (up + low)
}

impl RunEnv {
    /// One physics substep: muscles and limits on the configured coupling, then rapier.
    pub(super) fn substep(&mut self) {
        let t0 = self.timing.as_ref().map(|_| Instant::now());
        let j = match self.read_at_step_end.take() {
            Some(j) => j,
            None => self.read().1,
        };
        self.settle_work(&j.qd);
        let dt = CONTROL_DT / self.cfg.substeps.max(1) as f64;
        let (tau, stiffness) = match self.cfg.muscle_coupling {
            MuscleCoupling::Held => (self.couple_held(&j, dt), [[0.0; 3]; 2]),
            MuscleCoupling::Implicit => self.couple_implicit(&j, dt),
        };
        let t1 = t0.map(|_| Instant::now());
        self.apply_torques(&tau);
        if self.cfg.contact == ContactModel::HuntCrossley {
            self.set_contacts(dt);
        }
        self.world.step();
        self.refresh_velocities();
        if let (Some(t), Some(t0), Some(t1)) = (self.timing.as_mut(), t0, t1) {
            t.muscles_s += (t1 - t0).as_secs_f64();
            t.physics_s += t1.elapsed().as_secs_f64();
        }
        self.pending_work = Some(PendingWork {
            tau,
            stiffness,
            qd: j.qd,
            dt,
        });
    }

    /// Held tension: each muscle's tension at the current path length, held over the substep
    /// as joint torques; the limits are rapier joint motors. Explicit in the joint angles.
    fn couple_held(&mut self, j: &Joints, dt: f64) -> [[f64; 3]; 2] {
        let m = self.model;
        let mut tau = [[0.0f64; 3]; 2];
        for s in 0..2 {
            let fr = self.move_knee_anchor(j, s, dt);
            for k in 0..9 {
                let i = s * 9 + k;
                let (l, dl) = path_length(&m.muscles[i], &fr);
                let (ft, _) = self.step_muscle(i, l, dt, false);
                let t = ft * self.strength[i];
                for c in 0..3 {
                    tau[s][c] -= t * dl[c]; // generalized force T * r, r = -dL/dq
                }
            }
            for c in 0..3 {
                let (target, w, kk, dd) = limit_blend(&m.limits[c], j.q[s][c]);
                // Limits as implicit spring-dampers in rapier's solver (joint motors): explicit
                // limit torques on the light foot need ~0.3 ms steps to stay stable.
                if let Some(jt) = self.joint_mut(s, c) {
                    if w > 0.0 {
                        jt.set_motor(JointAxis::AngX, target as f32, 0.0, (kk * w) as f32, (dd * w) as f32);
                        jt.set_motor_max_force(JointAxis::AngX, f32::MAX);
                    } else {
                        // Inside the limits the motor is switched off, not zeroed: a motor with
                        // zero gains is not inert in rapier (it holds the velocity), and one with
                        // a zero force budget is inert but still costs a constraint.
                        jt.motor_axes.remove(JointAxesMask::ANG_X);
                    }
                }
            }
        }
        tau
    }

    /// Linearly implicit midpoint coupling: tensions at the mid-step path length the current
    /// joint speeds predict, and the prediction's error corrected implicitly through rapier's
    /// multibody joint springs with half the muscles' stiffness (which damps the stiff
    /// tendon-on-foot mode); the limits are such springs and dampers too. Returns the torques
    /// and the springs' muscle share of stiffness (for the work).
    fn couple_implicit(&mut self, j: &Joints, dt: f64) -> ([[f64; 3]; 2], [[f64; 3]; 2]) {
        let m = self.model;
        let mut tau = [[0.0f64; 3]; 2];
        let mut muscle_stiffness = [[0.0f64; 3]; 2];
        for s in 0..2 {
            let fr = self.move_knee_anchor(j, s, dt);
            let mut stiffness = [0.0f64; 3];
            for k in 0..9 {
                let i = s * 9 + k;
                let (l, dl) = path_length(&m.muscles[i], &fr);
                // The spring below corrects for the speeds' change over the step.
                let l_mid = l + 0.5 * dt * (dl[0] * j.qd[s][0] + dl[1] * j.qd[s][1] + dl[2] * j.qd[s][2]);
                let (ft, kt) = self.step_muscle(i, l_mid, dt, true);
                let t = ft * self.strength[i];
                for c in 0..3 {
                    tau[s][c] -= t * dl[c]; // generalized force T * r, r = -dL/dq
                }
                // d(tau_c)/d(q_c) = -k dL/dq_c^2: the diagonal of -k dL dL^T.
                let kt = kt * self.strength[i];
                for c in 0..3 {
                    stiffness[c] += kt * dl[c] * dl[c];
                }
            }
            for c in 0..3 {
                let q = j.q[s][c];
                let (target, k_limit, d_limit) = limit_spring(&m.limits[c], q, q + dt * j.qd[s][c], self.cfg.limits);
                // The muscles' correction is a spring of half their stiffness K about the end
                // position the current speed predicts: in rapier's backward Euler it gives
                // -(K/2) dt (qd' - qd), implicit damping of the speed change (a quarter or the
                // full K did worse: docs/runner.md). One spring per joint carries it and the
                // limit's -k (q' - target) (`limit_spring`): they sum to -(K/2 + k) (q' - rest);
                // the limit damping is rapier's implicit joint damping. Rapier's coordinate differs
                // from `q` by a constant.
                let half = 0.5 * stiffness[c];
                let ks = half + k_limit;
                let predicted = q + dt * j.qd[s][c];
                let rest = if ks > 0.0 { (half * predicted + k_limit * target) / ks } else { q };
                if let Some((mb, link)) = self.world.multibody_joints.get_mut(self.joints[s][c]) {
                    let link = mb.link_mut(link).expect("runner joint link");
                    let coord = link.joint.coords()[ANG_AXIS];
                    link.joint.set_spring(ANG_AXIS, ks as f32, (coord as f64 + rest - q) as f32);
                    let dof = link.assembly_id();
                    mb.damping_mut()[dof] = d_limit as f32;
                }
                muscle_stiffness[s][c] = half;
            }
        }
        (tau, muscle_stiffness)
    }

    /// Move leg `s`'s knee anchor to the mid-step knee angle (the knee translation is held
    /// over the substep); the leg's frames for the muscle paths.
    fn move_knee_anchor(&mut self, j: &Joints, s: usize, dt: f64) -> LegFrames {
        let m = self.model;
        let fr = self.muscle_frames(j.q[s]);
        let knee_mid = j.q[s][1] + 0.5 * j.qd[s][1] * dt;
        let (kx, ky) = (m.knee_x.eval(knee_mid).0, m.knee_y.eval(knee_mid).0);
        if let Some(joint) = self.joint_mut(s, 1) {
            joint.set_local_anchor1(v2([kx, ky]));
        }
        fr
    }

    /// Advance muscle `i`'s activation and fibre over `dt` at path length `l`: its fibre force
    /// and, with `stiffness`, the tension's stiffness (Newton has it from its last evaluation,
    /// the regula falsi pays one more).
    fn step_muscle(&mut self, i: usize, l: f64, dt: f64, stiffness: bool) -> (f64, f64) {
        let mus = &self.model.muscles[i];
        let a_start = self.activation[i];
        // The activation the fibre step sees: the substep's end, or its mean.
        let a = match self.cfg.activation {
            ActivationDynamics::StepStart => {
                self.activation[i] = activation_step(mus, self.activation[i], self.excitation[i], dt);
                self.activation[i]
            }
            ActivationDynamics::Continuous => {
                let (end, mean) = activation_step_continuous(mus, self.activation[i], self.excitation[i], dt);
                self.activation[i] = end;
                mean
            }
            ActivationDynamics::Floored => {
                let (end, mean) = activation_step_floored(mus, self.activation[i], self.excitation[i], dt);
                self.activation[i] = end;
                mean
            }
        };
        let floored = self.cfg.activation == ActivationDynamics::Floored;
        let (lm0, v0) = (self.fibre[i], self.fibre_speed[i]);
        let (lm, ft, kt) = match self.cfg.fibre_solver {
            FibreSolver::Newton if stiffness => fibre_step_newton_with_stiffness(mus, a, lm0, v0, l, dt),
            FibreSolver::Newton => {
                let (lm, ft) = fibre_step_newton(mus, a, lm0, v0, l, dt);
                (lm, ft, 0.0)
            }
            FibreSolver::RegulaFalsi => {
                let (lm, ft) = fibre_step_regula_falsi(mus, a, lm0, l, dt);
                (lm, ft, if stiffness { tension_stiffness(mus, a, lm, l, dt) } else { 0.0 })
            }
        };
        let moved = (lm - lm0).abs() / (TRANSIENT * mus.lopt);
        if self.cfg.fibre_substeps > 1 && self.cfg.fibre_solver == FibreSolver::Newton && moved > 1.0 {
            // A transient (a fibre far from equilibrium, a jump in activation): its tension
            // changes within the substep, so the substep holds the mean of shorter steps', one
            // per `TRANSIENT` of the first step's move, at most `fibre_substeps`.
            let n = (moved.ceil() as usize).min(self.cfg.fibre_substeps);
            let h = dt / n as f64;
            let (mut act, mut x, mut v) = (a_start, lm0, v0);
            let (mut sum_ft, mut sum_kt) = (0.0, 0.0);
            for _ in 0..n {
                let (end, mean) = if floored {
                    activation_step_floored(mus, act, self.excitation[i], h)
                } else {
                    activation_step_continuous(mus, act, self.excitation[i], h)
                };
                let (x1, ft1, kt1) = fibre_step_newton_with_stiffness(mus, mean, x, v, l, h);
                (act, v, x) = (end, (x1 - x) / h, x1);
                sum_ft += ft1;
                sum_kt += kt1;
            }
            (self.fibre[i], self.fibre_speed[i]) = (x, v);
            return (sum_ft / n as f64, if stiffness { sum_kt / n as f64 } else { 0.0 });
        }
        (self.fibre[i], self.fibre_speed[i]) = (lm, (lm - lm0) / dt);
        (ft, kt)
    }

    /// The substep's muscle torques as torque pairs on the bodies of each joint.
    fn apply_torques(&mut self, tau: &[[f64; 3]; 2]) {
        let bodies = &mut self.world.bodies;
        for h in self.bodies {
            bodies[h].reset_forces(false);
            // rapier keeps torques until reset_torques (reset_forces clears forces only).
            bodies[h].reset_torques(false);
        }
        for s in 0..2 {
            let chain = [PELVIS, FEMUR[s], TIBIA[s], FOOT[s]];
            for c in 0..3 {
                let t = tau[s][c] as f32;
                bodies[self.bodies[chain[c + 1]]].add_torque(t, false);
                bodies[self.bodies[chain[c]]].add_torque(-t, false);
            }
        }
    }

    /// Book the last substep's muscle work. The torques are held over the substep and rapier
    /// moves the joints with their new speeds, so the work is exactly `tau * qd_new * dt`; the
    /// new speeds come from the read the next substep (or the step's end) makes anyway.
    pub(super) fn settle_work(&mut self, qd: &[[f64; 3]; 2]) {
        if let Some(PendingWork {
            tau,
            stiffness,
            qd: qd0,
            dt,
        }) = self.pending_work.take()
        {
            let implicit = self.cfg.muscle_coupling == MuscleCoupling::Implicit;
            for s in 0..2 {
                for c in 0..3 {
                    // Implicit coupling adds the spring's muscle share, -(K/2) dt (qd' - qd).
                    let t = if implicit {
                        tau[s][c] - stiffness[s][c] * dt * (qd[s][c] - qd0[s][c])
                    } else {
                        tau[s][c]
                    };
                    self.work += t * qd[s][c] * dt;
                }
            }
        }
    }

    /// Work done by the muscles on the skeleton since reset (J).
    pub fn muscle_work(&self) -> f64 {
        self.work
    }
}
