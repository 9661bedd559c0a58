//! The DQN update: Bellman targets, the TD and margin losses, on the dense path or candle's.

use super::*;

impl DqnAgent {
    /// One update on a batch whose action rows are `[index, k]`: the action's index in the set
    /// and the number of rewards summed into the transition (n-step). With `labels` (a
    /// demonstrator's action index per batch state), DQfD's large-margin loss is added:
    /// `max_a [Q(s, a) + margin (a != a_E)] - Q(s, a_E)`, weighted by `margin_weight` (with
    /// `dqn.margin_shortlist`, the max over its candidates and the label: a hinge).
    /// Returns the loss.
    ///
    /// With `next_labels` (the demonstrator's choice at each next state), the Bellman target
    /// values that choice instead of the greedy one: a conservative target that never
    /// bootstraps from patterns the demonstrator does not take.
    pub fn update(&mut self, b: &Batch, labels: Option<&[usize]>, next_labels: Option<&[usize]>) -> Result<f32> {
        if self.dense_update_applies() {
            return self.update_dense(b, labels, next_labels);
        }
        self.update_candle(b, labels, next_labels)
    }

    /// Whether [`Self::update`] runs on the dense path: ReLU networks without layer norm (every
    /// shipped DQN preset).
    fn dense_update_applies(&self) -> bool {
        dense::supports(&self.q) && self.branch.as_ref().is_none_or(|br| dense::supports(&br.u))
    }

    /// The Bellman targets of a batch: `r + gamma^k (1 - done) Q'(s', a')`, `a'` the online
    /// greedy choice (Double DQN), the target's, or the demonstrator's (`next_labels`).
    fn targets(&self, b: &Batch, next_labels: Option<&[usize]>) -> Result<Vec<f32>> {
        self.targets_of(b, 0..b.n, next_labels)
    }

    /// [`Self::targets`] of the batch's transitions `states` only: each state's target is
    /// computed alone, so any split of a batch gives its values bit for bit.
    fn targets_of(&self, b: &Batch, states: std::ops::Range<usize>, next_labels: Option<&[usize]>) -> Result<Vec<f32>> {
        let od = self.obs_dim;
        let (m, next) = (states.len(), &b.next_obs[states.start * od..states.end * od]);
        if m == 0 {
            return Ok(Vec::new());
        }
        let a_next = match next_labels {
            Some(l) => l[states.clone()].to_vec(),
            None => self.greedy(next, m, !self.cfg.double_dqn, None, None)?,
        };
        let q_next = self.q_at(next, m, true, &a_next)?;
        Ok(states
            .zip(q_next)
            .map(|(i, q)| {
                let disc = (1.0 - b.done[i]) * (self.cfg.gamma as f32).powi(b.act[2 * i + 1] as i32);
                b.rew[i] + disc * q
            })
            .collect())
    }

