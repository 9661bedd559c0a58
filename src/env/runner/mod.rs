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

mod config;
mod contact;
use contact::CONTACT_PGS_ITERATIONS;
mod coupling;
pub mod divergence;
pub mod features;
pub mod model;
pub mod muscle_path;
pub mod muscles;
mod observation;
mod physics;
pub mod reference;
pub mod spline;
mod tracking;
mod world;

pub use config::{
    ActivationDynamics, BodyVelocities, Conditions, ContactModel, FootRelease, LeftPsoas, LimitEvaluation, MovingPoints, MuscleCoupling,
    MuscleStart, ObstacleContact, ObstacleRadius, RootFrame, RunnerConfig, StartPose, fill_legacy_physics,
};
pub use coupling::limit_torque;
pub use observation::{muscle_names, observation_names, runner_mirror};
pub use tracking::tracking_error;
pub use world::Skeleton;

use super::{ActionSpace, Env, Info, MirrorMap, Step, check_action};
use crate::util::{Rng, rng};
use anyhow::Result;
pub use features::{FrameInput, ObservationConfig, Shaping};
use model::{LimitDef, Model};
pub use muscles::FibreSolver;
use muscles::{
    LegFrames, activation_step, activation_step_continuous, activation_step_floored, equilibrium_fibre_length, fibre_step_newton,
    fibre_step_newton_with_stiffness, fibre_step_regula_falsi, path_length, tension_stiffness,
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

/// An episode's course, as the 2017 env's `env_desc` gives it: the obstacles and the 18 muscle
/// strength factors. [`RunEnv::set_course`] runs a given one instead of drawing it, so an
/// episode here pairs with one of the 2017 env (`musclepat.opensim`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Course {
    /// `[x, y, r]` per obstacle (m), in any order (sorted by x at reset).
    pub obstacles: Vec<[f64; 3]>,
    /// Maximum-isometric-force factors in the 2017 muscle order (the 2017 env weakens muscle
    /// 11, `glut_max_l`, as its "left psoas": give its list as it is to run its physics).
    pub muscles: [f64; N_MUSCLES],
}

impl Course {
    /// Reject a course that cannot be a physical one, naming the field.
    pub fn check(&self) -> anyhow::Result<()> {
        for (i, o) in self.obstacles.iter().enumerate() {
            if o.iter().any(|v| !v.is_finite()) || o[2] <= 0.0 {
                anyhow::bail!("course.obstacles[{i}]: [x, y, r] must be finite with r > 0, got {o:?}");
            }
        }
        for (i, m) in self.muscles.iter().enumerate() {
            if !m.is_finite() || *m <= 0.0 {
                anyhow::bail!("course.muscles[{i}]: a strength factor must be finite and > 0, got {m}");
            }
        }
        Ok(())
    }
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
///
/// Difficulty 2 draws three obstacles and a psoas weakness per episode from its seed; a fall
/// (pelvis below 0.65 m) ends the episode, 1,000 steps truncate it.
///
/// ```
/// use musclepat::env::{Env, RunEnv, RunnerConfig};
///
/// let mut env = RunEnv::new(RunnerConfig { difficulty: 2, ..Default::default() });
/// env.reset(Some(7));
/// let mut steps = 0;
/// loop {
///     let s = env.step(&[0.5; 18])?; // every muscle half excited
///     steps += 1;
///     if s.terminated || s.truncated {
///         assert_eq!(s.terminated, s.info.fell);
///         break;
///     }
/// }
/// assert!(steps <= env.max_episode_steps());
/// # Ok::<(), anyhow::Error>(())
/// ```
pub struct RunEnv {
    cfg: RunnerConfig,
    model: &'static Model,
    world: PhysicsWorld,
    bodies: [RigidBodyHandle; 7],
    joints: [[MultibodyJointHandle; 3]; 2],
    /// Each body's `[vx, vy, angvel]` after the last step, from the multibody
    /// (`body_velocities = "current"`; `None` until a step, and with `lagged`).
    velocities: Option<[[f64; 3]; 7]>,
    /// The multibody link of each body.
    links: [usize; 7],
    /// The root body's rapier frame in the pelvis frame (its centre of mass, or 0).
    root_offset: [f64; 2],
    /// The Hunt-Crossley contact joints, `[side][heel, toe]` (unused with rigid contact).
    contact_joints: [[ImpulseJointHandle; 2]; 2],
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
    /// A course every reset runs instead of drawing one ([`RunEnv::set_course`]).
    course: Option<Course>,
    rng: Rng,
    steps: usize,
    start_x: f64,
    last_x: f64,
    blowups: u64,
    /// Whether each foot's heel released its toe in the last substep, and how often a foot's
    /// release switched on or off between substeps this episode ([`Self::release_switches`]).
    released: [bool; 2],
    release_switches: u64,
    /// Switches that came within 10 ms of the same foot's last one, and each foot's last
    /// switch (in substeps since the reset) ([`Self::release_rebounds`]).
    release_rebounds: u64,
    last_switch: [Option<u64>; 2],
    rebounds_before_step: u64,
    contact_substeps: u64,
    dead: bool,
    timing: Option<Timing>,
    history: features::History,
    /// The joints the end of the last step read, for the next substep's start: the world has
    /// not moved in between, and a read (7 poses with their trig) is ~1.3% of a step.
    read_at_step_end: Option<Joints>,
    /// Whether a fall ends the episode (the default); comparisons with the 2017 rollouts, which
    /// kept stepping, turn it off ([`Self::set_stop_at_falls`]).
    stop_at_falls: bool,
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
            contact_joints: [[ImpulseJointHandle::invalid(); 2]; 2],
            velocities: None,
            links: [0; 7],
            root_offset: [0.0; 2],
            activation: [0.05; N_MUSCLES],
            fibre: [0.1; N_MUSCLES],
            fibre_speed: [0.0; N_MUSCLES],
            work: 0.0,
            pending_work: None,
            excitation: [0.0; N_MUSCLES],
            strength: [1.0; N_MUSCLES],
            obstacles: Vec::new(),
            course: None,
            rng: rng(0, 2),
            steps: 0,
            start_x: 0.0,
            last_x: 0.0,
            blowups: 0,
            released: [false; 2],
            release_switches: 0,
            release_rebounds: 0,
            last_switch: [None; 2],
            rebounds_before_step: 0,
            contact_substeps: 0,
            dead: false,
            timing: None,
            history: features::History::default(),
            read_at_step_end: None,
            stop_at_falls: true,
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
    /// A leg's frames for the muscle paths under this physics' [`MovingPoints`].
    pub(super) fn muscle_frames(&self, q: [f64; 3]) -> LegFrames {
        let fr = LegFrames::new(self.model, q);
        match self.cfg.moving_points {
            MovingPoints::Extrapolated => fr,
            MovingPoints::Clamped => fr.with_points_clamped(),
        }
    }

