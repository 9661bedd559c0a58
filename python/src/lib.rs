//! `musclepat._core`: the runner, a batch of runners stepped in Rust with the GIL released, and
//! the pattern library. The Gymnasium classes around them are pure Python (`musclepat/`).

use musclepat::env::runner::{CONTROL_DT, MAX_STEPS, N_MUSCLES};
use musclepat::env::vector::{Autoreset, Lockstep, Outcome};
use musclepat::env::{Env, RunEnv, RunnerConfig};
use musclepat::harvest::{PatternLibrary as Library, Source, View, muscle_names_for};
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;
use std::time::Instant;

// The allocator the CLI and the benches use: the runner allocates every step.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn value_error(e: anyhow::Error) -> PyErr {
    PyValueError::new_err(format!("{e:#}"))
}

/// A runner config from the JSON of a `[runner]` table; unknown or ill-typed fields are errors
/// naming the field.
fn runner_config(config_json: Option<&str>) -> PyResult<RunnerConfig> {
    match config_json {
        None => Ok(RunnerConfig::default()),
        Some(text) => {
            let cfg: RunnerConfig = serde_json::from_str(text).map_err(|e| PyValueError::new_err(format!("runner config: {e}")))?;
            cfg.check().map_err(|e| PyValueError::new_err(format!("runner config: {e}")))?;
            Ok(cfg)
        }
    }
}

/// `(observation, reward, terminated, truncated, info)`.
type EnvStep<'py> = (Bound<'py, PyArray1<f32>>, f64, bool, bool, Bound<'py, PyDict>);

/// The 2017 `RunEnv` re-created on rapier2d: one env.
#[pyclass(module = "musclepat._core")]
struct Runner {
    env: RunEnv,
}

#[pymethods]
impl Runner {
    /// `config_json`: a `[runner]` table as JSON (every field optional).
    #[new]
    #[pyo3(signature = (config_json=None))]
    fn new(config_json: Option<&str>) -> PyResult<Self> {
        Ok(Self {
            env: RunEnv::new(runner_config(config_json)?),
        })
    }

    /// The config in use, as JSON (every field).
    fn config_json(&self) -> PyResult<String> {
        serde_json::to_string(self.env.config()).map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    #[getter]
    fn observation_size(&self) -> usize {
        self.env.observation_size()
    }

    fn observation_names(&self) -> Vec<String> {
        self.env.observation_names()
    }

    fn action_names(&self) -> Vec<String> {
        self.env.action_names()
    }

    /// Start an episode; a seed makes it reproducible (`None` continues the env's stream).
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_vec(py, self.env.reset(seed))
    }

    /// One control step: `(observation, reward, terminated, truncated, info)`.
    fn step<'py>(&mut self, py: Python<'py>, action: PyReadonlyArray1<'py, f32>) -> PyResult<EnvStep<'py>> {
        let s = self.env.step(action.as_slice()?).map_err(value_error)?;
        let o = Outcome::of(&s);
        let info = PyDict::new(py);
        info.set_item("distance", o.distance)?;
        info.set_item("fell", o.fell)?;
        info.set_item("blew_up", o.blew_up)?;
        info.set_item("shaping", o.shaping)?;
        info.set_item("release_rebounds", self.env.release_rebounds())?;
        Ok((PyArray1::from_vec(py, s.observation), o.reward, o.terminated, o.truncated, info))
    }

    /// Run a course (JSON `{"obstacles": [[x, y, r], ...], "muscles": [18 factors]}`, the 2017
    /// env's `env_desc`) at every following reset instead of drawing one; `None` draws again.
    #[pyo3(signature = (course_json=None))]
    fn set_course(&mut self, course_json: Option<&str>) -> PyResult<()> {
        let course = match course_json {
            None => None,
            Some(t) => Some(serde_json::from_str(t).map_err(|e| PyValueError::new_err(format!("course: {e}")))?),
        };
        self.env.set_course(course).map_err(value_error)
    }

