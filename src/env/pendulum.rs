//! `Pendulum-v1`, ported exactly from gymnasium 1.4 (float32 action terms included).

use super::{ActionSpace, Env, Info, Step, check_action};
use crate::util::{Rng, rng};
use anyhow::Result;
use rand::Rng as _;
use std::f64::consts::PI;

/// The classic inverted pendulum swing-up.
pub struct Pendulum {
    state: [f64; 2],
    steps: usize,
    rng: Rng,
}

const G: f64 = 10.0;
const M: f64 = 1.0;
const L: f64 = 1.0;
const DT: f64 = 0.05;
const MAX_SPEED: f64 = 8.0;
const MAX_TORQUE: f32 = 2.0;

fn angle_normalize(x: f64) -> f64 {
    (x + PI).rem_euclid(2.0 * PI) - PI
}

impl Default for Pendulum {
    fn default() -> Self {
        Self::new()
    }
}

impl Pendulum {
    /// A pendulum at rest hanging down (call `reset` before use).
    pub fn new() -> Self {
        Self {
            state: [PI, 0.0],
            steps: 0,
            rng: rng(0, 0),
        }
    }
    /// Start from an exact state `[theta, theta_dot]` (to replay recorded trajectories).
    pub fn reset_to_state(&mut self, state: [f64; 2]) -> Vec<f32> {
        self.state = state;
        self.steps = 0;
        self.obs()
    }
    /// The internal state `[theta, theta_dot]`.
    pub fn state(&self) -> [f64; 2] {
        self.state
    }
    fn obs(&self) -> Vec<f32> {
        let [th, thdot] = self.state;
        vec![th.cos() as f32, th.sin() as f32, thdot as f32]
    }
}

impl Env for Pendulum {
    fn name(&self) -> &str {
        "pendulum"
    }
    fn observation_size(&self) -> usize {
        3
    }
    fn action_space(&self) -> ActionSpace {
        ActionSpace::Box {
            low: vec![-MAX_TORQUE],
            high: vec![MAX_TORQUE],
        }
    }
    fn reset(&mut self, seed: Option<u64>) -> Vec<f32> {
        if let Some(s) = seed {
            self.rng = rng(s, 1);
        }
        let th = self.rng.random_range(-PI..PI);
        let thdot = self.rng.random_range(-1.0..1.0);
        self.reset_to_state([th, thdot])
    }
    fn step(&mut self, action: &[f32]) -> Result<Step> {
        check_action(action, 1, "pendulum")?;
        let [th, thdot] = self.state;
        // numpy: u stays float32 through clip, u**2 and 3.0/(m*l**2)*u (NEP 50 weak scalars).
        let u: f32 = action[0].clamp(-MAX_TORQUE, MAX_TORQUE);
        let cost = angle_normalize(th).powi(2) + 0.1 * thdot * thdot + f64::from(0.001f32 * (u * u));
        let torque_term = f64::from((3.0 / (M * L * L)) as f32 * u);
        let mut newthdot = thdot + (3.0 * G / (2.0 * L) * th.sin() + torque_term) * DT;
        newthdot = newthdot.clamp(-MAX_SPEED, MAX_SPEED);
        let newth = th + newthdot * DT;
        self.state = [newth, newthdot];
        self.steps += 1;
        Ok(Step {
            observation: self.obs(),
            reward: -cost,
            terminated: false,
            truncated: self.steps >= 200,
            info: Info::default(),
        })
    }
    fn observation_names(&self) -> Vec<String> {
        ["cos_theta", "sin_theta", "theta_dot"].map(String::from).to_vec()
    }
    fn action_names(&self) -> Vec<String> {
        vec!["torque".into()]
    }
    fn max_episode_steps(&self) -> usize {
        200
    }
}
