//! A DQN agent whose actions are a fixed set of critic inputs (library patterns, or one-hot
//! codes of a discrete env's actions): `Q(s, a)` is a critic network like DDPG's, evaluated
//! for the whole set at once through [`LibraryQ`].

use super::DqnConfig;
use crate::actions::{LibraryQ, argmax};
use crate::nn::dense::{self, Shape, with_params};
use crate::nn::io::{load_tensors, save_tensors};
use crate::nn::trio::{counter_tensor, load_trio, read_counter, trio_tensors};
use crate::nn::{Adam, AdamConfig, Head, Mlp, MlpConfig, clip_grad_norm};
use crate::run::Batch;
use crate::util::Rng;
use anyhow::{Result, bail};
use candle_core::{Device, Tensor, Var};
use std::collections::HashMap;
use std::path::Path;

mod branch;
mod fit;
mod update;

use branch::Branch;

/// The Q-network's shape for a config.
pub fn q_mlp(cfg: &DqnConfig) -> MlpConfig {
    MlpConfig {
        hidden: cfg.hidden.clone(),
        activation: cfg.activation,
        layer_norm: cfg.layer_norm,
        layer_norm_primitives: false,
        head: Head::Linear,
        // A critic's output layer is initialised small, as DDPG's (so a DDPG critic and a
        // fresh one start alike).
        final_init: 3e-3,
    }
}

/// Online and target critics over an action set, with Adam.
pub struct DqnAgent {
    /// Online critic `Q(s, a)`.
    pub q: Mlp,
    target: Mlp,
    opt: Adam,
    cfg: DqnConfig,
    obs_dim: usize,
    /// The action set as seen by the online critic.
    pub lib: LibraryQ,
    lib_target: LibraryQ,
    updates: u64,
    branch: Option<Branch>,
    // `dqn.update_threads`, resolved.
    update_threads: usize,
    // The threads beside the caller's that run the dense update's second halves (always the
    // same ones, so their caches stay warm), made at the first update.
    pool: Option<rayon::ThreadPool>,
    // Next states whose targets the calling thread computes after its training pass, moved
    // each update toward the split where both halves take as long (any split: the same bits).
    caller_targets: usize,
}

impl DqnAgent {
    /// A fresh agent for observations of `obs_dim` and these critic action inputs.
    pub fn new(obs_dim: usize, actions: &[Vec<f32>], cfg: &DqnConfig, rng: &mut Rng) -> Result<Self> {
        let Some(a0) = actions.first() else {
            bail!("DQN needs at least one action");
        };
        let mc = q_mlp(cfg);
        let q = Mlp::new(obs_dim + a0.len(), 1, &mc, rng)?;
        let target = Mlp::new(obs_dim + a0.len(), 1, &mc, rng)?;
        target.copy_from(&q)?;
        let opt = Adam::new(&q.vars(), AdamConfig::with_lr(cfg.lr));
        // Drawn after the critics, so the critics' initial weights do not depend on it.
        let branch = if cfg.branch_advantage {
            let bc = MlpConfig {
                hidden: cfg.hidden.clone(),
                activation: cfg.activation,
                layer_norm: cfg.layer_norm,
                layer_norm_primitives: false,
                head: Head::Linear,
                final_init: 3e-3,
            };
            let u = Mlp::new(obs_dim, a0.len(), &bc, rng)?;
            let target = Mlp::new(obs_dim, a0.len(), &bc, rng)?;
            target.copy_from(&u)?;
            let flat: Vec<f32> = actions.iter().flatten().map(|&x| 2.0 * x - 1.0).collect();
            let codes = Tensor::from_vec(flat, (actions.len(), a0.len()), &Device::Cpu)?;
            Some(Branch {
                opt: Adam::new(&u.vars(), AdamConfig::with_lr(cfg.lr)),
                u,
                target,
                codes_t: codes.t()?.contiguous()?,
                codes_flat_t: crate::nn::flat(&codes.t()?.contiguous()?)?,
                codes_flat: crate::nn::flat(&codes)?,
                codes,
                centered: cfg.branch_centered,
            })
        } else {
            None
        };
        let update_threads = match cfg.update_threads {
            0 => crate::util::cores_here().min(2),
            t => t,
        };
        Ok(Self {
            lib: LibraryQ::new(&q, obs_dim, actions)?,
            lib_target: LibraryQ::new(&target, obs_dim, actions)?,
            q,
            target,
            opt,
            cfg: cfg.clone(),
            obs_dim,
            updates: 0,
            branch,
            update_threads,
            pool: None,
            caller_targets: 0,
        })
    }