    /// The update of [`Self::update_candle`] on plain arrays ([`crate::nn::dense`]): one
    /// critic pass over the TD rows and, with labels, the margin loss's two rows per state, one
    /// pass of the advantage network, gradients by hand, global-norm clipping, Adam in place.
    /// The same loss and gradients up to float rounding (not candle's bits). With
    /// `dqn.update_threads = 2` its independent halves run side by side.
    fn update_dense(&mut self, b: &Batch, labels: Option<&[usize]>, next_labels: Option<&[usize]>) -> Result<f32> {
        let n = b.n;
        if self.update_threads > 1 && self.pool.is_none() {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(self.update_threads - 1)
                .thread_name(|i| format!("dqn-update-{i}"))
                .build()
                .map_err(|e| anyhow::anyhow!("dqn.update_threads = {}: no threads for the update: {e}", self.update_threads))?;
            self.pool = Some(pool);
        }
        let pool = self.pool.as_ref();
        let margin = labels.filter(|_| self.cfg.margin_weight > 0.0);
        let m = self.cfg.margin as f32;
        // The batch states' passes do not read the next states', nor these theirs. The calling
        // thread also targets the first `split` next states, so both halves take as long.
        let split = self.caller_targets.min(n);
        let ((pass, y_first, t_caller), (y_rest, t_pool)) = both(
            pool,
            || {
                let t = std::time::Instant::now();
                let pass = self.training_pass(b, margin);
                (pass, self.targets_of(b, 0..split, next_labels), t.elapsed().as_secs_f64())
            },
            || {
                let t = std::time::Instant::now();
                (self.targets_of(b, split..n, next_labels), t.elapsed().as_secs_f64())
            },
        );
        if pool.is_some() {
            self.caller_targets = rebalanced(split, n, t_caller, t_pool);
        }
        let (
            TrainingPass {
                rows,
                mut live,
                on_tape,
                shape,
                tape,
                branch,
            },
            mut y,
        ) = (pass?, y_first?);
        y.extend(y_rest?);
        let ad = self.lib.actions().dim(1)?;
        let mut q = tape.out.clone();
        if let (Some(br), Some((_, bt))) = (&self.branch, &branch) {
            for (r, &(i, a)) in rows.iter().enumerate() {
                q[r] += br.term(&bt.out[i * ad..(i + 1) * ad], a);
            }
        }
        // The hinge over the candidates: live where the best beats the label by less than the margin.
        for (his, lo) in &on_tape {
            let hi = his.iter().copied().fold(his[0], |b, r| if q[r] > q[b] { r } else { b });
            if q[hi] + m > q[*lo] {
                live.push((hi, *lo));
            }
        }
        // dL/dQ per row: the TD loss's mean, then the margin's, weighted.
        let inv_n = 1.0 / n as f32;
        let mut grad_q = vec![0.0f32; rows.len()];
        let mut loss = 0.0f64;
        for i in 0..n {
            let e = q[i] - y[i];
            let (l, g) = if self.cfg.huber {
                let d = self.cfg.huber_delta as f32;
                if e.abs() < d {
                    (0.5 * e * e, e)
                } else {
                    (d * (e.abs() - 0.5 * d), d * e.signum())
                }
            } else {
                (0.5 * e * e, e)
            };
            loss += f64::from(l) / n as f64;
            grad_q[i] = g * inv_n;
        }
        let w = self.cfg.margin_weight as f32;
        for &(hi, lo) in &live {
            loss += f64::from(w * (q[hi] + m - q[lo])) / n as f64;
            grad_q[hi] += w * inv_n;
            grad_q[lo] -= w * inv_n;
        }
        let critic_backward = || with_params(&self.q, |p| shape.backward(p, &tape, &grad_q, None, true, None)).map(|g| g.params);
        let branch_backward = || -> Result<Vec<Vec<f32>>> {
            let (Some(br), Some((bs, bt))) = (&self.branch, &branch) else {
                return Ok(Vec::new());
            };
            // dL/du(s_i) = sum over state i's rows of dL/dQ * code(a).
            let mut gu = vec![0.0f32; n * ad];
            for (r, &(i, a)) in rows.iter().enumerate() {
                let u = &bt.out[i * ad..(i + 1) * ad];
                for ((g, c), &u) in gu[i * ad..(i + 1) * ad].iter_mut().zip(&br.codes_flat[a * ad..(a + 1) * ad]).zip(u) {
                    *g += grad_q[r] * br.grad(u, *c);
                }
            }
            Ok(with_params(&br.u, |p| bs.backward(p, bt, &gu, None, true, None))?.params)
        };
        let (grads, branch_grads) = both(pool, critic_backward, branch_backward);
        let (mut grads, mut branch_grads) = (grads?, branch_grads?);
        if self.cfg.max_grad_norm > 0.0 {
            let sq: f64 = grads
                .iter()
                .chain(&branch_grads)
                .flatten()
                .map(|&g| f64::from(g) * f64::from(g))
                .sum();
            let norm = sq.sqrt();
            if norm > self.cfg.max_grad_norm {
                let s = (self.cfg.max_grad_norm / (norm + 1e-6)) as f32;
                grads.iter_mut().chain(branch_grads.iter_mut()).flatten().for_each(|g| *g *= s);
            }
        }
        let (opt, critic, lib, adv) = (&mut self.opt, &self.q, &mut self.lib, &mut self.branch);
        let (stepped, adv_stepped) = both(
            pool,
            || -> Result<()> {
                opt.step_in_place(&critic.vars(), &grads)?;
                lib.refresh(critic)
            },
            || match adv {
                Some(br) => br.opt.step_in_place(&br.u.vars(), &branch_grads),
                None => Ok(()),
            },
        );
        stepped?;
        adv_stepped?;
        self.updates += 1;
        Ok(loss as f32)
    }

