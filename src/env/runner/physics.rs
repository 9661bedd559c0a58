//! The runner's physics settings, one enum per `[runner]` key: what each choice does, and
//! which runs ran on it.

use serde::{Deserialize, Serialize};

/// How muscle tension and the joint limits act on rapier's skeleton within a substep
/// (`[runner] muscle_coupling`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MuscleCoupling {
    /// Each muscle's tension is held over the substep and applied as joint torques; the limits
    /// are rapier joint motors (implicit spring-dampers solved with the contacts). Explicit in
    /// the joint angles, so it needs 2 substeps (with 1 the foot is flung). The
    /// physics of every run saved before [`Self::Implicit`] became the default, and of the
    /// `paper` preset before 2026-12-18 ([`RunnerConfig::held_physics`]).
    Held,
    /// Linearly implicit midpoint coupling, the default. Each muscle's tension is taken at the
    /// mid-step path length the current joint speeds predict and applied as joint torques;
    /// the error of that prediction is corrected implicitly through rapier's multibody joint
    /// springs (backward Euler, `dt^2 k` on the mass matrix's diagonal), with half the joints'
    /// muscle stiffness `K_c = sum_i k_i r_ic^2` (`k_i` from [`muscles::tension_stiffness`]:
    /// the tendon in series with the implicitly stepped fibre). That makes the stiff
    /// tendon-on-foot mode, which flings the foot when the tension is held for 10 ms,
    /// implicitly damped. The limits become such springs and dampers too, so they cost no
    /// solver constraint; the cross-joint terms of the two-joint muscles stay explicit. One
    /// substep of it is cheaper than two of held tension and closer to a much finer
    /// simulation (`benches/runner.rs`, docs/runner.md). A different integrator, so gaits
    /// learned on `held` do not carry over bit for bit.
    #[default]
    Implicit,
}

/// How the feet meet the floor (`[runner] contact`). Obstacles are rigid in either mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ContactModel {
    /// Rapier's rigid contact with Coulomb friction (true stiction) between the four foot
    /// spheres and the floor; the model starts lifted until its lowest sphere rests on the
    /// floor. The physics of every run saved before the Hunt-Crossley contact existed.
    Rigid,
    /// OpenSim's `HuntCrossleyForce` between each foot sphere and the floor, from the model
    /// file's parameters: a Hertz normal force `(4/3) sqrt(R) E d^1.5` with Hunt-Crossley
    /// dissipation `(1 + 1.5 c v)`, acting at the overlap's midpoint, and Hollars' friction,
    /// which grows linearly with slip below the transition velocity (so feet creep). Each
    /// sphere's force is an implicit spring-damper in rapier's solver (see `contact.rs`),
    /// stable at the 10 ms step; the 2017 start's spheres sink 2.8-3.9 cm, its preload. The
    /// default.
    #[default]
    HuntCrossley,
}

/// How activation follows excitation within a substep (`[runner] activation`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActivationDynamics {
    /// The time constant frozen at the substep's starting activation, the excitation not
    /// clamped below, and the fibre stepped with the end-of-step activation. The physics of
    /// every run saved before [`Self::Continuous`] existed.
    StepStart,
    /// Thelen's dynamics with the excitation clamped to `[0.01, 1]`, the time constant
    /// following the activation within the substep (integrated exactly), and the fibre
    /// stepped with the substep's mean activation. The default of every run saved from
    /// 2026-12-24 until [`Self::Floored`] became the default (2026-12-25).
    Continuous,
    /// OpenSim 4.6's `Thelen2003Muscle` as measured against it: [`Self::Continuous`] with the
    /// excitation clamped to `[0, 1]` only, so a muscle switched off relaxes towards 0 and
    /// its state goes on below the floor; the muscle uses the activation floored at 0.01
    /// ([`muscles::activation_step_floored`]). The default.
    #[default]
    Floored,
}

/// Where the moving path points of rect_fem and vasti (their patella, splines of the knee
/// angle) are read when the knee is past its coordinate range (`[runner] moving_points`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MovingPoints {
    /// The splines extrapolated with the knee angle: past +0.1745 rad rect_fem and vasti
    /// lengthen ~4 mm by 0.3 rad more than in OpenSim, several times their tendons' force.
    /// The physics of every run saved before [`Self::Clamped`] existed.
    Extrapolated,
    /// As OpenSim 4.6's `MovingPathPoint`: each point located at the knee angle clamped to
    /// its range `[-2.0944, 0.1745]`, its generalized force from the splines' slope at the
    /// knee angle itself (measured: docs/opensim.md). The default.
    #[default]
    Clamped,
}

/// Whether the feet meet the obstacles (`[runner] obstacle_contact`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObstacleContact {
    /// The obstacles on a fixed body of their own: the feet's spheres meet them under every
    /// contact model. The default.
    #[default]
    Felt,
    /// The obstacles on the floor's body, as every run saved before 2026-12-25 was built:
    /// under `contact = "hunt_crossley"` the feet's contact joints join that body to the feet
    /// with contacts between them disabled, so the feet pass through every obstacle (found
    /// 2026-12-25: a sprinter runs 36.7 m through a course and 36.2 m with none); under rigid
    /// contact they are felt.
    Legacy,
}