    /// `Q(s, p)` of every pattern for `n` observations, `[n * P]`: the critic's values, plus
    /// the per-muscle advantage where there is one; `target` picks the target networks.
    pub fn q_all(&self, obs: &[f32], n: usize, target: bool) -> Result<Vec<f32>> {
        let (lib, critic) = if target {
            (&self.lib_target, &self.target)
        } else {
            (&self.lib, &self.q)
        };
        let mut q = lib.q_rows(critic, obs, n)?;
        if let Some(adv) = self.advantages(obs, n, target)? {
            q.iter_mut().zip(&adv).for_each(|(q, a)| *q += a);
        }
        Ok(q)
    }

    /// `Q(s, a)` at one action per state, `actions[i]` for state `i` of `n` (critic plus
    /// advantage; `target` picks the target networks): the same bits as `q_all`'s entries.
    fn q_at(&self, obs: &[f32], n: usize, target: bool, actions: &[usize]) -> Result<Vec<f32>> {
        let pairs: Vec<(u32, u32)> = actions.iter().enumerate().map(|(i, &a)| (i as u32, a as u32)).collect();
        self.q_of_pairs(obs, n, target, &pairs, None)
    }

    /// `Q(s, a)` at chosen `(state, action)` pairs of `n` states (critic plus advantage, the
    /// same bits as `q_all`'s entries); `u`: the advantage's `u(s)` of these states under the
    /// same networks where the caller has it (`[n, a]`), else computed.
    fn q_of_pairs(&self, obs: &[f32], n: usize, target: bool, pairs: &[(u32, u32)], u: Option<&[f32]>) -> Result<Vec<f32>> {
        let (lib, critic) = if target {
            (&self.lib_target, &self.target)
        } else {
            (&self.lib, &self.q)
        };
        let mut q = lib.q_pairs(critic, obs, n, pairs)?;
        let Some(br) = &self.branch else {
            return Ok(q);
        };
        let computed;
        let u = match u {
            Some(u) => u,
            None => {
                computed = self.advantage_weights(obs, n, target)?.expect("a branch");
                &computed
            }
        };
        let ad = u.len() / n.max(1);
        for (q, &(i, a)) in q.iter_mut().zip(pairs) {
            let i = i as usize;
            *q += br.term(&u[i * ad..(i + 1) * ad], a as usize);
        }
        Ok(q)
    }

    /// The per-muscle advantage `u(s) . (2 p - 1)` of every pattern for `n` states, `[n * P]`.
    fn advantages(&self, obs: &[f32], n: usize, target: bool) -> Result<Option<Vec<f32>>> {
        let Some(br) = &self.branch else {
            return Ok(None);
        };
        let net = if target { &br.target } else { &br.u };
        if !dense::supports(net) {
            let x = Tensor::from_slice(obs, (n, self.obs_dim), &Device::Cpu)?;
            return Ok(Some(br.values(net, &x)?));
        }
        // u(s) on the dense path, then one [n, a] x [a, P] product with the codes.
        let u = self.advantage_weights(obs, n, target)?.expect("a branch");
        let (a, p) = (net.out_dim(), br.codes_flat_t.len() / net.out_dim());
        let mut v = crate::actions::product(n, a, p, &u, &br.codes_flat_t);
        if br.centered {
            for (row, u) in v.chunks_mut(p).zip(u.chunks(a)) {
                let off = br.offset(u);
                row.iter_mut().for_each(|x| *x -= off);
            }
        }
        Ok(Some(v))
    }

