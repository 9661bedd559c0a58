//! The 2017 osim-rl `RunEnv`, re-created on rapier2d with Thelen-2003 muscles.
//!
//! * **Skeleton**: 7 rapier rigid bodies (pelvis+torso+head, femurs, tibias, feet) joined by
//!   reduced-coordinate (multibody) revolute joints, so joints never drift apart. The knee's
//!   `CustomJoint` translation (SimmSplines of the knee angle) is followed by moving the knee
//!   anchor on the femur every substep.
//! * **Muscles**: 18 musculotendon paths (fixed, conditional and moving points, 3-D with constant
//!   z) with exact moment arms; compliant-tendon Thelen fibres integrated implicitly; their
//!   tension enters as generalized joint torques (OpenSim's `T * r`) applied as torque pairs.
//! * **Contact**: rapier's own contact solver between the heel and toe balls (r = 0.05, friction
//!   0.8) and the floor and obstacle balls. The model's explicit Hunt-Crossley law was tried
//!   first: its friction regularisation (0.8 N per 0.1 m/s of slip on a ~1 kg foot) needs steps
//!   below 0.1 ms to stay stable, i.e. ~100x the cost. Rapier's contacts are implicit, stable at
//!   the 10 ms step (5 ms substeps with held tension), and rigid: the model starts lifted so
//!   its lowest sphere rests on the floor (the original's soft contact let it sink up to 3.9 cm).
//! * **Obstacles** are balls in the plane of motion, i.e. logs across the track: the original's
//!   spheres sat at z = 0 between the feet (z = +-0.09), and with the radius the observation
//!   reports (r >= 0.05) most would be missed in 3-D. The physical radius is the observed one.
//! * **Limits**: CoordinateLimitForces as implicit spring-dampers: rapier's multibody joint
//!   springs and dampers (the default [`MuscleCoupling::Implicit`]) or its joint motors
//!   ([`MuscleCoupling::Held`]); explicit limit torques on the light foot need ~0.3 ms steps.
//!   The reward penalty uses the same law computed as torques ([`limit_torque`]).
//! * Muscles, limits and the knee anchor are updated at every substep (`substeps` per 0.01 s
//!   control step; one by default).
//! * **Physics versions**: run folders saved before the implicit coupling became the default
//!   ran on two substeps of held tension with the regula falsi; [`fill_legacy_physics`] keeps
//!   them loading that way, and [`RunnerConfig::held_physics`] builds that physics.

// Index loops over legs (0..2) and joints (0..3) mirror the model's equations.
#![allow(clippy::needless_range_loop)]

pub mod features;
pub mod model;
pub mod muscles;
pub mod spline;

use super::{ActionSpace, Env, Info, MirrorMap, Step, check_action};
use crate::util::{Rng, rng};
use anyhow::Result;
pub use features::{ObservationConfig, Shaping};
use model::{LimitDef, Model};
pub use muscles::FibreSolver;
use muscles::{
    LegFrames, activation_step, equilibrium_fibre_length, fibre_step_newton, fibre_step_newton_with_stiffness, fibre_step_regula_falsi,
    path_length, tension_stiffness,
};
use rand::Rng as _;
use rand_distr::{Distribution, StandardNormal};
use rapier2d::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Number of muscles.
pub const N_MUSCLES: usize = 18;
/// Observation length.
pub const OBS_SIZE: usize = 41;
/// Gravity (m/s^2), as in the model file.
pub const GRAVITY: f64 = 9.80665;
/// Control step (s).
pub const CONTROL_DT: f64 = 0.01;
/// Episode length in control steps.
pub const MAX_STEPS: usize = 1000;
/// Pelvis height below which the runner has fallen (m).
pub const FALL_HEIGHT: f64 = 0.65;

/// Runner settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunnerConfig {
    /// 0: flat; 1: obstacles; 2: obstacles and psoas strength randomisation.
    pub difficulty: u32,
    /// Obstacles at difficulty >= 1: 3 (round 1) or 10 (round 2).
    pub max_obstacles: usize,
    /// Physics substeps per 0.01 s control step (default 1); muscles, limits and the knee
    /// anchor are updated once per substep. The default [`MuscleCoupling::Implicit`] is sound
    /// at 1; [`MuscleCoupling::Held`] needs 2: with 1, a muscle force held for 10 ms flings the
    /// light foot to ~300 rad/s (`benches/runner.rs` prints the joint-speed spread and the
    /// tracking error per setting).
    pub substeps: usize,
    /// Rapier solver iterations per substep (rapier 0.36 runs them as internal substeps of
    /// the multibody and contact solve).
    pub solver_iterations: usize,
    /// Rapier's separate position-correction passes per iteration (its default is 1). With 0
    /// the correction rides in the velocity solve: the joint-speed spread then matches a 16x
    /// finer simulation, where 1 pass made the contacts jitter (median |qd| 1.15 vs 0.64 rad/s)
    /// and cost 20% more.
    pub stabilization_iterations: usize,
    /// How each fibre's implicit-Euler step is solved: `newton` (default) or `regula_falsi`
    /// (the same root to 1e-7 lopt, ~1.2x slower; see [`FibreSolver`]).
    pub fibre_solver: FibreSolver,
    /// How muscle tension meets the skeleton: `implicit` (default, sound at one substep) or
    /// `held` (needs two; see [`MuscleCoupling`]).
    pub muscle_coupling: MuscleCoupling,
    /// What the agent observes: the 2017 observation (default) or normalised features.
    pub observation: ObservationConfig,
    /// Optional reward shaping, reported in `info.shaping` apart from the 2017 reward.
    pub shaping: Shaping,
}

impl Default for RunnerConfig {
    fn default() -> Self {
        Self {
            difficulty: 0,
            max_obstacles: 3,
            substeps: 1,
            solver_iterations: 1,
            stabilization_iterations: 0,
            fibre_solver: FibreSolver::Newton,
            muscle_coupling: MuscleCoupling::Implicit,
            observation: ObservationConfig::default(),
            shaping: Shaping::default(),
        }
    }
}

