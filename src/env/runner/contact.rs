//! OpenSim's foot contact (`runner.contact = "hunt_crossley"`): Simbody's `HuntCrossleyForce`
//! between each of the four foot spheres and the floor, as an implicit spring-damper that
//! rapier solves with the skeleton.
//!
//! The law, per sphere of radius `R` sunk `d` into the floor (its bottom below `y = 0`):
//! a Hertz force `fH = (4/3) sqrt(R) E d^1.5` (`E` the two equal surfaces' combined modulus,
//! `(E1^(2/3) / 2)^(3/2)`), Hunt-Crossley dissipation `f = fH (1 + 1.5 c v)` with `v` the
//! sinking speed (no pull: `f >= 0`), acting at the overlap's midpoint `(x, -d / 2)`, and
//! Hollars' friction `mu f min(s / vt, 1)` against the slip `s` (static = dynamic `mu`, so
//! the force grows linearly below the transition velocity `vt` and feet creep).
//!
//! Stiff and damped as it is (the friction's slope alone, `mu f / vt`, is ~1,600 N s/m on a
//! foot of ~1.5 kg), an explicit force would need sub-millisecond steps. So each sphere in
//! contact is an impulse joint between the ground and its foot, anchored where the force
//! acts, whose two linear motors rapier solves implicitly with the multibody each substep:
//! * normal: the force linearised at the depth the sinking speed predicts for the substep's
//!   end (`fH` and its slope there), plus the dissipation as the motor's damping. Of it,
//!   `F0` (the law's force at that depth and the current speed) is applied explicitly and the
//!   motor carries the rest, bounded to `[-F0, F0]`: the total stays in `[0, 2 F0]`, so the
//!   floor never pulls;
//! * tangent: a velocity motor with the friction's slope `mu F0 / vt` as damping, bounded to
//!   `mu F0`: Hollars' law with the normal force taken at `F0`;
//! * with `foot_release = "simbody"` (the default) a foot's heel in the floor whose force is
//!   not positive switches its toe off too, as Simbody's pass over the contacts ends there.
//!
//! A sphere out of contact has its motors switched off (no solver rows). The solver makes
//! [`CONTACT_PGS_ITERATIONS`] Gauss-Seidel passes per substep: the four contacts of a foot pair
//! and the skeleton are coupled, and one pass left the 2017 start's transient half resolved (its
//! 50 ms joint angles off by up to 0.05 rad) and blew up 4 random gaits in 844; four converge
//! (eight change nothing) and none blew up in 1M steps. Obstacles stay rigid: the foot spheres
//! meet them through rapier's contacts.

use super::world::v2;
use super::*;

/// Rapier's Gauss-Seidel passes per substep with the Hunt-Crossley contact (its default is 1).
pub(super) const CONTACT_PGS_ITERATIONS: usize = 4;

/// One foot sphere's contact over a substep: the explicit normal force and the motors' gains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct SphereContact {
    /// Where the force acts (world; the overlap's midpoint).
    pub point: [f64; 2],
    /// The normal force applied explicitly, `F0` (N).
    pub normal: f64,
    /// The normal motor: stiffness (N/m), damping (N s/m), its target offset (m).
    pub stiffness: f64,
    pub damping: f64,
    pub target: f64,
    /// The friction motor's damping (N s/m) and bound (N).
    pub friction_damping: f64,
    pub friction_max: f64,
}

/// The Hertz factor `(4/3) sqrt(R) E` of the model's spheres on its floor (N / m^1.5).
pub(super) fn hertz_factor(m: &Model) -> f64 {
    // Two surfaces of the same modulus E1: E = (E1^(2/3) / 2)^(3/2).
    let e = (m.floor_stiffness.powf(2.0 / 3.0) * 0.5).powf(1.5);
    4.0 / 3.0 * m.sphere_radius.sqrt() * e
}

/// The contact of a sphere whose centre is at `centre` (world) moving at `vel`, over a substep
/// of `dt`; `None` out of contact.
pub(super) fn sphere_contact(m: &Model, centre: [f64; 2], vel: [f64; 2], dt: f64) -> Option<SphereContact> {
    let depth = m.sphere_radius - centre[1];
    if depth <= 0.0 {
        return None;
    }
    let sinking = -vel[1];
    let k_hertz = hertz_factor(m);
    // Linearised where the sinking speed carries the sphere by the substep's end (at least
    // the current depth): a sphere landing at 1 m/s sinks a centimetre in one step.
    let d_lin = depth.max(depth + dt * sinking);
    let f_hertz = k_hertz * d_lin * d_lin.sqrt();
    let slope = 1.5 * k_hertz * d_lin.sqrt();
    let c = m.floor_dissipation;
    let f0 = (f_hertz * (1.0 + 1.5 * c * sinking)).max(0.0);
    if f0 <= 0.0 {
        return None;
    }
    // The motor's force at the substep's start displacement 0 and speed 0 is its stiffness
    // times the target: the law's force at the start (fH extrapolated back to `depth`) minus
    // what is applied explicitly.
    let at_start = f_hertz - slope * (d_lin - depth);
    let mu = m.friction;
    Some(SphereContact {
        point: [centre[0], -0.5 * depth],
        normal: f0,
        stiffness: slope,
        damping: 1.5 * c * f_hertz,
        target: (at_start - f0) / slope,
        friction_damping: mu * f0 / m.transition_velocity,
        friction_max: mu * f0,
    })
}

