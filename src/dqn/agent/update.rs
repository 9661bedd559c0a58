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
        let a_next = match next_labels {
            Some(l) => l.to_vec(),
            None => self.greedy(&b.next_obs, b.n, !self.cfg.double_dqn, None, None)?,
        };
        self.targets_at(b, &a_next)
    }

    /// The Bellman targets with the next actions `a_next` given.
    fn targets_at(&self, b: &Batch, a_next: &[usize]) -> Result<Vec<f32>> {
        let n = b.n;
        let q_next = self.q_at(&b.next_obs, n, true, a_next)?;
        Ok((0..n)
            .map(|i| {
                let disc = (1.0 - b.done[i]) * (self.cfg.gamma as f32).powi(b.act[2 * i + 1] as i32);
                b.rew[i] + disc * q_next[i]
            })
            .collect())
    }

    /// The update of [`Self::update_candle`] on plain arrays ([`crate::nn::dense`]): one
    /// critic pass over the TD rows and, with labels, the margin loss's two rows per state, one
    /// pass of the advantage network, gradients by hand, global-norm clipping, Adam in place.
    /// The same loss and gradients up to float rounding (not candle's bits).
    fn update_dense(&mut self, b: &Batch, labels: Option<&[usize]>, next_labels: Option<&[usize]>) -> Result<f32> {
        let (n, od) = (b.n, self.obs_dim);
        let margin = labels.filter(|_| self.cfg.margin_weight > 0.0);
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
        let (y, star) = match margin {
            Some(_) if cands.is_some() => (self.targets(b, next_labels)?, None),
            // Double DQN's next actions and the margin's maxima both use the online networks:
            // one pass over the next states and the batch states together.
            Some(l) if next_labels.is_none() && self.cfg.double_dqn => {
                let both = [b.next_obs.as_slice(), &b.obs].concat();
                let tags: Vec<usize> = std::iter::repeat_n(usize::MAX, n).chain(l.iter().copied()).collect();
                let u = match (self.advantage_weights(&b.next_obs, n, false)?, u_batch) {
                    (Some(next), Some(batch)) => Some([next.as_slice(), batch].concat()),
                    _ => None,
                };
                let picks = self.greedy(&both, 2 * n, false, Some((&tags, m)), u.as_deref())?;
                (self.targets_at(b, &picks[..n])?, Some(picks[n..].to_vec()))
            }
            Some(l) => (
                self.targets(b, next_labels)?,
                Some(self.greedy(&b.obs, n, false, Some((l, m)), u_batch)?),
            ),
            None => (self.targets(b, next_labels)?, None),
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
        // (rows of the candidates, row of the label) per state, the maximiser chosen below.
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
        let mut grads = with_params(&self.q, |p| shape.backward(p, &tape, &grad_q, None, true, None))?.params;
        let mut branch_grads = Vec::new();
        if let (Some(br), Some((bs, bt))) = (&self.branch, &branch) {
            // dL/du(s_i) = sum over state i's rows of dL/dQ * code(a).
            let mut gu = vec![0.0f32; n * ad];
            for (r, &(i, a)) in rows.iter().enumerate() {
                let u = &bt.out[i * ad..(i + 1) * ad];
                for ((g, c), &u) in gu[i * ad..(i + 1) * ad].iter_mut().zip(&br.codes_flat[a * ad..(a + 1) * ad]).zip(u) {
                    *g += grad_q[r] * br.grad(u, *c);
                }
            }
            branch_grads = with_params(&br.u, |p| bs.backward(p, bt, &gu, None, true, None))?.params;
        }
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
        self.opt.step_in_place(&self.q.vars(), &grads)?;
        if let Some(br) = &mut self.branch {
            br.opt.step_in_place(&br.u.vars(), &branch_grads)?;
        }
        self.lib.refresh(&self.q)?;
        self.updates += 1;
        Ok(loss as f32)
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