    /// The batch states' half of [`Self::update_dense`]: the advantage network's pass, the
    /// margin's maximisers (or its candidates, `dqn.margin_shortlist`), the critic's training
    /// pass over every row the loss reads.
    fn training_pass(&self, b: &Batch, margin: Option<&[usize]>) -> Result<TrainingPass> {
        let (n, od) = (b.n, self.obs_dim);
        let m = self.cfg.margin as f32;
        // The advantage network's pass over the batch states, kept for its backward: its
        // outputs are also the margin's u(s) there.
        let branch = match &self.branch {
            Some(br) => {
                let bs = Shape::of(&br.u)?;
                let bt = with_params(&br.u, |p| bs.forward(p, &b.obs, n))?;
                Some((bs, bt))
            }
            None => None,
        };
        let u_batch = branch.as_ref().map(|(_, bt)| bt.out.as_slice());
        // `dqn.margin_shortlist`: the margin's candidates go into the training pass below.
        let cands = match margin {
            Some(l) => self.margin_candidates(&b.obs, n, l, u_batch)?,
            None => None,
        };
        let star = match margin {
            Some(l) if cands.is_none() => Some(self.greedy(&b.obs, n, false, Some((l, m)), u_batch)?),
            _ => None,
        };
        let taken: Vec<usize> = (0..n).map(|i| b.act[2 * i] as usize).collect();
        // The critic's rows: each distinct (state, action) the loss reads once. TD reads
        // (s, a taken); the margin (s, its maximiser) and (s, label) where they differ (where
        // they agree its term is 0 with zero gradient). A demonstrator's own transitions share
        // the taken and label rows.
        let mut rows: Vec<(usize, usize)> = taken.iter().copied().enumerate().collect();
        let row_of = |rows: &mut Vec<(usize, usize)>, i: usize, a: usize| {
            if taken[i] == a {
                return i;
            }
            match rows[n..].iter().position(|&r| r == (i, a)) {
                Some(j) => n + j,
                None => {
                    rows.push((i, a));
                    rows.len() - 1
                }
            }
        };
        // (row of the maximiser, row of the label) per state whose margin term is live.
        let mut live: Vec<(usize, usize)> = Vec::new();
        if let (Some(l), Some(star)) = (margin, &star) {
            for i in 0..n {
                if star[i] != l[i] {
                    let hi = row_of(&mut rows, i, star[i]);
                    let lo = row_of(&mut rows, i, l[i]);
                    live.push((hi, lo));
                }
            }
        }
        // (rows of the candidates, row of the label) per state, the maximiser chosen later.
        let mut on_tape: Vec<(Vec<usize>, usize)> = Vec::new();
        if let (Some(l), Some(cands)) = (margin, &cands) {
            for (i, c) in cands.iter().enumerate().filter(|(_, c)| !c.is_empty()) {
                let his = c.iter().map(|&a| row_of(&mut rows, i, a as usize)).collect();
                on_tape.push((his, row_of(&mut rows, i, l[i])));
            }
        }
        let ad = self.lib.actions().dim(1)?;
        let acts = self.lib.actions_flat();
        let mut x = Vec::with_capacity(rows.len() * (od + ad));
        for &(i, a) in &rows {
            x.extend_from_slice(&b.obs[i * od..(i + 1) * od]);
            x.extend_from_slice(&acts[a * ad..(a + 1) * ad]);
        }
        let shape = Shape::of(&self.q)?;
        let tape = with_params(&self.q, |p| shape.forward(p, &x, rows.len()))?;
        Ok(TrainingPass {
            rows,
            live,
            on_tape,
            shape,
            tape,
            branch,
        })
    }

