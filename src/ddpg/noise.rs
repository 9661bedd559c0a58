//! Exploration noise: Ornstein-Uhlenbeck, Gaussian, and adaptive parameter noise
//! (Plappert et al. 2017), chosen per episode.

use crate::util::Rng;
use rand::Rng as _;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// Action-space noise process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NoiseKind {
    /// No action noise.
    None,
    /// Independent Gaussian per step.
    Gaussian,
    /// Ornstein-Uhlenbeck (temporally correlated).
    Ou,
}

/// What the parameter-noise scale is adapted against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ParamNoiseProbe {
    /// The episode's own perturbed copy, up to an episode of updates old (the default, and
    /// what every run in this repository used). The actor's learning counts as perturbation,
    /// so the distance stays above the target and the scale shrinks at nearly every
    /// adaptation: in effect it anneals the parameter noise away, which on the runner worked
    /// far better than `fresh` (docs/locomotion.md).
    #[default]
    Episode,
    /// A fresh perturbation of the current actor at each adaptation (Plappert et al. 2017,
    /// baselines' DDPG): the scale settles where a perturbation moves the actions by
    /// `param_noise_target`, and the parameter noise stays that strong all run.
    Fresh,
}

/// Exploration settings. Action noise is scaled by half the action range.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NoiseConfig {
    /// Action noise process.
    pub kind: NoiseKind,
    /// Initial noise scale. Range: >= 0.
    pub sigma: f64,
    /// Floor the scale anneals to. Range: >= 0.
    pub sigma_final: f64,
    /// Agent steps over which sigma anneals linearly to its floor (0 = constant).
    pub anneal_steps: u64,
    /// OU mean reversion. Range: >= 0.
    pub theta: f64,
    /// OU time step. Range: > 0.
    pub dt: f64,
    /// Probability that an episode explores with parameter noise instead of action noise. Range: [0, 1].
    pub param_noise_prob: f64,
    /// Initial parameter-noise standard deviation. Range: >= 0.
    pub param_noise_std: f64,
    /// Target action-space distance the parameter noise adapts to. Range: >= 0.
    pub param_noise_target: f64,
    /// Adapt the parameter-noise scale every this many agent steps. Range: >= 1.
    pub param_noise_adapt_every: u64,
    /// What the adaptation measures the distance to: `episode` (default) or `fresh`.
    pub param_noise_probe: ParamNoiseProbe,
}

impl NoiseConfig {
    /// Every setting in its range (`ddpg.noise.FIELD` in errors).
    pub fn validate(&self) -> anyhow::Result<()> {
        use crate::util::{ensure_at_least, ensure_in, ensure_min, ensure_positive};
        ensure_at_least("ddpg.noise.sigma", self.sigma, 0.0)?;
        ensure_at_least("ddpg.noise.sigma_final", self.sigma_final, 0.0)?;
        ensure_at_least("ddpg.noise.theta", self.theta, 0.0)?;
        ensure_positive("ddpg.noise.dt", self.dt)?;
        ensure_in("ddpg.noise.param_noise_prob", self.param_noise_prob, 0.0, 1.0)?;
        ensure_at_least("ddpg.noise.param_noise_std", self.param_noise_std, 0.0)?;
        ensure_at_least("ddpg.noise.param_noise_target", self.param_noise_target, 0.0)?;
        ensure_min("ddpg.noise.param_noise_adapt_every", self.param_noise_adapt_every, 1)
    }
}

impl Default for NoiseConfig {
    fn default() -> Self {
        Self {
            kind: NoiseKind::Gaussian,
            sigma: 0.1,
            sigma_final: 0.1,
            anneal_steps: 0,
            theta: 0.15,
            dt: 1e-2,
            param_noise_prob: 0.0,
            param_noise_std: 0.1,
            param_noise_target: 0.2,
            param_noise_adapt_every: 50,
            param_noise_probe: ParamNoiseProbe::Episode,
        }
    }
}

impl NoiseConfig {
    /// The annealed scale at agent step `t`.
    pub fn sigma_at(&self, t: u64) -> f64 {
        if self.anneal_steps == 0 {
            return self.sigma;
        }
        let f = (t as f64 / self.anneal_steps as f64).min(1.0);
        self.sigma + (self.sigma_final - self.sigma) * f
    }
}

/// State of the action-noise process (the OU value).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActionNoise {
    x: Vec<f64>,
}

impl ActionNoise {
    /// Zero state for `n` action entries.
    pub fn new(n: usize) -> Self {
        Self { x: vec![0.0; n] }
    }
    /// Back to the mean (episode start).
    pub fn reset(&mut self) {
        self.x.iter_mut().for_each(|v| *v = 0.0);
    }
    /// One noise sample (unit-free: the caller scales by the action range).
    pub fn sample(&mut self, cfg: &NoiseConfig, sigma: f64, rng: &mut Rng) -> Vec<f64> {
        match cfg.kind {
            NoiseKind::None => vec![0.0; self.x.len()],
            NoiseKind::Gaussian => (0..self.x.len())
                .map(|_| sigma * <StandardNormal as Distribution<f64>>::sample(&StandardNormal, rng))
                .collect(),
            NoiseKind::Ou => {
                for v in &mut self.x {
                    let n: f64 = StandardNormal.sample(rng);
                    *v += cfg.theta * (0.0 - *v) * cfg.dt + sigma * cfg.dt.sqrt() * n;
                }
                self.x.clone()
            }
        }
    }
}

/// Adaptive parameter-noise scale.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamNoise {
    /// Current standard deviation of the weight perturbation.
    pub std: f64,
}

impl ParamNoise {
    /// Grow the scale when the perturbed policy stays closer than the target, shrink otherwise.
    pub fn adapt(&mut self, distance: f64, target: f64) {
        if distance > target {
            self.std /= 1.01;
        } else {
            self.std *= 1.01;
        }
    }
    /// Whether this episode explores in parameter space.
    pub fn choose(cfg: &NoiseConfig, rng: &mut Rng) -> bool {
        cfg.param_noise_prob > 0.0 && rng.random::<f64>() < cfg.param_noise_prob
    }
}
