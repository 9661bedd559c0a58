//! Runner settings (`[runner]` in a config) and the physics of saved runs.

pub use super::physics::*;
use super::*;

/// Runner settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunnerConfig {
    /// 0: flat; 1: obstacles; 2: obstacles and psoas strength randomisation (0, 1 or 2;
    /// default 0).
    pub difficulty: u32,
    /// Obstacles at difficulty >= 1: 3 (round 1) or 10 (round 2) (0-100; default 3).
    pub max_obstacles: usize,
    /// Physics substeps per 0.01 s control step (default 1); muscles, limits and the knee
    /// anchor are updated once per substep. [`MuscleCoupling::Implicit`] is sound at 1,
    /// [`MuscleCoupling::Held`] needs 2 (a tension held for 10 ms flings the light foot)
    /// (1-64; default 1).
    pub substeps: usize,
    /// Rapier solver iterations per substep (rapier 0.36 runs them as internal substeps of
    /// the multibody and contact solve) (1-1000; default 1).
    pub solver_iterations: usize,
    /// Rapier's separate position-correction passes per iteration (default 0, rapier's is 1):
    /// with 0 the correction rides in the velocity solve, which keeps the contacts from
    /// jittering (docs/runner.md) (0-1000; default 0).
    pub stabilization_iterations: usize,
    /// How each fibre's implicit-Euler step is solved: `newton` (default) or `regula_falsi`
    /// (the same root, slower; see [`FibreSolver`]).
    pub fibre_solver: FibreSolver,
    /// A fibre that moves more than 2% of its optimal length in a substep (a transient: the
    /// 2017 start, a jump in excitation) is stepped again in one sub-step per 2% of that move,
    /// at most this many, with the activation's own course, and the substep holds their mean
    /// tension: one implicit step over a tension spike transfers too little impulse. Needs
    /// `fibre_solver = "newton"` and `activation = "continuous"` or `"floored"`; 1 turns it
    /// off (1-64; default 16, 4 in runs saved on 2026-12-24: against OpenSim on agents'
    /// excitations 16 brings the median joint error over 0.3 s from 0.037 to 0.029 rad at ~8% of
    /// the speed, docs/opensim.md).
    pub fibre_substeps: usize,
    /// How muscle tension meets the skeleton: `implicit` (default, sound at one substep) or
    /// `held` (needs two; see [`MuscleCoupling`]).
    pub muscle_coupling: MuscleCoupling,
    /// How the feet meet the floor: `hunt_crossley` (OpenSim's compliant contact, from the
    /// 2017 pose with its preload) or `rigid` (rapier's contact, the model lifted so that its
    /// lowest sphere rests on the floor; see [`ContactModel`]).
    pub contact: ContactModel,
    /// How activation follows excitation within a substep: `floored` (OpenSim 4.6's Thelen
    /// dynamics, the default), `continuous` (the same with the excitation clamped to the
    /// floor) or `step_start` (see [`ActivationDynamics`]).
    pub activation: ActivationDynamics,
    /// Where the joint limits are evaluated: `substep_end` (at the angle the joint's speed
    /// carries it to) or `substep_start` (see [`LimitEvaluation`]).
    pub limits: LimitEvaluation,
    /// The muscles at reset: `osim2017` (every fibre 0.1 m, activation 0.05, as the 2017 env)
    /// or `equilibrium` (see [`MuscleStart`]).
    pub muscle_start: MuscleStart,
    /// The skeleton at reset: `exact` (the pose as given, pelvis tilt included) or
    /// `tilt_lost` (see [`StartPose`]).
    pub start_pose: StartPose,
    /// The bodies' velocities read after a step: `current` (from the multibody's own) or
    /// `lagged` (see [`BodyVelocities`]).
    pub body_velocities: BodyVelocities,
    /// Where the skeleton's root body (pelvis, torso and head) has its rapier frame:
    /// `centre_of_mass` or `origin` (see [`RootFrame`]).
    pub root_frame: RootFrame,
    /// Where the quadriceps' moving path points (the patella) are read past the knee's range
    /// (+0.1745 rad, hyperextension): `clamped` (at the range's end, as OpenSim 4.6; the
    /// default) or `extrapolated` (see [`MovingPoints`]).
    pub moving_points: MovingPoints,
    /// Which muscle difficulty 2's "left psoas" strength weakens (and entry 36 of the 2017
    /// observation reports): `iliopsoas_l` (the default) or `glut_max_l`, as osim-rl v1.5
    /// does (see [`LeftPsoas`]).
    pub left_psoas: LeftPsoas,
    /// The obstacles' bodies' radius: `drawn` (the radius the observation reports; the
    /// default) or `osim2017` (every obstacle a 0.1 m sphere whatever radius is reported, as
    /// osim-rl v1.5 runs them; see [`ObstacleRadius`]).
    pub obstacle_radius: ObstacleRadius,
    /// Whether the feet meet the obstacles: `felt` (the default) or `legacy`, as every run
    /// saved before 2026-12-25 was built, where under `contact = "hunt_crossley"` the feet pass
    /// through them (see [`ObstacleContact`]).
    pub obstacle_contact: ObstacleContact,
    /// How a foot's two Hunt-Crossley spheres share its contact force: `simbody` (a heel in
    /// the floor rising faster than 0.44 m/s takes the toe's force with it, as OpenSim 4.6;
    /// the default) or `per_sphere` (see [`FootRelease`]).
    pub foot_release: FootRelease,
    /// What the agent observes: the 2017 observation (default) or normalised features.
    pub observation: ObservationConfig,
    /// Optional reward shaping, reported in `info.shaping` apart from the 2017 reward.
    pub shaping: Shaping,
    /// Start-state noise: each reset adds `U(-x, x)` radians to the pelvis tilt and to each of
    /// the six joint angles, drawn from the episode's seed (Gymnasium's MuJoCo
    /// `reset_noise_scale`, whose Walker2d default is 0.005). Default 0: the 2017 start, the
    /// same every episode, so that difficulty 0 is deterministic.
    pub reset_noise_scale: f64,
    /// Domain randomisation of the muscles: each episode multiplies every muscle's strength
    /// (its isometric force, after difficulty 2's psoas weakness) by its own factor drawn
    /// from `U(1 - x, 1 + x)`, unobserved, so that a policy learns a gait that does not hang
    /// on one simulator's exact forces (the psoas factors the observation reports include
    /// theirs). 0 (the default) draws nothing; a given course
    /// (`set_course`) and `--conditions` run the nominal strengths (0-0.9).
    #[serde(skip_serializing_if = "is_zero")]
    pub strength_spread: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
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
            fibre_substeps: 16,
            muscle_coupling: MuscleCoupling::Implicit,
            contact: ContactModel::HuntCrossley,
            activation: ActivationDynamics::Floored,
            limits: LimitEvaluation::SubstepEnd,
            muscle_start: MuscleStart::Osim2017,
            start_pose: StartPose::Exact,
            body_velocities: BodyVelocities::Current,
            root_frame: RootFrame::CentreOfMass,
            moving_points: MovingPoints::Clamped,
            left_psoas: LeftPsoas::IliopsoasL,
            obstacle_radius: ObstacleRadius::Drawn,
            obstacle_contact: ObstacleContact::Felt,
            foot_release: FootRelease::Simbody,
            observation: ObservationConfig::default(),
            shaping: Shaping::default(),
            reset_noise_scale: 0.0,
            strength_spread: 0.0,
        }
    }
}