    /// The episode's course as JSON (`obstacles` as `[x, y, r]`, the 18 `muscles` factors).
    fn course_json(&self) -> PyResult<String> {
        let course = musclepat::env::runner::Course {
            obstacles: self.env.obstacles().iter().map(|o| [o.x, o.y, o.r]).collect(),
            muscles: *self.env.strengths(),
        };
        serde_json::to_string(&course).map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    /// Control steps since the last reset.
    #[getter]
    fn steps(&self) -> usize {
        self.env.steps()
    }

    /// Physics blow-ups since construction.
    #[getter]
    fn blowups(&self) -> u64 {
        self.env.blowups()
    }

    /// Switches of a foot's heel-releases-toe state between substeps this episode (OpenSim
    /// resolves each in small integrator steps: many mean it stalls).
    #[getter]
    fn release_switches(&self) -> u64 {
        self.env.release_switches()
    }

    /// The switches that came within 10 ms of the same foot's previous one (chatter).
    #[getter]
    fn release_rebounds(&self) -> u64 {
        self.env.release_rebounds()
    }

    /// The stick figure now, as an `(height, width, 3)` uint8 frame.
    #[pyo3(signature = (width=360, height=420))]
    fn render<'py>(&self, py: Python<'py>, width: u32, height: u32) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let title = format!("t = {:.2} s", self.env.steps() as f64 * CONTROL_DT);
        let rgb = musclepat::figures::gait::frame_rgb(&self.env.skeleton(), &title, width, height).map_err(value_error)?;
        PyArray1::from_vec(py, rgb).reshape([height as usize, width as usize, 3])
    }
}

/// The runner's feature observation built from another simulator's state (the 2017 env's, in
/// `musclepat.opensim`): the same normalisation and frame stack as the runner's own, one
/// implementation. `observation_json`: a `[runner.observation]` table as JSON.
#[pyclass(module = "musclepat._core")]
struct FeatureObserver {
    cfg: musclepat::env::runner::ObservationConfig,
    history: musclepat::env::runner::features::History,
}

#[pymethods]
impl FeatureObserver {
    #[new]
    fn new(observation_json: &str) -> PyResult<Self> {
        let cfg = serde_json::from_str(observation_json).map_err(|e| PyValueError::new_err(format!("observation config: {e}")))?;
        Ok(Self {
            cfg,
            history: Default::default(),
        })
    }

    /// Forget the episode's frames (call at each reset, before its first `observe`).
    fn reset(&mut self) {
        self.history.clear();
    }

    /// The stacked observation for one state: `values_json` the raw quantities
    /// (`musclepat::env::runner::FrameInput` as JSON, SI units; `next`/`prev` omitted) and
    /// `obstacles` the course's `[x, y, r]` (the next and last-passed ones are found here).
    fn observe<'py>(&mut self, py: Python<'py>, values_json: &str, obstacles: Vec<[f64; 3]>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        use musclepat::env::runner::{FrameInput, Obstacle, features};
        let mut x: FrameInput = serde_json::from_str(values_json).map_err(|e| PyValueError::new_err(format!("frame values: {e}")))?;
        let obs: Vec<Obstacle> = obstacles.iter().map(|&[x, y, r]| Obstacle { x, y, r }).collect();
        (x.next, x.prev) = features::obstacles_around(&obs, x.pelvis[1], &self.cfg);
        let frame = features::frame(&x);
        Ok(PyArray1::from_vec(py, self.history.observe(&self.cfg, frame)))
    }
}

/// `n` runners stepped together inside Rust with the GIL released, on `threads` threads (the
/// caller's among them). Autoreset as Gymnasium's `NEXT_STEP`.
#[pyclass(module = "musclepat._core")]
struct VecRunner {
    envs: Lockstep<RunEnv>,
}

type VecStep<'py> = (
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyDict>,
);