    /// [`Self::update`] through candle's autograd whatever the networks: the reference the
    /// dense path is tested against.
    pub fn update_autograd(&mut self, b: &Batch, labels: Option<&[usize]>, next_labels: Option<&[usize]>) -> Result<f32> {
        self.update_candle(b, labels, next_labels)
    }

    /// The update through candle's autograd, for every network shape.
    fn update_candle(&mut self, b: &Batch, labels: Option<&[usize]>, next_labels: Option<&[usize]>) -> Result<f32> {
        let n = b.n;
        let dev = &Device::Cpu;
        let obs = Tensor::from_slice(&b.obs, (n, self.obs_dim), dev)?;
        let idx: Vec<u32> = (0..n).map(|i| b.act[2 * i] as u32).collect();
        let y = self.targets(b, next_labels)?;
        let y = Tensor::from_vec(y, (n, 1), dev)?;
        let idx = Tensor::from_vec(idx, n, dev)?;
        let act = self.lib.actions().index_select(&idx, 0)?;
        let q = self.q_train(&obs, &act, &idx)?;
        let err = (q - y)?;
        let loss = td_loss(&err, &self.cfg)?;
        let loss = match labels {
            Some(l) if self.cfg.margin_weight > 0.0 => (loss + (self.margin_loss(&b.obs, &obs, l)? * self.cfg.margin_weight)?)?,
            _ => loss,
        };
        let mut grads = loss.backward()?;
        let vars = self.q.vars();
        let branch_vars = self.branch.as_ref().map(|br| br.u.vars()).unwrap_or_default();
        if self.cfg.max_grad_norm > 0.0 {
            let all: Vec<&Var> = vars.iter().chain(&branch_vars).copied().collect();
            clip_grad_norm(&all, &mut grads, self.cfg.max_grad_norm)?;
        }
        self.opt.step(&vars, &grads)?;
        if let Some(br) = &mut self.branch {
            br.opt.step(&br.u.vars(), &grads)?;
        }
        self.lib.refresh(&self.q)?;
        self.updates += 1;
        Ok(loss.to_scalar()?)
    }

    /// The large-margin loss of a batch's states toward `labels`. The maximising pattern is
    /// found on the fused path without gradients (as the update finds it,
    /// [`Self::margin_maximisers`]); the gradient flows through it and the label
    /// (the max's subgradient), so its cost is two critic rows per state, not the library's.
    fn margin_loss(&self, obs_flat: &[f32], obs: &Tensor, labels: &[usize]) -> Result<Tensor> {
        let n = labels.len();
        let m = self.cfg.margin as f32;
        let star: Vec<u32> = self
            .margin_maximisers(obs_flat, n, labels, false)?
            .into_iter()
            .map(|a| a as u32)
            .collect();
        let margins: Vec<f32> = (0..n).map(|i| if star[i] as usize == labels[i] { 0.0 } else { m }).collect();
        let dev = &Device::Cpu;
        let lab: Vec<u32> = labels.iter().map(|&a| a as u32).collect();
        let (star, lab) = (Tensor::from_vec(star, n, dev)?, Tensor::from_vec(lab, n, dev)?);
        let q_star = self.q_train(obs, &self.lib.actions().index_select(&star, 0)?, &star)?;
        let q_e = self.q_train(obs, &self.lib.actions().index_select(&lab, 0)?, &lab)?;
        let margins = Tensor::from_vec(margins, (n, 1), dev)?;
        Ok(((q_star + margins)? - q_e)?.mean_all()?)
    }
}