/// The conditions a 2017 round was graded on, by name (`--conditions round2`): difficulty 2
/// (obstacles and a psoas weakness per episode) with round 1's 3 obstacles or round 2's 10,
/// laid out as osim-rl v1.5 does (the first three in x 1-5 m, each further one 2-4 m past the
/// last), and the two quirks of that code that the rounds ran with: the "left psoas" weakness
/// on `glut_max_l` ([`LeftPsoas::GlutMaxL`]) and every obstacle a 0.1 m body
/// ([`ObstacleRadius::Osim2017`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Conditions {
    /// Difficulty 2, 3 obstacles (the 2017 first round).
    Round1,
    /// Difficulty 2, 10 obstacles (the 2017 final).
    Round2,
}

impl Conditions {
    /// The runner settings of these conditions on `runner` (the other fields kept).
    pub fn apply(self, runner: &RunnerConfig) -> RunnerConfig {
        RunnerConfig {
            difficulty: 2,
            max_obstacles: match self {
                Self::Round1 => 3,
                Self::Round2 => 10,
            },
            left_psoas: LeftPsoas::GlutMaxL,
            obstacle_radius: ObstacleRadius::Osim2017,
            strength_spread: 0.0,
            ..runner.clone()
        }
    }

    /// Whether `runner` runs these conditions' course (difficulty and obstacles; the quirks
    /// aside, so a run trained on the course before they were part of it is still named so).
    pub fn holds(self, runner: &RunnerConfig) -> bool {
        let r = self.apply(runner);
        (r.difficulty, r.max_obstacles) == (runner.difficulty, runner.max_obstacles)
    }