/// How a foot's heel and toe spheres share its Hunt-Crossley force (`[runner] foot_release`;
/// `contact = "hunt_crossley"` only).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FootRelease {
    /// Each sphere on its own: one whose force `fH (1 + 1.5 c v)` is not positive (in the
    /// floor but rising faster than `1 / (1.5 c)`) pushes nothing, the other as usual. The
    /// physics of every run saved before [`Self::Simbody`] existed.
    PerSphere,
    /// As Simbody's `HuntCrossleyForce` runs in OpenSim 4.6 (and in the 2017 env): its pass
    /// over a foot's contacts, heel then toe, ends at the first whose force is not positive
    /// (`return` where `continue` was meant, since 2013), so a heel in the floor rising faster
    /// than 0.44 m/s releases the toe as well, however deep it is (measured:
    /// docs/opensim.md, "The heel releases the toe"). The default.
    #[default]
    Simbody,
}

/// The muscle that difficulty 2's left psoas strength factor weakens (`[runner] left_psoas`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LeftPsoas {
    /// `iliopsoas_l` (muscle 12), as the 2017 rules describe. The default.
    #[default]
    IliopsoasL,
    /// `glut_max_l` (muscle 11), as osim-rl v1.5's code does (it indexes the muscle set by
    /// the right leg's psoas index minus one): the 2017 final's physics. The observation's
    /// "left psoas" strength is then muscle 11's, as that code read it.
    GlutMaxL,
}

impl LeftPsoas {
    /// The index of the muscle weakened.
    pub fn muscle(self) -> usize {
        match self {
            Self::IliopsoasL => 12,
            Self::GlutMaxL => 11,
        }
    }
}

/// The bodies the obstacles are (`[runner] obstacle_bodies`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObstacleRadius {
    /// Spheres of the radius drawn, the one the observation reports. The default.
    #[default]
    Drawn,
    /// Every obstacle a sphere of radius 0.1 m at the drawn centre, whatever radius the
    /// observation reports: osim-rl v1.5 sets radius and stiffness after OpenSim's
    /// `initSystem`, which does not propagate them (found porting it; the 2017 final ran so).
    Osim2017,
}

impl ObstacleRadius {
    /// The radius of the body of an obstacle drawn with radius `r`.
    pub fn radius(self, r: f64) -> f64 {
        match self {
            Self::Drawn => r,
            Self::Osim2017 => 0.1,
        }
    }
}

/// Where the joint limits (OpenSim's `CoordinateLimitForce`) are evaluated within a substep
/// (`[runner] limits`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LimitEvaluation {
    /// Stiffness weight and target taken at the substep's starting angle: a joint that enters
    /// a limit fast overshoots for one substep. Every run saved before [`Self::SubstepEnd`].
    SubstepStart,
    /// The limit torque linearised at the angle the joint's speed predicts for the substep's
    /// end (its value and slope there, the quintic ramp included), solved implicitly. Needs
    /// `muscle_coupling = "implicit"`. The default.
    #[default]
    SubstepEnd,
}

/// The muscles' state at reset (`[runner] muscle_start`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MuscleStart {
    /// Fibres in static equilibrium with the default activations. Every run saved before
    /// [`Self::Osim2017`] existed.
    Equilibrium,
    /// As the 2017 env started them: every fibre 0.1 m long and every activation 0.05, not
    /// in equilibrium (the first steps carry their transient). The default.
    #[default]
    Osim2017,
}

/// The skeleton's pose at reset (`[runner] start_pose`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StartPose {
    /// The start pose's pelvis tilt (-0.05 rad in the 2017 start, plus any reset noise) is
    /// lost at the first step: rapier 0.36's 2-D free root resets its angle from a coordinate
    /// the build left at 0, so the whole skeleton turns upright by the tilt within 10 ms. The
    /// physics of every run saved before [`Self::Exact`] existed.
    TiltLost,
    /// The pose as given: the root's angle coordinate is set to the tilt at the build. The
    /// default.
    #[default]
    Exact,
}

/// Which velocities the runner reads off its bodies after a step (`[runner] body_velocities`):
/// what the observation reports and what the next substep's muscles and limits predict with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BodyVelocities {
    /// The rigid bodies' velocities as rapier 0.36 leaves them: it writes a multibody's link
    /// velocities before its last substep's solve, so they are the step's starting ones, 10 ms
    /// old. The physics of every run saved before [`Self::Current`] existed.
    Lagged,
    /// Each body's velocity from the multibody's generalized velocities after the step (its
    /// body Jacobian times them): the velocities the positions were just integrated with. The
    /// default.
    #[default]
    Current,
}

/// Where the root body's rapier frame sits (`[runner] root_frame`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RootFrame {
    /// At the pelvis origin, 0.3 m below the merged body's centre of mass. Rapier 0.36 gives a
    /// multibody root the velocity of its frame origin where every other part of its solver
    /// takes a body's velocity at its centre of mass, so the legs' constraints (contacts,
    /// friction) leak by `omega x offset`: standing feet slide back ~10 cm in a second. The
    /// physics of every run saved before [`Self::CentreOfMass`] existed.
    Origin,
    /// At the root's centre of mass (the pelvis origin's pose is derived from it), where the
    /// two coincide. The default.
    #[default]
    CentreOfMass,
}