    /// The greedy action of each of `n` states under the online or `target` networks; with
    /// `bonus = (labels, m)`, of `Q(s, a) + m (a != label)` (the margin loss's maximum), for
    /// the states whose label is not `usize::MAX`. `u_known`: the online advantage's `u(s)` of
    /// these states where the caller has it (`[n, a]`, the values it would compute).
    ///
    /// `dqn.shortlist = 0` scores every action. Otherwise the critic is modelled to first
    /// order around an anchor `p0`: the advantage's best unconstrained pattern `u(s) > 0`, else
    /// the set's first: `Q(s, p) ~ Q(s, p0) + (dC/da + 2 u) . (p - p0)` (the advantage
    /// `u . (2p - 1)` is linear in `p`). The `shortlist` best patterns of that model, with the
    /// label, are scored exactly and the best of them wins: `n * shortlist` critic rows
    /// instead of `n * P`, and one `[n, a] x [a, P]` product.
    fn greedy(&self, obs: &[f32], n: usize, target: bool, bonus: Option<(&[usize], f32)>, u_known: Option<&[f32]>) -> Result<Vec<usize>> {
        let lib = if target { &self.lib_target } else { &self.lib };
        let p = lib.len();
        let label = |i: usize| bonus.map(|(l, _)| l[i]).filter(|&l| l != usize::MAX);
        let shift = |i: usize, a: usize, q: f32| match (label(i), bonus) {
            (Some(l), Some((_, m))) if l != a => q + m,
            _ => q,
        };
        let full_scoring = || -> Result<Vec<usize>> {
            let q = self.q_all(obs, n, target)?;
            Ok((0..n)
                .map(|i| {
                    let row: Vec<f32> = q[i * p..(i + 1) * p].iter().enumerate().map(|(a, &v)| shift(i, a, v)).collect();
                    argmax(&row)
                })
                .collect())
        };
        let k = self.cfg.shortlist;
        if k == 0 || k >= p {
            return full_scoring();
        }
        let u = self.advantage_weights_or(obs, n, target, u_known)?;
        // A critic off the fused path (layer norm, other activations) is scored in full.
        let Some(model) = model_scores(lib, obs, n, u.as_deref())? else {
            return full_scoring();
        };
        let mut pairs: Vec<(u32, u32)> = Vec::with_capacity(n * (k + 1));
        for i in 0..n {
            let mut cand = top_k(&model[i * p..(i + 1) * p], k);
            if let Some(l) = label(i) {
                cand.push(l as u32);
            }
            // In index order, so ties go to the first index as a full argmax's do.
            cand.sort_unstable();
            cand.dedup();
            pairs.extend(cand.into_iter().map(|a| (i as u32, a)));
        }
        let q = self.q_of_pairs(obs, n, target, &pairs, u.as_deref())?;
        let mut best: Vec<(usize, f32)> = vec![(usize::MAX, f32::NEG_INFINITY); n];
        for (&(i, a), &c) in pairs.iter().zip(&q) {
            let (i, a) = (i as usize, a as usize);
            let v = shift(i, a, c);
            if best[i].0 == usize::MAX || v > best[i].1 || best[i].1.is_nan() {
                best[i] = (a, v);
            }
        }
        Ok(best.into_iter().map(|(a, _)| a).collect())
    }

    /// The margin loss's candidates under `dqn.margin_shortlist = k > 0`: for each of `n`
    /// batch states, the first-order model's (see [`Self::greedy`]) `k` best patterns other
    /// than its label, in index order. `u_known` as in [`Self::greedy`]. None where the update
    /// finds the margin's maximiser as its other maxima (`margin_shortlist = 0`, or a critic
    /// off the fused path).
    fn margin_candidates(&self, obs: &[f32], n: usize, labels: &[usize], u_known: Option<&[f32]>) -> Result<Option<Vec<Vec<u32>>>> {
        let k = self.cfg.margin_shortlist;
        if k == 0 {
            return Ok(None);
        }
        let u = self.advantage_weights_or(obs, n, false, u_known)?;
        let Some(model) = model_scores(&self.lib, obs, n, u.as_deref())? else {
            return Ok(None);
        };
        let p = self.lib.len();
        Ok(Some(
            (0..n)
                .map(|i| {
                    let mut c = top_k(&model[i * p..(i + 1) * p], (k + 1).min(p));
                    c.retain(|&a| a as usize != labels[i]);
                    c.truncate(k);
                    c.sort_unstable();
                    c
                })
                .collect(),
        ))
    }