    /// The name `--conditions` takes.
    pub fn name(self) -> &'static str {
        match self {
            Self::Round1 => "round1",
            Self::Round2 => "round2",
        }
    }
}

impl RunnerConfig {
    /// Reject settings the runner cannot honour, naming the field.
    pub fn check(&self) -> anyhow::Result<()> {
        use crate::util::ensure_setting;
        let x = self.reset_noise_scale;
        if !(x.is_finite() && x >= 0.0) {
            anyhow::bail!("runner.reset_noise_scale must be a finite number >= 0, got {x}");
        }
        ensure_setting("runner.difficulty", self.difficulty, "0, 1 or 2", self.difficulty <= 2)?;
        let x = self.strength_spread;
        ensure_setting("runner.strength_spread", x, "from 0 to 0.9", (0.0..=0.9).contains(&x))?;
        ensure_setting("runner.max_obstacles", self.max_obstacles, "at most 100", self.max_obstacles <= 100)?;
        ensure_setting("runner.substeps", self.substeps, "from 1 to 64", (1..=64).contains(&self.substeps))?;
        ensure_setting(
            "runner.solver_iterations",
            self.solver_iterations,
            "from 1 to 1000",
            (1..=1000).contains(&self.solver_iterations),
        )?;
        ensure_setting(
            "runner.stabilization_iterations",
            self.stabilization_iterations,
            "at most 1000",
            self.stabilization_iterations <= 1000,
        )?;
        ensure_setting(
            "runner.fibre_substeps",
            self.fibre_substeps,
            "from 1 to 64",
            (1..=64).contains(&self.fibre_substeps),
        )?;
        ensure_setting(
            "runner.fibre_substeps",
            self.fibre_substeps,
            "1 unless fibre_solver = \"newton\" and activation = \"continuous\" or \"floored\"",
            self.fibre_substeps == 1 || (self.fibre_solver == FibreSolver::Newton && self.activation != ActivationDynamics::StepStart),
        )?;
        ensure_setting(
            "runner.limits",
            "substep_end",
            "substep_start with muscle_coupling = \"held\" (its limits are joint motors set at the substep's start: add --set runner.limits=substep_start)",
            !(self.limits == LimitEvaluation::SubstepEnd && self.muscle_coupling == MuscleCoupling::Held),
        )?;
        let o = &self.observation;
        ensure_setting("runner.observation.history", o.history, "at most 64", o.history <= 64)?;
        ensure_setting(
            "runner.observation.history_lag",
            o.history_lag,
            "at most 1000",
            o.history_lag <= 1000,
        )?;
        ensure_setting(
            "runner.observation.obstacle_radius_ceil",
            o.obstacle_radius_ceil,
            "a finite number of metres >= 0",
            o.obstacle_radius_ceil.is_finite() && o.obstacle_radius_ceil >= 0.0,
        )?;
        self.shaping.check()
    }

    /// Refuse to go on from an agent trained on other physics (its saved config, `file`): a
    /// gait is chaotic, so it does not carry over to another integrator. The error names the
    /// settings that differ and the `--set` switches that select the agent's values.
    pub fn check_same_physics(&self, trained: &RunnerConfig, file: &std::path::Path) -> anyhow::Result<()> {
        // The settings that differ, by name: the agent's values, then this run's.
        let differ: Vec<(&str, String, String)> = self
            .physics()
            .into_iter()
            .zip(trained.physics())
            .filter(|((_, mine), (_, theirs))| mine != theirs)
            .map(|((k, mine), (_, theirs))| (k, theirs, mine))
            .collect();
        if differ.is_empty() {
            return Ok(());
        }
        let list = |f: &dyn Fn(&(&str, String, String)) -> String| differ.iter().map(f).collect::<Vec<_>>().join(", ");
        let sets = differ
            .iter()
            .map(|(k, v, _)| format!("--set runner.{k}={v}"))
            .collect::<Vec<_>>()
            .join(" ");
        anyhow::bail!(
            "{}: the agent ran on {}, this run on {}; a gait does not carry over to other physics (`{sets}` runs on the agent's)",
            file.display(),
            list(&|(k, v, _)| format!("runner.{k} = {v}")),
            list(&|(k, _, v)| format!("runner.{k} = {v}"))
        )
    }