/// How muscle tension and the joint limits act on rapier's skeleton within a substep
/// (`[runner] muscle_coupling`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MuscleCoupling {
    /// Each muscle's tension is held over the substep and applied as joint torques; the limits
    /// are rapier joint motors (implicit spring-dampers solved with the contacts). Explicit in
    /// the joint angles, so it needs 2 substeps (with 1 the foot is flung to ~300 rad/s). The
    /// physics of every run saved before [`Self::Implicit`] became the default, and of the
    /// `paper` preset, which pins it ([`RunnerConfig::held_physics`]).
    Held,
    /// Linearly implicit midpoint coupling, the default. Each muscle's tension is taken at the
    /// mid-step path length the current joint speeds predict and applied as joint torques;
    /// the error of that prediction is corrected implicitly through rapier's multibody joint
    /// springs (backward Euler, `dt^2 k` on the mass matrix's diagonal), with half the joints'
    /// muscle stiffness `K_c = sum_i k_i r_ic^2` (`k_i` from [`muscles::tension_stiffness`]:
    /// the tendon in series with the implicitly stepped fibre). That makes the stiff
    /// tendon-on-foot mode, which flings the foot when the tension is held for 10 ms,
    /// implicitly damped. The limits become such springs and dampers too, so they cost no
    /// solver constraint; the cross-joint terms of the two-joint muscles stay explicit. At one
    /// substep it runs about twice as fast as held tension at two and follows a 16-substep
    /// simulation more closely over 0.3 s (`benches/runner.rs`). A different integrator, so
    /// gaits learned on `held` do not carry over bit for bit.
    #[default]
    Implicit,
}

impl RunnerConfig {
    /// The physics every agent trained before the implicit coupling became the default ran
    /// on: two substeps of held tension, fibres by regula falsi (other fields default).
    pub fn held_physics() -> Self {
        Self {
            substeps: 2,
            fibre_solver: FibreSolver::RegulaFalsi,
            muscle_coupling: MuscleCoupling::Held,
            ..Self::default()
        }
    }
}

/// Fill the physics settings a saved `[runner]` table predates with what that run ran on: a
/// run saved before `fibre_solver` existed used the regula falsi, one saved before
/// `muscle_coupling` existed held tension (and a missing `substeps` means those versions' 2).
/// Saved configs carry every field, so only old ones lack any; hand-written configs and
/// presets do not pass through this and get the defaults.
pub fn fill_legacy_physics(runner: &mut toml::Table) {
    for (key, legacy) in [("fibre_solver", "regula_falsi"), ("muscle_coupling", "held")] {
        runner.entry(key).or_insert_with(|| toml::Value::String(legacy.into()));
    }
    runner.entry("substeps").or_insert(toml::Value::Integer(2));
}

/// An obstacle: centre (x, y) and radius, all in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle {
    /// Centre x.
    pub x: f64,
    /// Centre y.
    pub y: f64,
    /// Radius (physical and observed: the 2017 mismatch is fixed).
    pub r: f64,
}

/// Index of the revolute joints' angle in rapier's 2-D spatial layout (x, y, angle).
const ANG_AXIS: usize = 2;

// Body indices.
const PELVIS: usize = 0;
const FEMUR: [usize; 2] = [1, 4];
const TIBIA: [usize; 2] = [2, 5];
const FOOT: [usize; 2] = [3, 6];

#[derive(Debug, Clone, Copy, Default)]
struct BodyState {
    pos: [f64; 2], // frame origin
    angle: f64,
    com: [f64; 2], // world COM
    vel: [f64; 2], // COM velocity
    angvel: f64,
}

/// Joint angles and rates read off the bodies: `[side][hip, knee, ankle]`.
#[derive(Debug, Clone, Copy, Default)]
struct Joints {
    q: [[f64; 3]; 2],
    qd: [[f64; 3]; 2],
}

/// The Learning-to-Run environment.
pub struct RunEnv {
    cfg: RunnerConfig,
    model: &'static Model,
    world: PhysicsWorld,
    bodies: [RigidBodyHandle; 7],
    joints: [[MultibodyJointHandle; 3]; 2],
    activation: [f64; N_MUSCLES],
    fibre: [f64; N_MUSCLES],
    /// Fibre lengthening speeds of the last substep: the warm start of the next fibre solve.
    fibre_speed: [f64; N_MUSCLES],
    work: f64,
    /// The last substep's muscle torques: their work is booked when the next read of the
    /// joints (next substep, or the end of the step) sees the new speeds.
    pending_work: Option<PendingWork>,
    excitation: [f64; N_MUSCLES],
    strength: [f64; N_MUSCLES],
    obstacles: Vec<Obstacle>,
    rng: Rng,
    steps: usize,
    start_x: f64,
    last_x: f64,
    blowups: u64,
    dead: bool,
    timing: Option<Timing>,
    history: features::History,
    /// The joints the end of the last step read, for the next substep's start: the world has
    /// not moved in between, and a read (7 poses with their trig) is ~1.3% of a step.
    read_at_step_end: Option<Joints>,
    /// Equilibrium fibre lengths of the last build, keyed by its leg pose and activations:
    /// every reset starts from the same ones, and the 18 bisections are ~70% of a rebuild.
    start_fibres: Option<StartFibres>,
}

/// Equilibrium fibre lengths of a leg pose and activations.
#[derive(Debug, Clone, Copy)]
struct StartFibres {
    legs: [[f64; 3]; 2],
    activation: [f64; N_MUSCLES],
    fibre: [f64; N_MUSCLES],
}

/// A substep's muscle torques, kept until the next read of the joints books their work.
#[derive(Debug, Clone, Copy)]
struct PendingWork {
    /// Torques held over the substep.
    tau: [[f64; 3]; 2],
    /// The muscles' implicit spring stiffness (zero unless [`MuscleCoupling::Implicit`]).
    stiffness: [[f64; 3]; 2],
    /// Joint speeds at the substep's start.
    qd: [[f64; 3]; 2],
    /// Substep length (s).
    dt: f64,
}

/// Where a runner's time went (see [`RunEnv::set_timing`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Timing {
    /// Control steps timed.
    pub steps: u64,
    /// Whole `step` calls (s).
    pub total_s: f64,
    /// Muscle paths, activation and fibre dynamics, limits and knee anchor (s).
    pub muscles_s: f64,
    /// rapier's pipeline step: multibody dynamics, contacts, joint motors (s).
    pub physics_s: f64,
}