impl RunEnv {
    /// The elastic energy the Hunt-Crossley floor holds (J): `(2/5) fH d` per sphere in
    /// contact, Simbody's potential of the Hertz force; 0 with rigid contact. The 2017 start
    /// holds ~22 J of it, which the first steps hand back to the skeleton.
    pub fn floor_energy(&self) -> f64 {
        if self.cfg.contact != ContactModel::HuntCrossley {
            return 0.0;
        }
        let m = self.model;
        let k = hertz_factor(m);
        let mut e = 0.0;
        for s in 0..2 {
            let b = self.body(FOOT[s]);
            for sph in [m.heel, m.toe] {
                let d = m.sphere_radius - Self::body_point(&b, [sph[0], sph[1]])[1];
                if d > 0.0 {
                    e += 0.4 * k * d * d * d.sqrt();
                }
            }
        }
        e
    }

    /// The Hunt-Crossley law at the current state under `release`, per foot sphere
    /// (`[foot][heel, toe]`): the force on the foot `[friction, normal]` (N) and the slip
    /// speed at its point (m/s), as OpenSim's `HuntCrossleyForce` evaluates it at a state (a
    /// diagnostic: the substeps solve the law implicitly, so the force applied over the last
    /// substep differs).
    pub fn contact_law(&self, release: FootRelease) -> [[([f64; 2], f64); 2]; 2] {
        let m = self.model;
        let k = hertz_factor(m);
        let simbody = release == FootRelease::Simbody;
        std::array::from_fn(|s| {
            let b = self.body(FOOT[s]);
            let mut released = false;
            [m.heel, m.toe].map(|sph| {
                let centre = Self::body_point(&b, [sph[0], sph[1]]);
                let d = m.sphere_radius - centre[1];
                // At the point the force acts (the overlap's midpoint), as Simbody takes it.
                let vel = Self::point_vel(&b, [centre[0], -0.5 * d.max(0.0)]);
                if d <= 0.0 || released {
                    return ([0.0, 0.0], vel[0]);
                }
                let law = k * d * d.sqrt() * (1.0 - 1.5 * m.floor_dissipation * vel[1]);
                released = simbody && law <= 0.0;
                let normal = law.max(0.0);
                let friction = -m.friction * normal * (vel[0].abs() / m.transition_velocity).min(1.0) * vel[0].signum();
                ([friction, normal], vel[0])
            })
        })
    }

    /// The four contact joints (ground to foot), motors off.
    pub(super) fn add_contact_joints(
        w: &mut PhysicsWorld,
        ground: RigidBodyHandle,
        feet: [RigidBodyHandle; 2],
    ) -> [[ImpulseJointHandle; 2]; 2] {
        let joint = || {
            GenericJointBuilder::new(JointAxesMask::empty())
                .contacts_enabled(false)
                .motor_model(JointAxis::LinX, MotorModel::ForceBased)
                .motor_model(JointAxis::LinY, MotorModel::ForceBased)
                .build()
        };
        feet.map(|f| [(); 2].map(|_| w.impulse_joints.insert(ground, f, joint(), true)))
    }

    /// Set each foot sphere's contact for the next substep of `dt`: the explicit normal force
    /// on its foot and its joint's anchors and motors.
    pub(super) fn set_contacts(&mut self, dt: f64) {
        self.contact_substeps += 1;
        let m = self.model;
        let simbody = self.cfg.foot_release == FootRelease::Simbody;
        for s in 0..2 {
            let foot = self.bodies[FOOT[s]];
            let b = self.body(FOOT[s]);
            let mut released = false;
            for (k, sph) in [m.heel, m.toe].iter().enumerate() {
                let centre = Self::body_point(&b, [sph[0], sph[1]]);
                let vel = Self::point_vel(&b, centre);
                let contact = if released { None } else { sphere_contact(m, centre, vel, dt) };
                // Simbody's pass ends at a sphere in the floor whose force is not positive.
                released |= simbody && contact.is_none() && centre[1] < m.sphere_radius;
                if k == 0 && released != self.released[s] {
                    self.note_release_switch(s, released, dt);
                }
                let Some(jt) = self.world.impulse_joints.get_mut(self.contact_joints[s][k], false) else {
                    continue;
                };
                let data = &mut jt.data;
                let Some(c) = contact else {
                    data.motor_axes = JointAxesMask::empty();
                    continue;
                };
                // Anchors at the force's point on both bodies, axes along the world's.
                let (sn, cs) = b.angle.sin_cos();
                let rel = [c.point[0] - b.pos[0], c.point[1] - b.pos[1]];
                let local = [cs * rel[0] + sn * rel[1], -sn * rel[0] + cs * rel[1]];
                data.set_local_frame1(Pose::new(v2(c.point), 0.0));
                data.set_local_frame2(Pose::new(v2(local), -b.angle as f32));
                data.set_motor(JointAxis::LinY, c.target as f32, 0.0, c.stiffness as f32, c.damping as f32);
                data.set_motor_max_force(JointAxis::LinY, c.normal as f32);
                data.set_motor(JointAxis::LinX, 0.0, 0.0, 0.0, c.friction_damping as f32);
                data.set_motor_max_force(JointAxis::LinX, c.friction_max as f32);
                // At the point, about the COM from the pose (rapier's own copy is stale right
                // after a rebuild).
                let rb = &mut self.world.bodies[foot];
                rb.add_force(Vector::new(0.0, c.normal as f32), false);
                rb.add_torque(((c.point[0] - b.com[0]) * c.normal) as f32, false);
            }
        }
    }

    /// Book a switch of foot `s`'s release, and whether it rebounds (within 10 ms of the last).
    fn note_release_switch(&mut self, s: usize, released: bool, dt: f64) {
        self.released[s] = released;
        self.release_switches += 1;
        let now = self.contact_substeps;
        if self.last_switch[s].is_some_and(|last| (now - last) as f64 * dt <= CONTROL_DT + 1e-9) {
            self.release_rebounds += 1;
        }
        self.last_switch[s] = Some(now);
    }
}