#[pymethods]
impl VecRunner {
    #[new]
    #[pyo3(signature = (num_envs, config_json=None, threads=None))]
    fn new(num_envs: usize, config_json: Option<&str>, threads: Option<usize>) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(PyValueError::new_err("num_envs: must be at least 1"));
        }
        let cfg = runner_config(config_json)?;
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let envs = (0..num_envs).map(|_| RunEnv::new(cfg.clone())).collect();
        Ok(Self {
            envs: Lockstep::new(envs, threads.unwrap_or(cores), Autoreset::NextStep),
        })
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.envs.len()
    }

    #[getter]
    fn threads(&self) -> usize {
        self.envs.threads()
    }

    #[getter]
    fn observation_size(&self) -> usize {
        self.envs.observation_size()
    }

    /// Reset every env; `seeds[i]` for env `i` (`None` continues its stream).
    fn reset<'py>(&mut self, py: Python<'py>, seeds: Vec<Option<u64>>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let n = self.envs.len();
        if seeds.len() != n {
            return Err(PyValueError::new_err(format!("seeds: {} given for {n} envs", seeds.len())));
        }
        let obs = self.envs.reset(&seeds);
        PyArray1::from_vec(py, obs).reshape([n, self.envs.observation_size()])
    }

    /// Step every env with its row of `actions` (`num_envs x 18`):
    /// `(observations, rewards, terminated, truncated, info)`, info holding arrays.
    fn step<'py>(&mut self, py: Python<'py>, actions: PyReadonlyArray2<'py, f32>) -> PyResult<VecStep<'py>> {
        let n = self.envs.len();
        let shape = actions.shape();
        if shape != [n, N_MUSCLES] {
            return Err(PyValueError::new_err(format!(
                "actions: shape {shape:?}, expected [{n}, {N_MUSCLES}]"
            )));
        }
        let actions: Vec<f32> = actions.as_array().iter().copied().collect();
        let envs = &mut self.envs;
        let (obs, out) = py.detach(|| envs.step(&actions)).map_err(value_error)?;
        let info = PyDict::new(py);
        let field = |f: fn(&Outcome) -> f64| out.iter().map(f).collect::<Vec<f64>>();
        let flag = |f: fn(&Outcome) -> bool| out.iter().map(f).collect::<Vec<bool>>();
        info.set_item("distance", PyArray1::from_vec(py, field(|o| o.distance)))?;
        info.set_item("fell", PyArray1::from_vec(py, flag(|o| o.fell)))?;
        info.set_item("blew_up", PyArray1::from_vec(py, flag(|o| o.blew_up)))?;
        info.set_item("shaping", PyArray1::from_vec(py, field(|o| o.shaping)))?;
        Ok((
            PyArray1::from_vec(py, obs).reshape([n, self.envs.observation_size()])?,
            PyArray1::from_vec(py, field(|o| o.reward)),
            PyArray1::from_vec(py, flag(|o| o.terminated)),
            PyArray1::from_vec(py, flag(|o| o.truncated)),
            info,
        ))
    }
}

/// Steps per second of one runner driven from Rust by the rows of `actions` in turn (resetting
/// as episodes end): the same work as a Python loop over the same rows, for the bench.
#[pyfunction]
#[pyo3(signature = (actions, config_json=None, seed=0))]
fn rust_steps_per_second(py: Python<'_>, actions: PyReadonlyArray2<'_, f32>, config_json: Option<&str>, seed: u64) -> PyResult<f64> {
    let mut env = RunEnv::new(runner_config(config_json)?);
    let shape = actions.shape();
    if shape[1] != N_MUSCLES || shape[0] == 0 {
        return Err(PyValueError::new_err(format!(
            "actions: shape {shape:?}, expected [steps, {N_MUSCLES}]"
        )));
    }
    let actions: Vec<f32> = actions.as_array().iter().copied().collect();
    py.detach(|| {
        env.reset(Some(seed));
        let start = Instant::now();
        for a in actions.chunks(N_MUSCLES) {
            let s = env.step(a)?;
            if s.terminated || s.truncated {
                env.reset(None);
            }
        }
        Ok(actions.len() as f64 / N_MUSCLES as f64 / start.elapsed().as_secs_f64())
    })
    .map_err(value_error)
}