fn wrap(a: f64) -> f64 {
    let mut a = a;
    while a > std::f64::consts::PI {
        a -= 2.0 * std::f64::consts::PI;
    }
    while a < -std::f64::consts::PI {
        a += 2.0 * std::f64::consts::PI;
    }
    a
}

fn quintic_step(x: f64, x0: f64, x1: f64) -> f64 {
    let t = ((x - x0) / (x1 - x0)).clamp(0.0, 1.0);
    t * t * t * (10.0 + t * (-15.0 + 6.0 * t))
}

/// OpenSim CoordinateLimitForce: stiffness ramps in over `transition` past each limit, damping
/// acts only there.
pub fn limit_torque(l: &LimitDef, q: f64, qd: f64) -> f64 {
    let up = quintic_step(q, l.q_up, l.q_up + l.transition);
    let low = 1.0 - quintic_step(q, l.q_low - l.transition, l.q_low);
    -l.k_up * (q - l.q_up) * up - l.k_low * (q - l.q_low) * low - l.damping * qd * (up + low)
}

fn v2(p: [f64; 2]) -> Vector {
    Vector::new(p[0] as f32, p[1] as f32)
}

impl RunEnv {
    /// A runner with these settings (call `reset` before stepping).
    pub fn new(cfg: RunnerConfig) -> Self {
        let model = Model::get();
        let mut env = Self {
            cfg,
            model,
            world: PhysicsWorld::new(),
            bodies: [RigidBodyHandle::invalid(); 7],
            joints: [[MultibodyJointHandle::invalid(); 3]; 2],
            activation: [0.05; N_MUSCLES],
            fibre: [0.1; N_MUSCLES],
            fibre_speed: [0.0; N_MUSCLES],
            work: 0.0,
            pending_work: None,
            excitation: [0.0; N_MUSCLES],
            strength: [1.0; N_MUSCLES],
            obstacles: Vec::new(),
            rng: rng(0, 2),
            steps: 0,
            start_x: 0.0,
            last_x: 0.0,
            blowups: 0,
            dead: false,
            timing: None,
            history: features::History::default(),
            read_at_step_end: None,
            start_fibres: None,
        };
        env.build_world(model.default_pelvis, [[0.0; 3]; 2]);
        env
    }

    /// Settings.
    pub fn config(&self) -> &RunnerConfig {
        &self.cfg
    }
    /// The obstacles of this episode, sorted by x.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }
    /// Muscle strength factors (psoas randomisation at difficulty >= 2).
    pub fn strengths(&self) -> &[f64; N_MUSCLES] {
        &self.strength
    }
    /// Current activations.
    pub fn activations(&self) -> &[f64; N_MUSCLES] {
        &self.activation
    }
    /// Episodes ended by a numerical blow-up since this env was made.
    pub fn blowups(&self) -> u64 {
        self.blowups
    }
    /// Start (or stop, with `false`) timing the sections of `step`; off by default because the
    /// clock reads cost ~0.1 µs per substep.
    pub fn set_timing(&mut self, on: bool) {
        self.timing = on.then(Timing::default);
    }

    /// Time split since [`Self::set_timing`]`(true)`.
    pub fn timing(&self) -> Option<Timing> {
        self.timing
    }