/// The critic's training pass of [`DqnAgent::update_dense`] and what its loss reads.
struct TrainingPass {
    /// (batch state, action) of each row; the first `n` are the taken actions.
    rows: Vec<(usize, usize)>,
    /// (maximiser's row, label's row) of each state whose margin term is live.
    live: Vec<(usize, usize)>,
    /// (candidates' rows, label's row) per state under `dqn.margin_shortlist`.
    on_tape: Vec<(Vec<usize>, usize)>,
    /// The critic's shape and training pass.
    shape: Shape,
    tape: dense::Tape,
    /// The advantage network's shape and pass over the batch states.
    branch: Option<(Shape, dense::Tape)>,
}

/// `a` on this thread and `b` on `pool`'s, side by side, where there is a pool, else one
/// after the other: the same results either way.
fn both<A: Send, B: Send>(pool: Option<&rayon::ThreadPool>, a: impl FnOnce() -> A + Send, b: impl FnOnce() -> B + Send) -> (A, B) {
    let Some(pool) = pool else {
        return (a(), b());
    };
    let mut done_b = None;
    let done_a = pool.in_place_scope(|s| {
        s.spawn(|_| done_b = Some(b()));
        a()
    });
    (done_a, done_b.expect("the scope ends after its spawned job"))
}

/// The next split of a batch's `n` targets between the calling thread (the first `split`,
/// after its training pass, taking `t_caller` seconds in all) and the pool (the rest, in
/// `t_pool`): one state toward the side that finished first where the gap is more than a
/// state's worth.
fn rebalanced(split: usize, n: usize, t_caller: f64, t_pool: f64) -> usize {
    let per_state = t_pool / (n - split).max(1) as f64;
    if t_pool - t_caller > per_state && split < n {
        split + 1
    } else if t_caller - t_pool > per_state && split > 0 {
        split - 1
    } else {
        split
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn targets_of_any_split_are_the_batchs_targets() {
        let mut r = crate::util::rng(4, 0);
        let pats: Vec<Vec<f32>> = (0..30).map(|_| (0..18).map(|_| f32::from(r.random::<bool>())).collect()).collect();
        let n = 20;
        let b = Batch {
            obs: (0..n * 41).map(|_| r.random_range(-1.0..1.0)).collect(),
            act: (0..n)
                .flat_map(|_| [r.random_range(0..30) as f32, r.random_range(1..4) as f32])
                .collect(),
            rew: (0..n).map(|_| r.random_range(-3.0..3.0)).collect(),
            next_obs: (0..n * 41).map(|_| r.random_range(-1.0..1.0)).collect(),
            done: (0..n).map(|i| f32::from(i % 4 == 0)).collect(),
            n,
            ..Default::default()
        };
        let cfg = DqnConfig {
            branch_advantage: true,
            shortlist: 5,
            ..Default::default()
        };
        let agent = DqnAgent::new(41, &pats, &cfg, &mut r).unwrap();
        let whole = agent.targets(&b, None).unwrap();
        for split in [0, 1, 7, 19, 20] {
            let mut y = agent.targets_of(&b, 0..split, None).unwrap();
            y.extend(agent.targets_of(&b, split..n, None).unwrap());
            assert_eq!(
                y.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                whole.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                "split {split}"
            );
        }
    }

    #[test]
    fn the_split_moves_a_state_toward_the_side_that_finished_first() {
        // The pool took 4 ms for 40 states (0.1 ms each): the caller, 1 ms faster, takes one more.
        assert_eq!(rebalanced(24, 64, 3.0e-3, 4.0e-3), 25);
        assert_eq!(rebalanced(24, 64, 5.0e-3, 4.0e-3), 23);
        // Within a state's worth: kept.
        assert_eq!(rebalanced(24, 64, 3.95e-3, 4.0e-3), 24);
        // At the ends.
        assert_eq!(rebalanced(0, 64, 9.0e-3, 1.0e-3), 0);
        assert_eq!(rebalanced(64, 64, 0.0, 1.0e-3), 64);
    }
}