fn view(name: &str) -> PyResult<View> {
    match name {
        "raw" => Ok(View::Raw),
        "folded" => Ok(View::Folded),
        "legs" => Ok(View::Legs),
        other => Err(PyValueError::new_err(format!(
            "view: {other:?}, expected \"raw\", \"folded\" or \"legs\""
        ))),
    }
}

/// Python objects from a serializable value, through the `json` module.
fn to_py<'py>(py: Python<'py>, value: &impl serde::Serialize) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(value).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    py.import("json")?.call_method1("loads", (text,))
}

/// A pattern library: counts of binarized excitation patterns, in the CLI's JSON format.
#[pyclass(module = "musclepat._core")]
#[derive(Clone)]
struct PatternLibrary {
    lib: Library,
}

#[pymethods]
impl PatternLibrary {
    /// An empty library for `muscles` (default: the runner's 18, or `muscle_0..` of `width`).
    #[new]
    #[pyo3(signature = (muscles=None, threshold=0.5, width=None))]
    fn new(muscles: Option<Vec<String>>, threshold: f32, width: Option<usize>) -> PyResult<Self> {
        let muscles = muscles.unwrap_or_else(|| muscle_names_for(width.unwrap_or(N_MUSCLES)));
        Ok(Self {
            lib: Library::new(muscles, threshold).map_err(value_error)?,
        })
    }

    /// Read a library file; errors name the file and the field.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        Ok(Self {
            lib: Library::load(&path).map_err(value_error)?,
        })
    }

    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        Ok(Self {
            lib: Library::from_json(text).map_err(value_error)?,
        })
    }

    /// Write as JSON, atomically.
    fn save(&self, path: PathBuf) -> PyResult<()> {
        self.lib.save(&path).map_err(value_error)
    }

    /// The library file's JSON text (what [`Self::save`] writes).
    fn to_json(&self) -> PyResult<String> {
        self.lib.to_json().map_err(value_error)
    }

    /// Register a source (where the next steps come from); an id already present is an error.
    #[pyo3(signature = (id, kind="python", path=""))]
    fn add_source(&mut self, id: &str, kind: &str, path: &str) -> PyResult<()> {
        self.lib.add_source(Source::new(id, kind, path)).map_err(value_error)
    }

    /// Count each row of `outputs` (`steps x width` excitations) as one step of `source`'s
    /// episode `episode`; returns the patterns as strings.
    #[pyo3(signature = (source, outputs, episode=0))]
    fn record(&mut self, source: &str, outputs: PyReadonlyArray2<'_, f32>, episode: u32) -> PyResult<Vec<String>> {
        let a = outputs.as_array();
        let mut out = Vec::with_capacity(a.nrows());
        for (i, row) in a.rows().into_iter().enumerate() {
            let row: Vec<f32> = row.iter().copied().collect();
            let p = self
                .lib
                .record(source, episode, &row)
                .map_err(|e| value_error(e.context(format!("outputs row {i}"))))?;
            out.push(p.to_string());
        }
        Ok(out)
    }

    /// A new library holding both (counts, sources and saturation add up).
    fn merge(&self, other: &Self) -> PyResult<Self> {
        Ok(Self {
            lib: self.lib.merge(&other.lib).map_err(value_error)?,
        })
    }

    /// Summary statistics (`musclepat patterns stats --json`).
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, &self.lib.stats())
    }

    /// The ranked table of a view (`raw`, `folded`, `legs`): rank, pattern, share, cumulative.
    #[pyo3(signature = (view="raw"))]
    fn ranked<'py>(&self, py: Python<'py>, view: &str) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, &self.lib.ranked(self::view(view)?))
    }

    /// `(pattern, count)` pairs of a view, most frequent first.
    #[pyo3(signature = (view="raw"))]
    fn counts(&self, view: &str) -> PyResult<Vec<(String, u64)>> {
        Ok(self.lib.view_counts(self::view(view)?))
    }

    /// Share of counted steps covered by the `k` most frequent patterns of a view.
    #[pyo3(signature = (k, view="raw"))]
    fn top_share(&self, k: usize, view: &str) -> PyResult<f64> {
        Ok(self.lib.top_share(self::view(view)?, k))
    }

    /// Steps counted for a pattern (a string of `width` 0/1 characters).
    fn count(&self, pattern: &str) -> PyResult<u64> {
        let p = musclepat::harvest::Pattern::parse_width(pattern, self.lib.width()).map_err(value_error)?;
        Ok(self.lib.count(&p))
    }

    /// The `top` most frequent raw patterns (all by default) as `k x width` 0/1 excitations,
    /// the discrete actions of a pattern agent.
    #[pyo3(signature = (top=None))]
    fn excitations<'py>(&self, py: Python<'py>, top: Option<usize>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let ranked = self.lib.view_counts(View::Raw);
        let k = top.unwrap_or(ranked.len()).min(ranked.len());
        let mut flat = Vec::with_capacity(k * self.lib.width());
        for (p, _) in &ranked[..k] {
            flat.extend(p.chars().map(|c| if c == '1' { 1.0f32 } else { 0.0 }));
        }
        PyArray1::from_vec(py, flat).reshape([k, self.lib.width()])
    }

    #[getter]
    fn muscles(&self) -> Vec<String> {
        self.lib.muscles().to_vec()
    }

    #[getter]
    fn width(&self) -> usize {
        self.lib.width()
    }

    #[getter]
    fn threshold(&self) -> f32 {
        self.lib.threshold()
    }

    #[getter]
    fn total_steps(&self) -> u64 {
        self.lib.total_steps()
    }

    /// Source ids.
    #[getter]
    fn sources(&self) -> Vec<String> {
        self.lib.sources().keys().cloned().collect()
    }

    fn __len__(&self) -> usize {
        self.lib.len()
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.lib == other.lib
    }

    fn __repr__(&self) -> String {
        format!(
            "PatternLibrary({} patterns, {} steps, {} muscles, threshold {})",
            self.lib.len(),
            self.lib.total_steps(),
            self.lib.width(),
            self.lib.threshold()
        )
    }
}