    /// The margin loss's maximiser `argmax_a [Q(s, a) + margin (a != label)]` of each of `n`
    /// states as the update finds it (`dqn.shortlist`, `dqn.margin_shortlist`; online
    /// networks), or scoring every pattern (`exact`): what the update's margin agreement is
    /// measured on. The label where no candidate beats it by the margin.
    pub fn margin_maximisers(&self, obs: &[f32], n: usize, labels: &[usize], exact: bool) -> Result<Vec<usize>> {
        let m = self.cfg.margin as f32;
        if exact {
            let p = self.lib.len();
            let q = self.q_all(obs, n, false)?;
            return Ok((0..n)
                .map(|i| {
                    let row: Vec<f32> = q[i * p..(i + 1) * p]
                        .iter()
                        .enumerate()
                        .map(|(a, &v)| if a == labels[i] { v } else { v + m })
                        .collect();
                    argmax(&row)
                })
                .collect());
        }
        let Some(cands) = self.margin_candidates(obs, n, labels, None)? else {
            return self.greedy(obs, n, false, Some((labels, m)), None);
        };
        let pairs: Vec<(u32, u32)> = (0..n)
            .flat_map(|i| {
                cands[i]
                    .iter()
                    .copied()
                    .chain(std::iter::once(labels[i] as u32))
                    .map(move |a| (i as u32, a))
            })
            .collect();
        let q = self.q_of_pairs(obs, n, false, &pairs, None)?;
        let mut at = 0;
        Ok((0..n)
            .map(|i| {
                let k = cands[i].len();
                let (vals, label_q) = (&q[at..at + k], q[at + k]);
                at += k + 1;
                match vals.iter().enumerate().fold(None, |b: Option<(usize, f32)>, (j, &v)| match b {
                    Some((_, bv)) if bv >= v => b,
                    _ => Some((j, v)),
                }) {
                    Some((j, v)) if v + m > label_q => cands[i][j] as usize,
                    _ => labels[i],
                }
            })
            .collect())
    }

    /// [`Self::advantage_weights`], or the caller's `u_known` (the online networks' values) where
    /// it has them.
    fn advantage_weights_or(&self, obs: &[f32], n: usize, target: bool, u_known: Option<&[f32]>) -> Result<Option<Vec<f32>>> {
        match u_known {
            Some(u) if !target && self.branch.is_some() => Ok(Some(u.to_vec())),
            _ => self.advantage_weights(obs, n, target),
        }
    }

    /// `u(s)` of the per-muscle advantage for `n` states, `[n, a]` (None without one).
    fn advantage_weights(&self, obs: &[f32], n: usize, target: bool) -> Result<Option<Vec<f32>>> {
        let Some(br) = &self.branch else {
            return Ok(None);
        };
        let net = if target { &br.target } else { &br.u };
        Ok(Some(if dense::supports(net) {
            with_params(net, |p| Shape::of(net).map(|sh| sh.forward(p, obs, n).out))??
        } else {
            net.forward_detached(&Tensor::from_slice(obs, (n, self.obs_dim), &Device::Cpu)?)?
                .flatten_all()?
                .to_vec1()?
        }))
    }

    /// The greedy actions of `n` states scoring every action (the reference a shortlist is
    /// measured against), under the online networks.
    pub fn greedy_exact(&self, obs: &[f32], n: usize) -> Result<Vec<usize>> {
        let p = self.lib.len();
        let q = self.q_all(obs, n, false)?;
        Ok((0..n).map(|i| argmax(&q[i * p..(i + 1) * p])).collect())
    }

    /// The greedy actions the update uses (`dqn.shortlist`), under the online networks.
    pub fn greedy_update(&self, obs: &[f32], n: usize) -> Result<Vec<usize>> {
        self.greedy(obs, n, false, None, None)
    }

    /// `Q(s, a)` with gradients, for batch states `obs` and action rows `act` (`[n, a]`,
    /// rows of the set at `idx`).
    fn q_train(&self, obs: &Tensor, act: &Tensor, idx: &Tensor) -> Result<Tensor> {
        let q = self.q.forward(&Tensor::cat(&[obs, act], 1)?)?;
        Ok(match &self.branch {
            Some(br) => {
                let codes = br.codes.index_select(idx, 0)?;
                let u = br.u.forward(obs)?;
                let t = (&u * codes)?.sum_keepdim(1)?;
                let t = if br.centered { (t - u.abs()?.sum_keepdim(1)?)? } else { t };
                (q + t)?
            }
            None => q,
        })
    }