    /// Control steps taken in this episode.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Rebuild the rapier world in the pose given by pelvis `[tilt, x, y]` and leg angles.
    fn build_world(&mut self, pelvis: [f64; 3], legs: [[f64; 3]; 2]) {
        let m = self.model;
        self.pending_work = None;
        let mut w = PhysicsWorld::new();
        w.gravity = Vector::new(0.0, -GRAVITY as f32);
        w.integration_parameters.dt = (CONTROL_DT / self.cfg.substeps.max(1) as f64) as f32;
        w.integration_parameters.num_solver_iterations = self.cfg.solver_iterations.max(1);
        w.integration_parameters.num_internal_stabilization_iterations = self.cfg.stabilization_iterations;
        let [tilt, px, mut py] = pelvis;
        // Rapier's contacts are rigid: a start with the spheres sunk into the floor (the
        // original's soft Hunt-Crossley equilibrium, up to 3.9 cm) would be pushed out violently.
        // The model is lifted until the lowest sphere rests on the floor.
        let lowest = Self::lowest_sphere(m, [tilt, px, py], legs);
        if lowest < m.sphere_radius {
            py += m.sphere_radius - lowest;
        }
        let pelvis_pose = Pose::new(Vector::new(px as f32, py as f32), tilt as f32);
        let mk = |w: &mut PhysicsWorld, pose: Pose, b: &model::BodyDef| {
            let rb = RigidBodyBuilder::dynamic()
                .pose(pose)
                .additional_mass_properties(MassProperties::new(v2(b.com), b.mass as f32, b.izz as f32))
                .can_sleep(false)
                .build();
            w.bodies.insert(rb)
        };
        let mut handles = [RigidBodyHandle::invalid(); 7];
        handles[PELVIS] = mk(&mut w, pelvis_pose, &m.pelvis);
        let mut joints = [[MultibodyJointHandle::invalid(); 3]; 2];
        for side in 0..2 {
            let fr = LegFrames::new(m, legs[side]);
            let q = legs[side];
            let pose_of = |o: [f64; 2], ang: f64| {
                let p = pelvis_pose.transform_point(v2(o));
                Pose::new(p, (tilt + ang) as f32)
            };
            handles[FEMUR[side]] = mk(&mut w, pose_of(fr.o_femur, q[0]), &m.femur);
            handles[TIBIA[side]] = mk(&mut w, pose_of(fr.o_tibia, q[0] + q[1]), &m.tibia);
            handles[FOOT[side]] = mk(&mut w, pose_of(fr.o_foot, q[0] + q[1] + q[2]), &m.foot);
            let joint = |a1: [f64; 2]| {
                RevoluteJointBuilder::new()
                    .local_anchor1(v2(a1))
                    .local_anchor2(Vector::ZERO)
                    .contacts_enabled(false)
                    .motor_model(MotorModel::ForceBased)
            };
            // Reduced-coordinate (multibody) joints: impulse joints drift ~1 cm under the 50 kg
            // pelvis and their position correction pumped energy into the chain.
            let mut ins = |a: usize, b: usize, anchor: [f64; 2]| {
                w.multibody_joints
                    .insert(handles[a], handles[b], joint(anchor), true)
                    .expect("tree joint")
            };
            joints[side][0] = ins(PELVIS, FEMUR[side], m.hip_loc);
            joints[side][1] = ins(FEMUR[side], TIBIA[side], fr.knee_offset);
            joints[side][2] = ins(TIBIA[side], FOOT[side], m.ankle_loc);
        }
        // Contact: rapier's own (implicit) contact solver between the heel/toe balls and the
        // floor and obstacles. Only feet touch the environment; the two feet, which sit at
        // different z in the original, never touch each other.
        let feet = InteractionGroups::new(Group::GROUP_1, Group::GROUP_2, InteractionTestMode::And);
        let world_group = InteractionGroups::new(Group::GROUP_2, Group::GROUP_1, InteractionTestMode::And);
        for s in 0..2 {
            for sph in [m.heel, m.toe] {
                let c = ColliderBuilder::ball(m.sphere_radius as f32)
                    .translation(Vector::new(sph[0] as f32, sph[1] as f32))
                    .friction(m.friction as f32)
                    .restitution(0.0)
                    .density(0.0)
                    .collision_groups(feet)
                    .build();
                w.colliders.insert_with_parent(c, handles[FOOT[s]], &mut w.bodies);
            }
        }
        let ground = w.bodies.insert(RigidBodyBuilder::fixed().build());
        let floor = ColliderBuilder::cuboid(1.0e4, 1.0)
            .translation(Vector::new(0.0, -1.0))
            .friction(m.friction as f32)
            .collision_groups(world_group)
            .build();
        w.colliders.insert_with_parent(floor, ground, &mut w.bodies);
        for o in &self.obstacles {
            let c = ColliderBuilder::ball(o.r as f32)
                .translation(Vector::new(o.x as f32, o.y as f32))
                .friction(0.0)
                .collision_groups(world_group)
                .build();
            w.colliders.insert_with_parent(c, ground, &mut w.bodies);
        }
        self.world = w;
        self.bodies = handles;
        self.joints = joints;
        self.read_at_step_end = None;
        // Fibres start in static equilibrium with the current activations (the 2017 env left
        // them at 0.1 m, not equilibrated, which only adds a start-up transient). Path lengths
        // depend on the leg angles alone, so the pose and activations decide the result.
        self.fibre_speed = [0.0; N_MUSCLES];
        match self.start_fibres {
            Some(c) if c.legs == legs && c.activation == self.activation => self.fibre = c.fibre,
            _ => {
                for s in 0..2 {
                    let fr = LegFrames::new(m, legs[s]);
                    for k in 0..9 {
                        let i = s * 9 + k;
                        let (l, _) = path_length(&m.muscles[i], &fr);
                        self.fibre[i] = equilibrium_fibre_length(&m.muscles[i], self.activation[i], l);
                    }
                }
                self.start_fibres = Some(StartFibres {
                    legs,
                    activation: self.activation,
                    fibre: self.fibre,
                });
            }
        }
    }

    /// Height of the lowest heel/toe sphere centre for a pose.
    fn lowest_sphere(m: &Model, pelvis: [f64; 3], legs: [[f64; 3]; 2]) -> f64 {
        let [tilt, _, py] = pelvis;
        let (st, ct) = tilt.sin_cos();
        let mut lowest = f64::INFINITY;
        for q in legs {
            let fr = LegFrames::new(m, q);
            for sph in [m.heel, m.toe] {
                let p = fr.point(model::Seg::Foot, [sph[0], sph[1]]);
                lowest = lowest.min(py + st * p[0] + ct * p[1]);
            }
        }
        lowest
    }

    /// Put the model in a pose given by coordinates (tilt, x, y, then hip/knee/ankle right and
    /// left), at rest. Used by tests and to inspect geometry.
    pub fn set_pose(&mut self, pelvis: [f64; 3], legs: [[f64; 3]; 2]) {
        self.build_world(pelvis, legs);
        self.last_x = pelvis[1];
        self.start_x = pelvis[1];
    }

