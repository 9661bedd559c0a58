//! Adam (Kingma & Ba) on the f32 buffers of candle `Var`s, with state that checkpoints.
//!
//! One fused loop per parameter instead of candle-nn's many tensor ops per parameter, and its
//! moments are plain vectors we can save and resume.

use super::flat;
use anyhow::{Context, Result, bail};
use candle_core::{Device, Tensor, Var, backprop::GradStore};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// Adam hyper-parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AdamConfig {
    /// Learning rate.
    pub lr: f64,
    /// First-moment decay.
    pub beta1: f64,
    /// Second-moment decay.
    pub beta2: f64,
    /// Denominator epsilon.
    pub eps: f64,
    /// L2 weight decay added to the gradient (0 = none).
    pub weight_decay: f64,
}

impl AdamConfig {
    /// Adam with the given learning rate and the usual defaults.
    pub fn with_lr(lr: f64) -> Self {
        Self {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
        }
    }
}

/// Adam state for an ordered list of parameters.
pub struct Adam {
    /// Hyper-parameters.
    pub cfg: AdamConfig,
    m: Vec<Vec<f32>>,
    v: Vec<Vec<f32>>,
    t: u64,
}

impl Adam {
    /// Zeroed moments for these parameters.
    pub fn new(vars: &[&Var], cfg: AdamConfig) -> Self {
        let m: Vec<Vec<f32>> = vars.iter().map(|v| vec![0.0; v.elem_count()]).collect();
        Self {
            cfg,
            v: m.clone(),
            m,
            t: 0,
        }
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.t
    }

    /// One Adam step; parameters without a gradient in `grads` are left alone.
    pub fn step(&mut self, vars: &[&Var], grads: &GradStore) -> Result<()> {
        let rule = self.advance();
        for (i, var) in vars.iter().enumerate() {
            let Some(g) = grads.get(var.as_tensor()) else { continue };
            let g = flat(g)?;
            let mut p = flat(var.as_tensor())?;
            rule.apply(&mut p, &g, &mut self.m[i], &mut self.v[i]);
            var.set(&Tensor::from_vec(p, var.shape(), &Device::Cpu)?)?;
        }
        Ok(())
    }

    /// One Adam step with the gradients as plain vectors (every parameter has its own), on
    /// each `Var`'s buffer in place, with the same arithmetic as [`Self::step`].
    pub(crate) fn step_in_place(&mut self, vars: &[&Var], grads: &[Vec<f32>]) -> Result<()> {
        if vars.len() != self.m.len() || grads.len() != self.m.len() {
            bail!(
                "Adam holds {} parameters, was given {} and {} gradients",
                self.m.len(),
                vars.len(),
                grads.len()
            );
        }
        let rule = self.advance();
        for (i, (var, g)) in vars.iter().zip(grads).enumerate() {
            let (m, v) = (&mut self.m[i], &mut self.v[i]);
            super::dense::update_in_place(var, |p| rule.apply(p, g, m, v))?;
        }
        Ok(())
    }

    /// Count the step and fold its bias corrections into one step size and epsilon.
    fn advance(&mut self) -> Rule {
        self.t += 1;
        let bc1 = 1.0 - self.cfg.beta1.powi(self.t as i32);
        let bc2 = 1.0 - self.cfg.beta2.powi(self.t as i32);
        // The Adam paper's efficient form.
        Rule {
            b1: self.cfg.beta1 as f32,
            b2: self.cfg.beta2 as f32,
            step: (self.cfg.lr * bc2.sqrt() / bc1) as f32,
            eps: (self.cfg.eps * bc2.sqrt()) as f32,
            wd: self.cfg.weight_decay as f32,
        }
    }

    /// Moments as tensors for a checkpoint (`{prefix}.m{i}`, `{prefix}.v{i}`, `{prefix}.t`).
    pub fn tensors(&self, prefix: &str) -> Result<Vec<(String, Tensor)>> {
        let mut out = Vec::new();
        for (i, (m, v)) in self.m.iter().zip(&self.v).enumerate() {
            out.push((format!("{prefix}.m{i}"), Tensor::from_slice(m, m.len(), &Device::Cpu)?));
            out.push((format!("{prefix}.v{i}"), Tensor::from_slice(v, v.len(), &Device::Cpu)?));
        }
        // u64 steps stored as two u32 halves' worth of f64 would lose nothing below 2^53.
        out.push((format!("{prefix}.t"), Tensor::from_slice(&[self.t as f64], 1, &Device::Cpu)?));
        Ok(out)
    }

    /// Restore moments from a checkpoint map, checking every length.
    pub fn load(&mut self, prefix: &str, map: &HashMap<String, Tensor>, source: &str) -> Result<()> {
        for i in 0..self.m.len() {
            for (name, dst) in [("m", &mut self.m[i]), ("v", &mut self.v[i])] {
                let key = format!("{prefix}.{name}{i}");
                let t = map
                    .get(&key)
                    .with_context(|| format!("{source}: optimizer tensor {key:?} is missing"))?;
                let vals: Vec<f32> = t.flatten_all()?.to_vec1()?;
                if vals.len() != dst.len() {
                    bail!(
                        "{source}: optimizer tensor {key:?} has {} values, expected {}",
                        vals.len(),
                        dst.len()
                    );
                }
                *dst = vals;
            }
        }
        let key = format!("{prefix}.t");
        let t = map
            .get(&key)
            .with_context(|| format!("{source}: optimizer tensor {key:?} is missing"))?;
        self.t = t.to_vec1::<f64>()?[0] as u64;
        Ok(())
    }
}

/// One step's constants.
#[derive(Clone, Copy)]
struct Rule {
    b1: f32,
    b2: f32,
    step: f32,
    eps: f32,
    wd: f32,
}

impl Rule {
    fn apply(&self, p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]) {
        let Rule { b1, b2, step, eps, wd } = *self;
        // Moments of weights that stop receiving gradient (dead ReLUs) decay geometrically
        // into subnormal floats, where every multiply is slow: they are flushed to zero.
        // Zipped iterators, no index bounds checks, so the loop vectorises.
        super::wide(|| {
            for (((pj, gj), mj), vj) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
                let gj = gj + wd * *pj;
                let mn = b1 * *mj + (1.0 - b1) * gj;
                let vn = b2 * *vj + (1.0 - b2) * gj * gj;
                *mj = if mn.abs() < 1e-30 { 0.0 } else { mn };
                *vj = if vn < 1e-30 { 0.0 } else { vn };
                *pj -= step * *mj / (vj.sqrt() + eps);
            }
        });
    }
}
