//! PPO's rollout and advantages (steps 1 and 2 of [`super::train`]'s loop): `num_steps`
//! steps of every env with the sampled policy, the episodes they finish logged, then GAE and
//! the mirror images.

use super::CSV_HEADER;
use super::agent::PpoAgent;
use super::state::{EnvState, Rollout, Run, Samples, mean};
use crate::env::ActionSpace;
use anyhow::Result;
use candle_core::{Device, Tensor};

use std::io::Write as _;

impl Run<'_> {
    /// Step 1: `num_steps` steps of every env from `obs` (left at the observations the
    /// next rollout starts from); a finished episode is logged.
    pub(super) fn rollout(&mut self, obs: &mut Vec<f32>) -> Result<Rollout> {
        let p = &self.cfg.ppo;
        let (n, t_len, obs_dim, aw, gamma) = (p.num_envs, p.num_steps, self.obs_dim, self.aw, p.gamma);
        let b = n * t_len;
        let mut r = Rollout {
            obs: Vec::with_capacity(b * obs_dim),
            raw: Vec::with_capacity(b * obs_dim),
            act: Vec::with_capacity(b * aw),
            logp: Vec::with_capacity(b),
            val: Vec::with_capacity(b),
            rew: Vec::with_capacity(b),
            done: Vec::with_capacity(b),
        };
        let agent = &self.agent;
        let log_std = agent.log_std()?;
        for _ in 0..t_len {
            let agent = &self.agent;
            let x = agent.normalise(obs);
            let (out, values) = agent.outputs_values(&x, n)?;
            let outs = out.len() / n;
            let acts: Vec<Vec<f32>> = (0..n)
                .map(|i| agent.head.sample(&out[i * outs..(i + 1) * outs], &log_std, &mut self.st.rng))
                .collect();
            let flat_acts: Vec<f32> = acts.iter().flatten().copied().collect();
            let (lp, _) = agent.head.log_prob_entropy(
                &Tensor::from_slice(&out, (n, outs), &Device::Cpu)?,
                &Tensor::from_slice(&flat_acts, (n, aw), &Device::Cpu)?,
                agent_log_std(agent)?.as_ref(),
            )?;
            let env_acts: Vec<f32> = acts.iter().flat_map(|a| agent.head.env_action(a, &self.space)).collect();
            let (next, outcomes) = self.vec.step(&env_acts)?;
            r.obs.extend_from_slice(&x);
            r.raw.extend_from_slice(obs);
            r.act.extend_from_slice(&flat_acts);
            r.logp.extend(lp.to_vec1::<f32>()?);
            r.val.extend_from_slice(&values);
            r.done.extend(self.st.next_done.iter().map(|&d| f32::from(d)));
            // Rewards: the true reward plus shaping, scaled, then a truncation's bootstrap.
            let raw: Vec<f64> = outcomes.iter().map(|o| o.reward + o.shaping).collect();
            let dones: Vec<bool> = outcomes.iter().map(|o| o.terminated || o.truncated).collect();
            let mut rewards = match &mut self.st.reward_norm {
                Some(rn) => rn.scale(&raw, &dones, gamma, p.clip_reward),
                None => raw,
            };
            for (i, o) in outcomes.iter().enumerate() {
                if o.truncated
                    && !o.terminated
                    && let Some(f) = &o.final_obs
                {
                    let v = agent.values(&agent.normalise(f), 1)?[0];
                    rewards[i] += gamma * f64::from(v);
                }
            }
            r.rew.extend(rewards.iter().map(|&r| r as f32));
            self.st.step += n as u64;
            self.end_episodes(&outcomes, &dones, &env_acts)?;
            self.st.next_done = dones;
            *obs = next;
            if let Some(nrm) = &mut self.agent.obs_norm {
                nrm.update(obs);
            }
        }
        Ok(r)
    }

    /// Count a step for every env: a finished episode gets its `train.csv` row, an unfinished
    /// one keeps the action (a resume replays it).
    fn end_episodes(&mut self, outcomes: &[crate::env::vector::Outcome], dones: &[bool], env_acts: &[f32]) -> Result<()> {
        let width = space_width(&self.space);
        for (i, o) in outcomes.iter().enumerate() {
            let e = &mut self.st.envs[i];
            e.ret += o.reward;
            e.len += 1;
            if dones[i] {
                self.st.episode += 1;
                let sps = (self.st.step - self.step0) as f64 / self.t0.elapsed().as_secs_f64().max(1e-9);
                let distance = if self.cfg.env == "runner" {
                    format!("{:.4}", o.distance)
                } else {
                    String::new()
                };
                let row = format!(
                    "{},{},{:.6},{},{},{},{distance},{sps:.1}",
                    self.st.step,
                    self.st.episode,
                    e.ret,
                    e.len,
                    u8::from(o.terminated),
                    u8::from(!o.terminated)
                );
                writeln!(self.csv, "{row}")?;
                self.events.train_row(CSV_HEADER, &row)?;
                self.st.csv_rows += 1;
                self.recent.push(e.ret);
                if self.recent.len() > 10 {
                    self.recent.remove(0);
                }
                *e = EnvState {
                    episode: e.episode + 1,
                    ..EnvState::default()
                };
            } else {
                e.actions.push(env_acts[i * width..(i + 1) * width].to_vec());
            }
        }
        Ok(())
    }

    /// Step 2: advantages (GAE), bootstrapped from the value of `next_obs` (where the next
    /// rollout starts), returns, and with `mirror` the mirror images.
    pub(super) fn advantages(&self, r: Rollout, next_obs: &[f32]) -> Result<Samples> {
        let p = &self.cfg.ppo;
        let (n, t_len, gamma, lam) = (p.num_envs, p.num_steps, p.gamma, p.gae_lambda);
        let b = n * t_len;
        let agent = &self.agent;
        let next_values = agent.values(&agent.normalise(next_obs), n)?;
        let mut adv = vec![0.0f32; b];
        let mut last = vec![0.0f32; n];
        for t in (0..t_len).rev() {
            for i in 0..n {
                let k = t * n + i;
                let (next_nonterminal, next_value) = if t == t_len - 1 {
                    (1.0 - f32::from(self.st.next_done[i]), next_values[i])
                } else {
                    (1.0 - r.done[k + n], r.val[k + n])
                };
                let delta = r.rew[k] + gamma as f32 * next_value * next_nonterminal - r.val[k];
                last[i] = delta + (gamma * lam) as f32 * next_nonterminal * last[i];
                adv[k] = last[i];
            }
        }
        let ret: Vec<f32> = adv.iter().zip(&r.val).map(|(a, v)| a + v).collect();
        let explained_variance = {
            let y: Vec<f64> = ret.iter().map(|&r| f64::from(r)).collect();
            let resid: Vec<f64> = y.iter().zip(&r.val).map(|(r, &v)| r - f64::from(v)).collect();
            let var = |v: &[f64]| {
                let m = mean(v);
                mean(&v.iter().map(|x| (x - m).powi(2)).collect::<Vec<_>>())
            };
            let vy = var(&y);
            if vy == 0.0 { f64::NAN } else { 1.0 - var(&resid) / vy }
        };
        let mut s = Samples {
            obs: r.obs,
            act: r.act,
            logp: r.logp,
            val: r.val,
            adv,
            ret,
            explained_variance,
        };
        // Mirror images: the mirrored state (normalised as the env's own would be) and
        // action, the same advantage and return, the rollout policy's value there, and as the
        // behaviour log-probability the original's: the mirrored action was drawn with the
        // original's probability, so the ratio importance-weights it (an unlikely mirror image
        // of an asymmetric policy is clipped away instead of learned from as if sampled).
        if let Some(m) = &self.mirror {
            let raw_m: Vec<f32> = r.raw.chunks(self.obs_dim).flat_map(|o| m.obs(o)).collect();
            let x_m = agent.normalise(&raw_m);
            let act_m: Vec<f32> = s.act.chunks(self.aw).flat_map(|a| m.act(a)).collect();
            let val_m = agent.values(&x_m, b)?;
            s.obs.extend(x_m);
            s.act.extend(act_m);
            s.logp.extend_from_within(..);
            s.val.extend(val_m);
            s.adv.extend_from_within(..);
            s.ret.extend_from_within(..);
        }
        Ok(s)
    }
}

/// The env's action width (1 for a discrete env).
fn space_width(space: &ActionSpace) -> usize {
    match space {
        ActionSpace::Discrete(_) => 1,
        ActionSpace::Box { low, .. } => low.len(),
    }
}

/// The Gaussian's log std as a `[1, d]` tensor off the tape.
fn agent_log_std(agent: &PpoAgent) -> Result<Option<Tensor>> {
    let ls = agent.log_std()?;
    Ok((!ls.is_empty())
        .then(|| Tensor::from_vec(ls.clone(), (1, ls.len()), &Device::Cpu))
        .transpose()?)
}
