//! Runner settings (`[runner]` in a config) and the physics of saved runs.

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
    /// How muscle tension meets the skeleton: `implicit` (default, sound at one substep) or
    /// `held` (needs two; see [`MuscleCoupling`]).
    pub muscle_coupling: MuscleCoupling,
    /// What the agent observes: the 2017 observation (default) or normalised features.
    pub observation: ObservationConfig,
    /// Optional reward shaping, reported in `info.shaping` apart from the 2017 reward.
    pub shaping: Shaping,
    /// Start-state noise: each reset adds `U(-x, x)` radians to the pelvis tilt and to each of
    /// the six joint angles, drawn from the episode's seed (Gymnasium's MuJoCo
    /// `reset_noise_scale`, whose Walker2d default is 0.005). Default 0: the 2017 start, the
    /// same every episode, so that difficulty 0 is deterministic.
    pub reset_noise_scale: f64,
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
            reset_noise_scale: 0.0,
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

impl RunnerConfig {
    /// Reject settings the runner cannot honour, naming the field.
    pub fn check(&self) -> anyhow::Result<()> {
        use crate::util::ensure_setting;
        let x = self.reset_noise_scale;
        if !(x.is_finite() && x >= 0.0) {
            anyhow::bail!("runner.reset_noise_scale must be a finite number >= 0, got {x}");
        }
        ensure_setting("runner.difficulty", self.difficulty, "0, 1 or 2", self.difficulty <= 2)?;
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
        let o = &self.observation;
        ensure_setting("runner.observation.history", o.history, "at most 64", o.history <= 64)?;
        ensure_setting(
            "runner.observation.history_lag",
            o.history_lag,
            "at most 1000",
            o.history_lag <= 1000,
        )?;
        self.shaping.check()
    }

    /// Refuse to go on from an agent trained on other physics (its saved config, `file`): a
    /// gait is chaotic, so it does not carry over to another integrator. The error gives the
    /// `--set` switches that select the agent's physics.
    pub fn check_same_physics(&self, trained: &RunnerConfig, file: &std::path::Path) -> anyhow::Result<()> {
        let physics = |r: &Self| (r.substeps, r.fibre_solver, r.muscle_coupling);
        if physics(self) == physics(trained) {
            return Ok(());
        }
        // The names the config files and `--set` use (serde's snake_case).
        let name = |v: serde_json::Value| v.as_str().map(str::to_owned).unwrap_or_default();
        let names = |r: &Self| {
            (
                r.substeps,
                name(serde_json::json!(r.fibre_solver)),
                name(serde_json::json!(r.muscle_coupling)),
            )
        };
        let ((ts, tf, tc), (s, f, c)) = (names(trained), names(self));
        anyhow::bail!(
            "{}: the agent ran on runner.substeps = {ts}, fibre_solver = {tf}, muscle_coupling = {tc}, \
             this run on {s}, {f}, {c}; a gait does not carry over to other physics \
             (`--set runner.substeps={ts} --set runner.fibre_solver={tf} --set runner.muscle_coupling={tc}` runs on the agent's)",
            file.display()
        )
    }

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