    fn body_def(&self, i: usize) -> &'static model::BodyDef {
        let m = self.model;
        match i {
            PELVIS => &m.pelvis,
            1 | 4 => &m.femur,
            2 | 5 => &m.tibia,
            _ => &m.foot,
        }
    }

    fn body(&self, i: usize) -> BodyState {
        let rb = &self.world.bodies[self.bodies[i]];
        let p = rb.position();
        let v = rb.linvel();
        let pos = [p.translation.x as f64, p.translation.y as f64];
        let angle = p.rotation.angle() as f64;
        // World COM from the pose: rapier refreshes its own copy only inside a step, so right
        // after a (re)build it is stale.
        let (s, c) = angle.sin_cos();
        let lc = self.body_def(i).com;
        let com = [pos[0] + c * lc[0] - s * lc[1], pos[1] + s * lc[0] + c * lc[1]];
        BodyState {
            pos,
            angle,
            com,
            vel: [v.x as f64, v.y as f64],
            angvel: rb.angvel() as f64,
        }
    }

    fn read(&self) -> ([BodyState; 7], Joints) {
        let b: [BodyState; 7] = std::array::from_fn(|i| self.body(i));
        let mut j = Joints::default();
        for s in 0..2 {
            let chain = [PELVIS, FEMUR[s], TIBIA[s], FOOT[s]];
            for c in 0..3 {
                j.q[s][c] = wrap(b[chain[c + 1]].angle - b[chain[c]].angle);
                j.qd[s][c] = b[chain[c + 1]].angvel - b[chain[c]].angvel;
            }
        }
        (b, j)
    }

    /// Joint coordinates as OpenSim orders them: hip, knee, ankle (right), then left.
    pub fn joint_angles(&self) -> [[f64; 3]; 2] {
        self.read().1.q
    }

    /// Joint speeds (rad/s), ordered as [`Self::joint_angles`].
    pub fn joint_speeds(&self) -> [[f64; 3]; 2] {
        self.read().1.qd
    }

    /// Lock one joint (`side` 0 right / 1 left; `joint` 0 hip, 1 knee, 2 ankle) at its current
    /// angle, for tests that isolate a joint.
    pub fn lock_joint(&mut self, side: usize, joint: usize) {
        let q = self.read().1.q[side][joint] as f32;
        if let Some(jt) = self.joint_mut(side, joint) {
            jt.set_limits(JointAxis::AngX, [q, q]);
        }
    }

    /// Hold the pelvis still (a fixed multibody root), for tests that isolate the legs.
    pub fn fix_pelvis(&mut self) {
        let rb = &mut self.world.bodies[self.bodies[PELVIS]];
        rb.set_body_type(RigidBodyType::Fixed, true);
    }

    /// Velocity of a world point attached to body state `b`.
    fn point_vel(b: &BodyState, p: [f64; 2]) -> [f64; 2] {
        [b.vel[0] - b.angvel * (p[1] - b.com[1]), b.vel[1] + b.angvel * (p[0] - b.com[0])]
    }

    fn body_point(b: &BodyState, local: [f64; 2]) -> [f64; 2] {
        let (s, c) = b.angle.sin_cos();
        [b.pos[0] + c * local[0] - s * local[1], b.pos[1] + s * local[0] + c * local[1]]
    }

    fn substep(&mut self) {
        let m = self.model;
        let t0 = self.timing.as_ref().map(|_| Instant::now());
        let j = match self.read_at_step_end.take() {
            Some(j) => j,
            None => self.read().1,
        };
        self.settle_work(&j.qd);
        let dt = CONTROL_DT / self.cfg.substeps.max(1) as f64;
        let mut tau = [[0.0f64; 3]; 2];
        let implicit = self.cfg.muscle_coupling == MuscleCoupling::Implicit;
        let mut muscle_stiffness = [[0.0f64; 3]; 2];
        for s in 0..2 {
            let fr = LegFrames::new(m, j.q[s]);
            // The knee translation is held over the substep: take it at the mid-step angle.
            let knee_mid = j.q[s][1] + 0.5 * j.qd[s][1] * dt;
            let (kx, ky) = (m.knee_x.eval(knee_mid).0, m.knee_y.eval(knee_mid).0);
            if let Some(joint) = self.joint_mut(s, 1) {
                joint.set_local_anchor1(v2([kx, ky]));
            }
            let mut stiffness = [0.0f64; 3];
            for k in 0..9 {
                let i = s * 9 + k;
                let mus = &m.muscles[i];
                let (l, dl) = path_length(mus, &fr);
                // Implicit coupling takes the tension at the mid-step path length that the
                // current joint speeds predict (dL/dt = dL/dq . qd); the spring below corrects
                // for the speeds' change over the step.
                let l = if implicit {
                    l + 0.5 * dt * (dl[0] * j.qd[s][0] + dl[1] * j.qd[s][1] + dl[2] * j.qd[s][2])
                } else {
                    l
                };
                self.activation[i] = activation_step(mus, self.activation[i], self.excitation[i], dt);
                let (a, lm0) = (self.activation[i], self.fibre[i]);
                let v0 = self.fibre_speed[i];
                // Implicit coupling needs each muscle's stiffness: Newton has it from its last
                // evaluation, the regula falsi (no derivatives) pays one more.
                let (lm, ft, kt) = match self.cfg.fibre_solver {
                    FibreSolver::Newton if implicit => fibre_step_newton_with_stiffness(mus, a, lm0, v0, l, dt),
                    FibreSolver::Newton => {
                        let (lm, ft) = fibre_step_newton(mus, a, lm0, v0, l, dt);
                        (lm, ft, 0.0)
                    }
                    FibreSolver::RegulaFalsi => {
                        let (lm, ft) = fibre_step_regula_falsi(mus, a, lm0, l, dt);
                        (lm, ft, if implicit { tension_stiffness(mus, a, lm, l, dt) } else { 0.0 })
                    }
                };
                (self.fibre[i], self.fibre_speed[i]) = (lm, (lm - lm0) / dt);
                let t = ft * self.strength[i];
                for c in 0..3 {
                    tau[s][c] -= t * dl[c]; // generalized force T * r, r = -dL/dq
                }
                if implicit {
                    // d(tau_c)/d(q_c) = -k dL/dq_c^2: the diagonal of -k dL dL^T.
                    let kt = kt * self.strength[i];
                    for c in 0..3 {
                        stiffness[c] += kt * dl[c] * dl[c];
                    }
                }
            }
            for c in 0..3 {
                let l = &m.limits[c];
                let q = j.q[s][c];
                let up = quintic_step(q, l.q_up, l.q_up + l.transition);
                let low = 1.0 - quintic_step(q, l.q_low - l.transition, l.q_low);
                let (target, w) = if up > 0.0 { (l.q_up, up) } else { (l.q_low, low) };
                let (kk, dd) = if up > 0.0 { (l.k_up, l.damping) } else { (l.k_low, l.damping) };
                if implicit {
                    // The muscles' correction is a spring of half their stiffness K about the
                    // end position the current speed predicts: in rapier's backward Euler it
                    // gives -(K/2) dt (qd' - qd), i.e. implicit damping of the speed change,
                    // which is what keeps the stiff tendon-on-foot mode stable at 10 ms. (A
                    // quarter, the consistent midpoint correction, peaked at ~120 rad/s; the
                    // full K, plain backward Euler, damped the gait: 77 mrad from the fine
                    // reference in 0.3 s, against 18 mrad with half; `benches/runner.rs`.)
                    // One spring per joint carries it and the limit's -k w (q' - target):
                    // they sum to -(K/2 + k w) (q' - rest); the limit damping d w is rapier's
                    // implicit joint damping. Rapier's coordinate differs from `q` by a constant.
                    let half = 0.5 * stiffness[c];
                    let ks = half + kk * w;
                    let predicted = q + dt * j.qd[s][c];
                    let rest = if ks > 0.0 { (half * predicted + kk * w * target) / ks } else { q };
                    if let Some((mb, link)) = self.world.multibody_joints.get_mut(self.joints[s][c]) {
                        let link = mb.link_mut(link).expect("runner joint link");
                        let coord = link.joint.coords()[ANG_AXIS];
                        link.joint.set_spring(ANG_AXIS, ks as f32, (coord as f64 + rest - q) as f32);
                        let dof = link.assembly_id();
                        mb.damping_mut()[dof] = (dd * w) as f32;
                    }
                    muscle_stiffness[s][c] = half;
                    continue;
                }
                // Limits as implicit spring-dampers in rapier's solver (joint motors): explicit
                // limit torques on the light foot need ~0.3 ms steps to stay stable.
                if let Some(jt) = self.joint_mut(s, c) {
                    if w > 0.0 {
                        jt.set_motor(JointAxis::AngX, target as f32, 0.0, (kk * w) as f32, (dd * w) as f32);
                        jt.set_motor_max_force(JointAxis::AngX, f32::MAX);
                    } else {
                        // Inside the limits the motor is switched off, not zeroed: a motor with
                        // zero gains is not inert in rapier (it holds the velocity), and one with
                        // a zero force budget is inert but still costs a constraint (an LU solve
                        // of the multibody's mass matrix per substep, plus its solver rows).
                        jt.motor_axes.remove(JointAxesMask::ANG_X);
                    }
                }
            }
        }
        let t1 = t0.map(|_| Instant::now());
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
        self.world.step();
        if let (Some(t), Some(t0), Some(t1)) = (self.timing.as_mut(), t0, t1) {
            t.muscles_s += (t1 - t0).as_secs_f64();
            t.physics_s += t1.elapsed().as_secs_f64();
        }
        self.pending_work = Some(PendingWork {
            tau,
            stiffness: muscle_stiffness,
            qd: j.qd,
            dt,
        });
    }

    /// Book the last substep's muscle work. The torques are held over the substep and rapier
    /// moves the joints with their new speeds, so the work is exactly `tau * qd_new * dt`; the
    /// new speeds come from the read the next substep (or the step's end) makes anyway.
    fn settle_work(&mut self, qd: &[[f64; 3]; 2]) {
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

    fn joint_mut(&mut self, side: usize, c: usize) -> Option<&mut GenericJoint> {
        let (mb, link) = self.world.multibody_joints.get_mut(self.joints[side][c])?;
        Some(&mut mb.link_mut(link)?.joint.data)
    }

    /// Work done by the muscles on the skeleton since reset (J).
    pub fn muscle_work(&self) -> f64 {
        self.work
    }

    /// Total mechanical energy (kinetic + gravitational potential), J.
    pub fn mechanical_energy(&self) -> f64 {
        let mut e = 0.0;
        for i in 0..7 {
            let d = self.body_def(i);
            let s = self.body(i);
            e += 0.5 * d.mass * (s.vel[0].powi(2) + s.vel[1].powi(2)) + 0.5 * d.izz * s.angvel * s.angvel;
            e += d.mass * GRAVITY * s.com[1];
        }
        e
    }

    fn state_ok(&self, b: &[BodyState; 7]) -> bool {
        let m = self.model;
        for s in b {
            let vals = [s.pos[0], s.pos[1], s.angle, s.vel[0], s.vel[1], s.angvel];
            if vals.iter().any(|v| !v.is_finite()) {
                return false;
            }
            if s.vel[0].hypot(s.vel[1]) > 50.0 || s.angvel.abs() > 300.0 {
                return false;
            }
        }
        // A joint pulled apart by more than 10 cm is a blow-up, not a pose.
        for s in 0..2 {
            let hip = Self::body_point(&b[PELVIS], m.hip_loc);
            let f = b[FEMUR[s]].pos;
            if (hip[0] - f[0]).hypot(hip[1] - f[1]) > 0.1 {
                return false;
            }
        }
        true
    }

    fn limit_penalty(&self, j: &Joints) -> f64 {
        let mut s2 = 0.0;
        for s in 0..2 {
            for c in 0..3 {
                s2 += limit_torque(&self.model.limits[c], j.q[s][c], j.qd[s][c]).powi(2);
            }
        }
        s2.sqrt()
    }

    /// The agent's observation: the 2017 values, or the feature frames.
    fn observe(&mut self, b: &[BodyState; 7], j: &Joints) -> Vec<f32> {
        if !self.cfg.observation.features {
            return self.observe_2017(b, j);
        }
        let m = self.model;
        let p = &b[PELVIS];
        let pv = Self::point_vel(p, p.pos);
        let px = p.pos[0];
        let point = |s: usize, local: [f64; 2]| {
            let f = &b[FOOT[s]];
            let w = Self::body_point(f, local);
            (w, Self::point_vel(f, w))
        };
        let toes = [point(0, m.toes_origin), point(1, m.toes_origin)];
        // The talus is the foot body's origin.
        let talus = [point(0, [0.0; 2]), point(1, [0.0; 2])];
        let input = features::FrameInput {
            pelvis: [p.angle, px, p.pos[1], p.angvel, pv[0], pv[1]],
            q: j.q,
            qd: j.qd,
            com: self.centre_of_mass(b),
            head: Self::body_point(p, m.head_origin),
            torso: Self::body_point(p, m.torso_origin),
            toes: [toes[0].0, toes[1].0],
            talus: [talus[0].0, talus[1].0],
            toes_vel: [toes[0].1, toes[1].1],
            talus_vel: [talus[0].1, talus[1].1],
            psoas: [self.strength[3], self.strength[12]],
            next: self.obstacles.iter().find(|ob| ob.x + ob.r >= px).map(|o| [o.x, o.y, o.r]),
            prev: self.obstacles.iter().rev().find(|ob| ob.x + ob.r < px).map(|o| [o.x, o.y, o.r]),
        };
        let frame = features::frame(&input);
        self.history.observe(&self.cfg.observation, frame)
    }

    /// Whole-body centre of mass and its velocity: `[x, y, vx, vy]`.
    fn centre_of_mass(&self, b: &[BodyState; 7]) -> [f64; 4] {
        let (mut c, mut mt) = ([0.0; 4], 0.0);
        for (i, s) in b.iter().enumerate() {
            let mass = self.body_def(i).mass;
            for (c, v) in c.iter_mut().zip([s.com[0], s.com[1], s.vel[0], s.vel[1]]) {
                *c += mass * v;
            }
            mt += mass;
        }
        c.map(|v| v / mt)
    }

    fn observe_2017(&self, b: &[BodyState; 7], j: &Joints) -> Vec<f32> {
        let m = self.model;
        let p = &b[PELVIS];
        let pv = Self::point_vel(p, p.pos);
        let mut o = Vec::with_capacity(OBS_SIZE);
        o.extend([p.angle, p.pos[0], p.pos[1], p.angvel, pv[0], pv[1]]);
        for s in 0..2 {
            o.extend(j.q[s]);
        }
        for s in 0..2 {
            o.extend(j.qd[s]);
        }
        o.extend(self.centre_of_mass(b));
        let head = Self::body_point(p, m.head_origin);
        let torso = Self::body_point(p, m.torso_origin);
        o.extend(head);
        o.extend(p.pos);
        o.extend(torso);
        o.extend(Self::body_point(&b[FOOT[1]], m.toes_origin));
        o.extend(Self::body_point(&b[FOOT[0]], m.toes_origin));
        o.extend(b[FOOT[1]].pos);
        o.extend(b[FOOT[0]].pos);
        o.push(self.strength[12]); // iliopsoas_l (the 2017 code read glut_max_l here)
        o.push(self.strength[3]); // iliopsoas_r
        let px = p.pos[0];
        match self.obstacles.iter().find(|ob| ob.x + ob.r >= px) {
            Some(ob) => o.extend([ob.x - px, ob.y, ob.r]),
            None => o.extend([100.0, 0.0, 0.0]),
        }
        o.into_iter().map(|v| v as f32).collect()
    }

    fn draw_obstacles(&mut self) {
        self.obstacles.clear();
        self.strength = [1.0; N_MUSCLES];
        if self.cfg.difficulty == 0 {
            return;
        }
        let n_first = self.cfg.max_obstacles.min(3);
        let exp = |rng: &mut Rng| -0.05 * (1.0 - rng.random::<f64>()).ln();
        let xs: Vec<f64> = (0..n_first).map(|_| self.rng.random_range(1.0..5.0)).collect();
        let ys: Vec<f64> = (0..n_first).map(|_| self.rng.random_range(-0.25..0.25)).collect();
        let rs: Vec<f64> = (0..n_first).map(|_| 0.05 + exp(&mut self.rng)).collect();
        for i in 0..n_first {
            self.obstacles.push(Obstacle {
                x: xs[i],
                y: ys[i] * rs[i],
                r: rs[i],
            });
        }
        if self.cfg.max_obstacles > 3 {
            let extra = self.cfg.max_obstacles.min(20) - 3;
            let mut x = 5.0;
            let xs: Vec<f64> = (0..extra)
                .map(|_| {
                    x += self.rng.random_range(2.0..4.0);
                    x
                })
                .collect();
            let ys: Vec<f64> = (0..extra).map(|_| self.rng.random_range(-0.05..0.25)).collect();
            let rs: Vec<f64> = (0..extra).map(|_| 0.05 + exp(&mut self.rng)).collect();
            for i in 0..extra {
                self.obstacles.push(Obstacle {
                    x: xs[i],
                    y: ys[i] * rs[i],
                    r: rs[i],
                });
            }
        }
        self.obstacles
            .sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)).then(a.r.total_cmp(&b.r)));
        if self.cfg.difficulty >= 2 {
            for idx in [3, 12] {
                let n: f64 = StandardNormal.sample(&mut self.rng);
                self.strength[idx] = (1.0 - 0.1 * n).max(0.5);
            }
        }
    }

    /// Largest joint gap (m): distance between a joint's two anchors (impulse-joint drift).
    pub fn joint_gap(&self) -> f64 {
        let (b, j) = self.read();
        let mut g: f64 = 0.0;
        for s in 0..2 {
            let fr = LegFrames::new(self.model, j.q[s]);
            let k = Self::body_point(&b[FEMUR[s]], fr.knee_offset);
            let t = b[TIBIA[s]].pos;
            g = g.max((k[0] - t[0]).hypot(k[1] - t[1]));
            let a = Self::body_point(&b[TIBIA[s]], self.model.ankle_loc);
            let f = b[FOOT[s]].pos;
            g = g.max((a[0] - f[0]).hypot(a[1] - f[1]));
        }
        g
    }

    /// Positions for drawing: per side, the world points hip, knee, ankle, heel, toe; and the
    /// pelvis, torso and head origins.
    pub fn skeleton(&self) -> Skeleton {
        let m = self.model;
        let (b, j) = self.read();
        let leg = |s: usize| {
            [
                b[FEMUR[s]].pos,
                b[TIBIA[s]].pos,
                b[FOOT[s]].pos,
                Self::body_point(&b[FOOT[s]], [m.heel[0], m.heel[1]]),
                Self::body_point(&b[FOOT[s]], [m.toe[0], m.toe[1]]),
            ]
        };
        let muscles = (0..N_MUSCLES)
            .map(|i| {
                let fr = LegFrames::new(m, j.q[i / 9]);
                muscles::path_points(&m.muscles[i], &fr)
                    .into_iter()
                    .map(|p| Self::body_point(&b[PELVIS], p))
                    .collect()
            })
            .collect();
        Skeleton {
            muscles,
            obstacles: self.obstacles.iter().map(|o| [o.x, o.y, o.r]).collect(),
            pelvis: b[PELVIS].pos,
            torso: Self::body_point(&b[PELVIS], m.torso_origin),
            head: Self::body_point(&b[PELVIS], m.head_origin),
            legs: [leg(0), leg(1)],
            activations: self.activation,
        }
    }
}