    /// The settings that make the physics, by their config names and values.
    pub fn physics(&self) -> Vec<(&'static str, String)> {
        // The names the config files and `--set` use (serde's snake_case).
        let name = |v: serde_json::Value| v.as_str().map(str::to_owned).unwrap_or_else(|| v.to_string());
        vec![
            ("substeps", self.substeps.to_string()),
            ("fibre_solver", name(serde_json::json!(self.fibre_solver))),
            ("fibre_substeps", self.fibre_substeps.to_string()),
            ("muscle_coupling", name(serde_json::json!(self.muscle_coupling))),
            ("contact", name(serde_json::json!(self.contact))),
            ("activation", name(serde_json::json!(self.activation))),
            ("limits", name(serde_json::json!(self.limits))),
            ("muscle_start", name(serde_json::json!(self.muscle_start))),
            ("start_pose", name(serde_json::json!(self.start_pose))),
            ("body_velocities", name(serde_json::json!(self.body_velocities))),
            ("root_frame", name(serde_json::json!(self.root_frame))),
            ("moving_points", name(serde_json::json!(self.moving_points))),
            ("obstacle_contact", name(serde_json::json!(self.obstacle_contact))),
            ("foot_release", name(serde_json::json!(self.foot_release))),
        ]
    }

    /// The physics every agent trained before the implicit coupling became the default ran
    /// on: two substeps of held tension, fibres by regula falsi (other fields default).
    pub fn held_physics() -> Self {
        Self {
            substeps: 2,
            fibre_solver: FibreSolver::RegulaFalsi,
            muscle_coupling: MuscleCoupling::Held,
            ..Self::rigid_physics()
        }
    }

    /// The physics of every agent trained before the 2017 dynamics (issue 53): rigid contact,
    /// activation time constants held over a substep, limits at the substep's start, fibres
    /// equilibrated at reset, the start's tilt lost, velocities read a step late (other fields
    /// default).
    pub fn rigid_physics() -> Self {
        Self {
            contact: ContactModel::Rigid,
            activation: ActivationDynamics::StepStart,
            limits: LimitEvaluation::SubstepStart,
            muscle_start: MuscleStart::Equilibrium,
            start_pose: StartPose::TiltLost,
            body_velocities: BodyVelocities::Lagged,
            root_frame: RootFrame::Origin,
            fibre_substeps: 1,
            moving_points: MovingPoints::Extrapolated,
            obstacle_contact: ObstacleContact::Legacy,
            foot_release: FootRelease::PerSphere,
            ..Self::default()
        }
    }

    /// This config on the default physics of 2026-12-24 (`fibre_substeps = 4`, `continuous`
    /// activation, `extrapolated` patella, `legacy` obstacles), every agent shipped until
    /// 2026-12-25 trained on it; the rest (difficulty, observation, shaping, ...) kept.
    pub fn on_physics_of_2026_12_24(self) -> Self {
        Self {
            fibre_substeps: 4,
            activation: ActivationDynamics::Continuous,
            moving_points: MovingPoints::Extrapolated,
            obstacle_contact: ObstacleContact::Legacy,
            foot_release: FootRelease::PerSphere,
            ..self
        }
    }
}

/// Fill the physics settings a saved `[runner]` table predates with what that run ran on: a
/// run saved before `fibre_solver` existed used the regula falsi, one saved before
/// `muscle_coupling` existed held tension (and a missing `substeps` means those versions' 2),
/// one saved before `contact`, `activation`, `limits`, `muscle_start`, `start_pose`,
/// `body_velocities` and `root_frame` existed the rigid
/// physics ([`RunnerConfig::rigid_physics`]), and one saved before `moving_points` existed
/// extrapolated the patella (every agent shipped before 2026-12-25), and one saved before
/// `foot_release` existed let each foot sphere push on its own.
/// Saved configs carry every field, so only old ones lack any; hand-written configs and
/// presets do not pass through this and get the defaults.
pub fn fill_legacy_physics(runner: &mut toml::Table) {
    for (key, legacy) in [
        ("fibre_solver", "regula_falsi"),
        ("muscle_coupling", "held"),
        ("contact", "rigid"),
        ("activation", "step_start"),
        ("limits", "substep_start"),
        ("muscle_start", "equilibrium"),
        ("start_pose", "tilt_lost"),
        ("body_velocities", "lagged"),
        ("root_frame", "origin"),
        ("moving_points", "extrapolated"),
        ("obstacle_contact", "legacy"),
        ("foot_release", "per_sphere"),
    ] {
        runner.entry(key).or_insert_with(|| toml::Value::String(legacy.into()));
    }
    runner.entry("substeps").or_insert(toml::Value::Integer(2));
    runner.entry("fibre_substeps").or_insert(toml::Value::Integer(1));
}