    /// Run `course` at every following reset instead of drawing one from the seed (which still
    /// seeds the start noise); `None` draws again. The difficulty's draw is skipped whole, so a
    /// course with obstacles runs at difficulty 0 too.
    pub fn set_course(&mut self, course: Option<Course>) -> anyhow::Result<()> {
        if let Some(c) = &course {
            c.check()?;
        }
        self.course = course;
        Ok(())
    }

    /// The course set by [`Self::set_course`], if any.
    pub fn course(&self) -> Option<&Course> {
        self.course.as_ref()
    }

    /// The obstacles' bodies `[x, y, r]` as the physics has them (their radius under
    /// `runner.obstacle_radius`; the observation reports the drawn one).
    pub fn obstacle_bodies(&self) -> Vec<[f64; 3]> {
        self.obstacles
            .iter()
            .map(|o| [o.x, o.y, self.cfg.obstacle_radius.radius(o.r)])
            .collect()
    }

    /// Muscle strength factors (psoas randomisation at difficulty >= 2).
    pub fn strengths(&self) -> &[f64; N_MUSCLES] {
        &self.strength
    }
    /// Current fibre lengths (m), the 2017 muscle order.
    pub fn fibre_lengths(&self) -> &[f64; N_MUSCLES] {
        &self.fibre
    }
    /// Current activations.
    pub fn activations(&self) -> &[f64; N_MUSCLES] {
        &self.activation
    }
    /// Episodes ended by a numerical blow-up since this env was made.
    pub fn blowups(&self) -> u64 {
        self.blowups
    }

    /// How often, this episode, a foot's release (`foot_release = "simbody"`: its heel in the
    /// floor without force, so its toe off too) switched on or off from one substep to the
    /// next. OpenSim's error-controlled integrator resolves each switch in small steps, so a
    /// gait that switches every substep takes it minutes per 10 ms step.
    pub fn release_switches(&self) -> u64 {
        self.release_switches
    }

    /// The switches of [`Self::release_switches`] that came within 10 ms of the same foot's
    /// previous one: the release chattering rather than crossing once.
    pub fn release_rebounds(&self) -> u64 {
        self.release_rebounds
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

    /// With `false`, a fall is still reported (`terminated`, `info.fell`) but the episode goes
    /// on, as the 2017 env's rollouts did when `done` was ignored (post-fall physics means
    /// little: only the feet touch the floor).
    pub fn set_stop_at_falls(&mut self, stop: bool) {
        self.stop_at_falls = stop;
    }

    /// Control steps taken in this episode.
    pub fn steps(&self) -> usize {
        self.steps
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
        let (mut pelvis, mut legs) = (m.default_pelvis, [[0.0; 3]; 2]);
        let noise = self.cfg.reset_noise_scale;
        if noise > 0.0 {
            // Drawn after the obstacles, so that a seed's course is the same with or without it.
            pelvis[0] += self.rng.random_range(-noise..=noise);
            for q in legs.iter_mut().flatten() {
                *q += self.rng.random_range(-noise..=noise);
            }
        }
        self.build_world(pelvis, legs);
        self.excitation = [0.0; N_MUSCLES];
        self.work = 0.0;
        self.steps = 0;
        self.released = [false; 2];
        self.release_switches = 0;
        self.release_rebounds = 0;
        self.last_switch = [None; 2];
        self.rebounds_before_step = 0;
        self.contact_substeps = 0;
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
        self.dead = (fell && self.stop_at_falls) || truncated;
        info.fell = fell;
        let vx = Self::point_vel(&b[PELVIS], b[PELVIS].pos)[0];
        let rebounds = self.release_rebounds - self.rebounds_before_step;
        self.rebounds_before_step = self.release_rebounds;
        info.shaping = self.cfg.shaping.bonus(CONTROL_DT, vx, [j.q[0][1], j.q[1][1]], fell, rebounds);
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