/// Stick-figure geometry of the current state (world metres).
#[derive(Debug, Clone)]
pub struct Skeleton {
    /// Each muscle's path points (world), in action order.
    pub muscles: Vec<Vec<[f64; 2]>>,
    /// Obstacles `[x, y, r]`.
    pub obstacles: Vec<[f64; 3]>,
    /// Pelvis origin.
    pub pelvis: [f64; 2],
    /// Torso origin.
    pub torso: [f64; 2],
    /// Head origin.
    pub head: [f64; 2],
    /// Per side (right, left): hip, knee, ankle, heel sphere, toe sphere.
    pub legs: [[[f64; 2]; 5]; 2],
    /// Muscle activations.
    pub activations: [f64; N_MUSCLES],
}

/// The 41 observation names, in order (the 2017 spec's names; entry 36 is the left psoas).
pub fn observation_names() -> Vec<String> {
    let v: serde_json::Value = serde_json::from_str(model::MODEL_JSON).expect("model JSON");
    v["env_spec_2017"]["observation"]
        .as_array()
        .expect("observation spec")
        .iter()
        .map(|o| {
            let n = o["name"].as_str().expect("name");
            if n.starts_with("strength_muscle11") {
                "strength_iliopsoas_l".to_string()
            } else {
                n.to_string()
            }
        })
        .collect()
}

