//! `CartPole-v1`, ported exactly from gymnasium 1.4 (Euler integrator).

use super::{ActionSpace, Env, Info, Step};
use crate::util::{Rng, rng};
use anyhow::{Result, bail};
use rand::Rng as _;

const GRAVITY: f64 = 9.8;
const MASSCART: f64 = 1.0;
const MASSPOLE: f64 = 0.1;
const TOTAL_MASS: f64 = MASSCART + MASSPOLE;
const LENGTH: f64 = 0.5;
const POLEMASS_LENGTH: f64 = MASSPOLE * LENGTH;
const FORCE_MAG: f64 = 10.0;
const TAU: f64 = 0.02;
const THETA_THRESHOLD: f64 = 12.0 * 2.0 * std::f64::consts::PI / 360.0;
const X_THRESHOLD: f64 = 2.4;

/// Balance a pole on a cart; two discrete actions (push left, push right).
pub struct CartPole {
    state: [f64; 4],
    steps: usize,
    done: bool,
    rng: Rng,
}

impl Default for CartPole {
    fn default() -> Self {
        Self::new()
    }
}

impl CartPole {
    /// A cart-pole (call `reset` before use).
    pub fn new() -> Self {
        Self {
            state: [0.0; 4],
            steps: 0,
            done: false,
            rng: rng(0, 0),
        }
    }
    /// Start from an exact state `[x, x_dot, theta, theta_dot]`.
    pub fn reset_to_state(&mut self, state: [f64; 4]) -> Vec<f32> {
        self.state = state;
        self.steps = 0;
        self.done = false;
        self.obs()
    }
    fn obs(&self) -> Vec<f32> {
        self.state.iter().map(|&v| v as f32).collect()
    }
}

impl Env for CartPole {
    fn name(&self) -> &str {
        "cartpole"
    }
    fn observation_size(&self) -> usize {
        4
    }
    fn action_space(&self) -> ActionSpace {
        ActionSpace::Discrete(2)
    }
    fn reset(&mut self, seed: Option<u64>) -> Vec<f32> {
        if let Some(s) = seed {
            self.rng = rng(s, 1);
        }
        let mut st = [0.0; 4];
        for v in &mut st {
            *v = self.rng.random_range(-0.05..0.05);
        }
        self.reset_to_state(st)
    }
    fn step(&mut self, action: &[f32]) -> Result<Step> {
        if action.len() != 1 || !(action[0] == 0.0 || action[0] == 1.0) {
            bail!("cartpole: action must be one entry, 0 or 1; got {action:?}");
        }
        let [mut x, mut x_dot, mut theta, mut theta_dot] = self.state;
        let force = if action[0] == 1.0 { FORCE_MAG } else { -FORCE_MAG };
        let (sintheta, costheta) = theta.sin_cos();
        let temp = (force + POLEMASS_LENGTH * theta_dot * theta_dot * sintheta) / TOTAL_MASS;
        let thetaacc = (GRAVITY * sintheta - costheta * temp) / (LENGTH * (4.0 / 3.0 - MASSPOLE * costheta * costheta / TOTAL_MASS));
        let xacc = temp - POLEMASS_LENGTH * thetaacc * costheta / TOTAL_MASS;
        x += TAU * x_dot;
        x_dot += TAU * xacc;
        theta += TAU * theta_dot;
        theta_dot += TAU * thetaacc;
        self.state = [x, x_dot, theta, theta_dot];
        self.steps += 1;
        let terminated = !(-X_THRESHOLD..=X_THRESHOLD).contains(&x) || !(-THETA_THRESHOLD..=THETA_THRESHOLD).contains(&theta);
        // gymnasium gives 1.0 on the terminating step and 0.0 on steps after it.
        let reward = if self.done { 0.0 } else { 1.0 };
        self.done |= terminated;
        Ok(Step {
            observation: self.obs(),
            reward,
            terminated,
            truncated: !terminated && self.steps >= 500,
            info: Info::default(),
        })
    }
    fn observation_names(&self) -> Vec<String> {
        ["cart_position", "cart_velocity", "pole_angle", "pole_angular_velocity"]
            .map(String::from)
            .to_vec()
    }
    fn action_names(&self) -> Vec<String> {
        vec!["push_right".into()]
    }
    fn max_episode_steps(&self) -> usize {
        500
    }
}
