//! The agent's model file: every network, target and optimizer state of every head in one
//! safetensors file (bootstrapped heads 1.. under `head{k}.`).

use super::Agent;
use crate::nn::io::{load_tensors, save_tensors};
use crate::nn::trio::{counter_tensor, load_trio, read_counter, trio_tensors};
use anyhow::{Result, bail};
use candle_core::Tensor;
use std::collections::HashMap;
use std::path::Path;

impl Agent {
    /// Save networks and optimizer state to one safetensors file (atomically); bootstrapped
    /// heads 1.. under `head{k}.`.
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut m = self.tensor_map()?;
        for (i, h) in self.extra_heads.iter().enumerate() {
            for (name, t) in h.tensor_map()? {
                m.insert(format!("head{}.{name}", i + 1), t);
            }
        }
        save_tensors(&m, path)
    }

    /// One head's networks and optimizer state by name (as [`Self::save`] writes head 0's).
    fn tensor_map(&self) -> Result<HashMap<String, Tensor>> {
        let mut m: HashMap<String, Tensor> = HashMap::new();
        m.extend(trio_tensors("actor", &self.actor, &self.actor_target, &self.actor_opt)?);
        m.extend(trio_tensors("critic", &self.critic, &self.critic_target, &self.critic_opt)?);
        if let Some((c2, t2, opt)) = &self.twin {
            m.extend(trio_tensors("critic2", c2, t2, opt)?);
        }
        m.insert("updates".into(), counter_tensor(self.updates)?);
        Ok(m)
    }

    /// Load a checkpoint into this agent; missing tensors and shape mismatches are errors that
    /// name the file and tensor.
    pub fn load(&mut self, path: &Path, with_optimizer: bool) -> Result<()> {
        let m = load_tensors(path)?;
        let src = path.display().to_string();
        self.load_map(&m, &src, with_optimizer)?;
        for (i, h) in self.extra_heads.iter_mut().enumerate() {
            let prefix = format!("head{}.", i + 1);
            let own: HashMap<String, Tensor> = m
                .iter()
                .filter_map(|(k, t)| k.strip_prefix(&prefix).map(|k| (k.to_string(), t.clone())))
                .collect();
            if own.is_empty() {
                bail!(
                    "{src}: no tensors of bootstrapped head {} (ddpg.heads = {}): the file holds fewer heads",
                    i + 1,
                    self.cfg.heads
                );
            }
            h.load_map(&own, &format!("{src} (head {})", i + 1), with_optimizer)?;
        }
        if self.extra_heads.is_empty() && m.keys().any(|k| k.starts_with("head1.")) {
            bail!("{src}: holds bootstrapped heads, but this agent has one (set ddpg.heads as its run did)");
        }
        Ok(())
    }

    /// Load one head's tensors from `m` (names as [`Self::tensor_map`] gives them).
    fn load_map(&mut self, m: &HashMap<String, Tensor>, src: &str, with_optimizer: bool) -> Result<()> {
        load_trio(
            "actor",
            (&self.actor, &self.actor_target, &mut self.actor_opt),
            m,
            src,
            with_optimizer,
        )?;
        load_trio(
            "critic",
            (&self.critic, &self.critic_target, &mut self.critic_opt),
            m,
            src,
            with_optimizer,
        )?;
        if let Some((c2, t2, opt)) = &mut self.twin {
            load_trio("critic2", (c2, t2, opt), m, src, with_optimizer)?;
        }
        if with_optimizer && let Some(u) = read_counter(m, "updates")? {
            self.updates = u;
        }
        Ok(())
    }
}