/// The 18 muscle names in action order.
pub fn muscle_names() -> Vec<String> {
    Model::get().muscles.iter().map(|m| m.name.clone()).collect()
}

impl Env for RunEnv {
    fn name(&self) -> &str {
        "runner"
    }
    fn observation_size(&self) -> usize {
        let o = &self.cfg.observation;
        if o.features {
            features::FRAME_SIZE * (1 + o.history)
        } else {
            OBS_SIZE
        }
    }
    fn action_space(&self) -> ActionSpace {
        ActionSpace::Box {
            low: vec![0.0; N_MUSCLES],
            high: vec![1.0; N_MUSCLES],
        }
    }
    fn reset(&mut self, seed: Option<u64>) -> Vec<f32> {
        if let Some(s) = seed {
            self.rng = rng(s, 2);
        }
        self.draw_obstacles();
        let m = self.model;
        // Activations first: the fibres are equilibrated with them in build_world.
        for (a, mus) in self.activation.iter_mut().zip(&m.muscles) {
            *a = mus.default_activation;
        }
        self.build_world(m.default_pelvis, [[0.0; 3]; 2]);
        self.excitation = [0.0; N_MUSCLES];
        self.work = 0.0;
        self.steps = 0;
        self.dead = false;
        self.history.clear();
        let (b, j) = self.read();
        self.start_x = b[PELVIS].pos[0];
        self.last_x = self.start_x;
        self.observe(&b, &j)
    }
    fn step(&mut self, action: &[f32]) -> Result<Step> {
        check_action(action, N_MUSCLES, "runner")?;
        if self.dead {
            anyhow::bail!("runner: step() after the episode ended; call reset()");
        }
        for (e, a) in self.excitation.iter_mut().zip(action) {
            *e = f64::from(a.clamp(0.0, 1.0));
        }
        let start = self.timing.as_ref().map(|_| Instant::now());
        for _ in 0..self.cfg.substeps.max(1) {
            self.substep();
        }
        let step = self.finish_step();
        if let (Some(t), Some(start)) = (self.timing.as_mut(), start) {
            t.steps += 1;
            t.total_s += start.elapsed().as_secs_f64();
        }
        step
    }
    fn observation_names(&self) -> Vec<String> {
        if self.cfg.observation.features {
            features::observation_names(&self.cfg.observation)
        } else {
            observation_names()
        }
    }
    fn action_names(&self) -> Vec<String> {
        muscle_names()
    }
    fn max_episode_steps(&self) -> usize {
        MAX_STEPS
    }
    fn mirror(&self) -> Option<MirrorMap> {
        let o = &self.cfg.observation;
        if !o.features {
            return Some(runner_mirror());
        }
        let frame = features::frame_mirror();
        let n = features::FRAME_SIZE;
        let obs_perm: Vec<usize> = (0..=o.history).flat_map(|h| frame.iter().map(move |&j| h * n + j)).collect();
        Some(MirrorMap {
            obs_sign: vec![1.0; obs_perm.len()],
            obs_perm,
            act_perm: (0..N_MUSCLES).map(|i| (i + 9) % N_MUSCLES).collect(),
        })
    }
}