/// Any trained agent (DDPG, DQN, DecQN, PPO), opened through the door
/// (`musclepat::agent::open_agent`): its folder, final weights or with `best=True` the
/// validation-kept ones. `act(obs)` is its greedy action, as `musclepat eval` runs it.
#[pyclass(module = "musclepat._core", unsendable)]
struct Agent {
    agent: Box<dyn musclepat::agent::TrainedAgent>,
    observation_size: usize,
    config: serde_json::Value,
}

#[pymethods]
impl Agent {
    #[new]
    #[pyo3(signature = (path, best=false))]
    fn new(path: PathBuf, best: bool) -> PyResult<Self> {
        let agent = musclepat::agent::open_agent(&path, best).map_err(value_error)?;
        let observation_size = agent.env().build().map_err(value_error)?.observation_size();
        let config = musclepat::run::load_saved_config(&path.join("config.toml")).map_err(value_error)?;
        Ok(Self {
            agent,
            observation_size,
            config,
        })
    }

    /// The greedy action for one observation.
    fn act<'py>(&self, py: Python<'py>, obs: PyReadonlyArray1<'py, f32>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let obs = obs.as_slice().map_err(|e| PyValueError::new_err(format!("obs: {e}")))?;
        if obs.len() != self.observation_size {
            return Err(PyValueError::new_err(format!(
                "obs: {} values, the agent takes {}",
                obs.len(),
                self.observation_size
            )));
        }
        Ok(PyArray1::from_vec(py, self.agent.act(obs).map_err(value_error)?))
    }

    /// The learner, as its config names it (`ddpg`, `dqn`, `ppo`).
    #[getter]
    fn learner(&self) -> &'static str {
        self.agent.learner()
    }

    /// The variant within the learner (`decqn` for a decoupled DQN; else the learner).
    #[getter]
    fn variant(&self) -> &'static str {
        self.agent.variant()
    }

    /// Observation values the agent takes.
    #[getter]
    fn observation_size(&self) -> usize {
        self.observation_size
    }

    /// Whether it has a critic `Q(s, a)`.
    #[getter]
    fn has_critic(&self) -> bool {
        self.agent.critic().is_some()
    }

    /// The env it was trained on as JSON: `env`, `runner` (every `[runner]` setting),
    /// `action_repeat` and `seed`; with `conditions` (`"round1"`, `"round2"`) under a 2017
    /// round's conditions.
    #[pyo3(signature = (conditions=None))]
    fn env_json(&self, conditions: Option<&str>) -> PyResult<String> {
        let conditions = match conditions {
            None => None,
            Some(c) => Some(
                serde_json::from_value::<musclepat::env::Conditions>(c.into())
                    .map_err(|_| PyValueError::new_err(format!("conditions: {c:?}, expected 'round1' or 'round2'")))?,
            ),
        };
        let changes = musclepat::run::EvalEnv {
            conditions,
            ..Default::default()
        };
        let on = self.agent.env().changed(&changes).map_err(value_error)?;
        serde_json::to_string(&serde_json::json!({
            "env": on.env, "runner": on.runner, "action_repeat": on.action_repeat, "seed": on.seed,
        }))
        .map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// The agent's saved `config.toml` as JSON (its learner's settings too).
    fn config_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.config).map_err(|e| PyValueError::new_err(e.to_string()))
    }
}