    /// Start the per-muscle advantage from a DDPG actor (`actor.*` tensors of its
    /// `model.safetensors`, the same hidden widths): `u(s)` is its pre-sigmoid output times
    /// `scale`, so the greedy pattern starts as the library pattern that best matches the
    /// actor's binarized output, each muscle weighted by how far the actor is from 0.5.
    pub fn init_branch_from_actor(&mut self, model: &Path, scale: f64) -> Result<()> {
        let Some(br) = &mut self.branch else {
            bail!("init_branch_from_actor needs dqn.branch_advantage = true");
        };
        let m = load_tensors(model)?;
        br.u.load("actor", &m, &model.display().to_string())?;
        let last = br.u.config().hidden.len();
        for (name, v) in br.u.named_vars() {
            if name == format!("l{last}.w") || name == format!("l{last}.b") {
                v.set(&(v.as_tensor() * scale)?)?;
            }
        }
        br.target.copy_from(&br.u)?;
        Ok(())
    }

    /// Gradient updates done.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Whether `Q` adds a per-muscle advantage to the critic (`dqn.branch_advantage`): then
    /// it covers the action set only.
    pub fn has_advantage(&self) -> bool {
        self.branch.is_some()
    }

    /// Greedy action index for one observation.
    pub fn act(&self, obs: &[f32]) -> Result<usize> {
        if self.branch.is_none() {
            return Ok(self.lib.best(&self.q, obs)?.0);
        }
        Ok(argmax(&self.q_all(obs, 1, false)?))
    }

    /// Start from another agent's critic network (a DDPG agent's, of the same shape: the
    /// caller checks). The target is synced to it.
    pub fn init_critic_from(&mut self, critic: &Mlp) -> Result<()> {
        if critic.in_dim() != self.q.in_dim() || critic.out_dim() != self.q.out_dim() {
            bail!(
                "a critic of {} inputs and {} outputs cannot start one of {} and {}",
                critic.in_dim(),
                critic.out_dim(),
                self.q.in_dim(),
                self.q.out_dim()
            );
        }
        self.q.copy_from(critic)?;
        self.lib.refresh(&self.q)?;
        self.target.copy_from(&self.q)?;
        self.lib_target.refresh(&self.target)
    }

    /// Copy the online critic into the target (`tau = 1`) or Polyak-average it.
    pub fn sync_target(&mut self) -> Result<()> {
        if self.cfg.tau >= 1.0 {
            self.target.copy_from(&self.q)?;
        } else {
            dense::soft_update(&self.target, &self.q, self.cfg.tau as f32)?;
        }
        if let Some(br) = &self.branch {
            if self.cfg.tau >= 1.0 {
                br.target.copy_from(&br.u)?;
            } else {
                dense::soft_update(&br.target, &br.u, self.cfg.tau as f32)?;
            }
        }
        self.lib_target.refresh(&self.target)
    }

    /// Set the critic's Adam learning rate (a schedule's value for this update); the
    /// per-muscle advantage's optimizer keeps its own.
    pub fn set_lr(&mut self, lr: f64) {
        self.opt.cfg.lr = lr;
    }

    /// Save critics and optimizer (atomically).
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut m: HashMap<String, Tensor> = HashMap::new();
        m.extend(trio_tensors("critic", &self.q, &self.target, &self.opt)?);
        if let Some(br) = &self.branch {
            m.extend(trio_tensors("branch", &br.u, &br.target, &br.opt)?);
        }
        m.insert("updates".into(), counter_tensor(self.updates)?);
        save_tensors(&m, path)
    }

    /// Load a checkpoint; shape mismatches name the file and tensor.
    pub fn load(&mut self, path: &Path, with_optimizer: bool) -> Result<()> {
        let m = load_tensors(path)?;
        let src = path.display().to_string();
        load_trio("critic", (&self.q, &self.target, &mut self.opt), &m, &src, with_optimizer)?;
        if let Some(br) = &mut self.branch {
            load_trio("branch", (&br.u, &br.target, &mut br.opt), &m, &src, with_optimizer)?;
        }
        if with_optimizer && let Some(u) = read_counter(&m, "updates")? {
            self.updates = u;
        }
        self.lib.refresh(&self.q)?;
        self.lib_target.refresh(&self.target)
    }
}