impl RunEnv {
    /// Reward, termination and observation after the substeps of one control step.
    fn finish_step(&mut self) -> Result<Step> {
        self.steps += 1;
        let (b, j) = self.read();
        self.read_at_step_end = Some(j);
        self.settle_work(&j.qd);
        let mut info = Info::default();
        if !self.state_ok(&b) {
            self.blowups += 1;
            self.dead = true;
            info.blew_up = true;
            info.distance = Some(self.last_x - self.start_x);
            let obs = vec![0.0; self.observation_size()];
            return Ok(Step {
                observation: obs,
                reward: 0.0,
                terminated: false,
                truncated: true,
                info,
            });
        }
        let obs = self.observe(&b, &j);
        let x = b[PELVIS].pos[0];
        let reward = (x - self.last_x) - 1e-7 * self.limit_penalty(&j);
        self.last_x = x;
        let fell = b[PELVIS].pos[1] < FALL_HEIGHT;
        let truncated = !fell && self.steps >= MAX_STEPS;
        self.dead = fell || truncated;
        info.fell = fell;
        let vx = Self::point_vel(&b[PELVIS], b[PELVIS].pos)[0];
        info.shaping = self.cfg.shaping.bonus(CONTROL_DT, vx, [j.q[0][1], j.q[1][1]], fell);
        info.distance = Some(x - self.start_x);
        Ok(Step {
            observation: obs,
            reward,
            terminated: fell,
            truncated,
            info,
        })
    }
}

/// Left/right mirror maps of the runner's observation and action.
pub fn runner_mirror() -> MirrorMap {
    let mut obs_perm: Vec<usize> = (0..OBS_SIZE).collect();
    let mut swap = |a: usize, b: usize| {
        obs_perm[a] = b;
        obs_perm[b] = a;
    };
    for k in 0..3 {
        swap(6 + k, 9 + k); // joint angles
        swap(12 + k, 15 + k); // joint speeds
    }
    swap(28, 30); // toes x
    swap(29, 31); // toes y
    swap(32, 34); // talus x
    swap(33, 35); // talus y
    swap(36, 37); // psoas strengths
    let act_perm = (0..N_MUSCLES).map(|i| (i + 9) % N_MUSCLES).collect();
    MirrorMap {
        obs_perm,
        obs_sign: vec![1.0; OBS_SIZE],
        act_perm,
    }
}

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