/// Train PPO agents as `musclepat ppo` does: a preset by name (e.g. `ppo-cartpole`) or a TOML
/// config file, `--set`-style overrides, one agent per seed into `out/seed_S`; with
/// `resume`, continue each from its checkpoint. Returns one summary dict per seed.
#[pyfunction]
#[pyo3(signature = (out, preset=None, config=None, seeds=vec![0], sets=vec![], resume=false))]
fn train_ppo<'py>(
    py: Python<'py>,
    out: PathBuf,
    preset: Option<&str>,
    config: Option<PathBuf>,
    seeds: Vec<u64>,
    sets: Vec<String>,
    resume: bool,
) -> PyResult<Vec<Bound<'py, PyAny>>> {
    let cfg = match (preset, config) {
        (Some(_), Some(_)) => return Err(PyValueError::new_err("give a preset or a config, not both")),
        (Some(p), None) => musclepat::presets::ppo(p).map_err(value_error)?,
        (None, Some(c)) => musclepat::ppo::PpoTrainConfig::load(&c).map_err(value_error)?,
        (None, None) => musclepat::ppo::PpoTrainConfig::default(),
    };
    let cfg = cfg.with_overrides(&sets).map_err(value_error)?;
    let results = py
        .detach(|| musclepat::ppo::train_many(&cfg, &seeds, &out, resume, false))
        .map_err(value_error)?;
    results
        .iter()
        .map(|(seed, s)| {
            let d = PyDict::new(py);
            d.set_item("seed", seed)?;
            d.set_item("steps", s.steps)?;
            d.set_item("episodes", s.episodes)?;
            d.set_item("updates", s.updates)?;
            d.set_item("recent_return", s.recent_return)?;
            d.set_item("path", out.join(format!("seed_{seed}")))?;
            Ok(d.into_any())
        })
        .collect()
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Agent>()?;
    m.add_function(wrap_pyfunction!(train_ppo, m)?)?;
    m.add_class::<Runner>()?;
    m.add_class::<FeatureObserver>()?;
    m.add_class::<VecRunner>()?;
    m.add_class::<PatternLibrary>()?;
    m.add_function(wrap_pyfunction!(rust_steps_per_second, m)?)?;
    m.add("N_MUSCLES", N_MUSCLES)?;
    m.add("MAX_STEPS", MAX_STEPS)?;
    m.add("CONTROL_DT", CONTROL_DT)?;
    m.add("EVAL_SEED_BASE", musclepat::run::EVAL_SEED_BASE)?;
    Ok(())
}