/// The first-order model's score of every action of `lib` for `n` states (`[n * P]`): the
/// critic's slope at an anchor, plus twice the advantage's `u(s)` (`[n, a]`) where there is
/// one, times each action (see [`DqnAgent::greedy`]). None for a critic off the fused path.
fn model_scores(lib: &LibraryQ, obs: &[f32], n: usize, u: Option<&[f32]>) -> Result<Option<Vec<f32>>> {
    let ad = lib.actions().dim(1)?;
    let anchors: Vec<f32> = match u {
        Some(u) => u.iter().map(|&v| if v > 0.0 { 1.0 } else { 0.0 }).collect(),
        None => (0..n).flat_map(|_| lib.actions_flat()[..ad].iter().copied()).collect(),
    };
    let Some(mut slopes) = lib.action_slopes(obs, n, &anchors)? else {
        return Ok(None);
    };
    if let Some(u) = u {
        slopes.iter_mut().zip(u).for_each(|(s, u)| *s += 2.0 * u);
    }
    Ok(Some(lib.linear_scores(&slopes, n)?))
}

/// The mean TD loss of errors `err` under a config: Huber (quadratic inside `|e| <
/// huber_delta`, linear outside) or half the squared error.
pub(super) fn td_loss(err: &Tensor, cfg: &DqnConfig) -> Result<Tensor> {
    Ok(if cfg.huber {
        let d = cfg.huber_delta;
        let a = err.abs()?;
        let quad = a.minimum(d)?;
        ((quad.sqr()? * 0.5)? + ((a - &quad)? * d)?)?.mean_all()?
    } else {
        (err.sqr()? * 0.5)?.mean_all()?
    })
}

/// The indices of the `k` largest values, largest first, ties to the lower index; NaN never
/// enters.
fn top_k(v: &[f32], k: usize) -> Vec<u32> {
    if k == 0 {
        return Vec::new();
    }
    // Blocks as strided columns (block `j` holds `j, j + w, j + 2w, ...`), so their maxima
    // are one element-wise pass over contiguous rows. The k-th largest block maximum is a
    // floor: k values reach it, so every one of the top k does.
    let p = v.len();
    let w = (4 * k).max(p.div_ceil(16)).min(p.max(1));
    let mut maxima = vec![f32::NEG_INFINITY; w];
    for row in v.chunks(w) {
        for (m, &x) in maxima.iter_mut().zip(row) {
            *m = if x > *m { x } else { *m };
        }
    }
    let floor = if w > k {
        let mut m = maxima.clone();
        *m.select_nth_unstable_by(k - 1, |x, y| y.total_cmp(x)).1
    } else {
        f32::NEG_INFINITY
    };
    let mut cand: Vec<(f32, u32)> = Vec::with_capacity(4 * k);
    for (j, _) in maxima.iter().enumerate().filter(|(_, m)| **m >= floor) {
        cand.extend((j..p).step_by(w).filter(|&i| v[i] >= floor).map(|i| (v[i], i as u32)));
    }
    // No NaN is left (it never reaches the floor), so partial_cmp is total here.
    cand.sort_unstable_by(|a, b| b.0.partial_cmp(&a.0).expect("no NaN").then(a.1.cmp(&b.1)));
    cand.truncate(k);
    cand.into_iter().map(|(_, i)| i).collect()
}

#[cfg(test)]
mod tests {
    use super::top_k;
    use rand::Rng;

    /// `top_k` by sorting: value descending, ties to the lower index, NaN left out.
    fn reference(v: &[f32], k: usize) -> Vec<u32> {
        let mut idx: Vec<u32> = (0..v.len() as u32).filter(|&i| !v[i as usize].is_nan()).collect();
        idx.sort_by(|&a, &b| v[b as usize].total_cmp(&v[a as usize]).then(a.cmp(&b)));
        idx.truncate(k);
        idx
    }

    #[test]
    fn top_k_is_the_k_largest_with_ties_to_the_lower_index() {
        let mut r = crate::util::rng(7, 0);
        for trial in 0..400 {
            let p = 1 + trial % 70 + if trial % 9 == 0 { 2000 } else { 0 };
            // Few distinct values make ties common; some NaN.
            let v: Vec<f32> = (0..p)
                .map(|_| match r.random_range(0..20) {
                    0 => f32::NAN,
                    _ => r.random_range(0..12) as f32 - 6.0,
                })
                .collect();
            for k in [1, 2, 4, 8, 30] {
                assert_eq!(top_k(&v, k), reference(&v, k), "p = {p}, k = {k}");
            }
        }
        assert!(top_k(&[1.0, 2.0], 0).is_empty());
    }
}
