//! Bootstrapped heads (`ddpg.heads`, THU-JGeek's double bootstrapped DDPG): head 0 is the
//! agent's own networks, heads 1.. single-head agents of their own; the ensemble acts by the
//! heads' summed Q.

use super::{Agent, Losses};
use crate::env::MirrorMap;
use crate::run::Batch;
use crate::util::Rng;
use anyhow::Result;

impl Agent {
    /// Bootstrapped heads (`heads`; 1 for DDPG).
    pub fn head_count(&self) -> usize {
        1 + self.extra_heads.len()
    }

    /// The agent holding head `k`'s networks in its `actor` and `critic` (head 0: this agent,
    /// whose `act` and `q` are the ensemble's).
    pub fn head(&self, k: usize) -> &Agent {
        if k == 0 { self } else { &self.extra_heads[k - 1] }
    }

    fn head_mut(&mut self, k: usize) -> &mut Agent {
        if k == 0 { self } else { &mut self.extra_heads[k - 1] }
    }

    /// THU-JGeek's ensemble action: every head proposes `mu_k(s)`, every head's critic values
    /// every proposal, and the proposal with the largest sum `sum_i Q_i(s, mu_k(s))` wins
    /// (the first on a tie). With `binary_actions` the critics value each proposal binarized,
    /// as it would run. Returns the winner's index and the raw proposals `[heads, act]`.
    pub fn ensemble_choice(&self, obs: &[f32]) -> Result<(usize, Vec<f32>)> {
        let k = self.head_count();
        let mut proposals = Vec::with_capacity(k * self.act_dim);
        for h in 0..k {
            proposals.extend(self.head(h).actor.forward_row(obs)?);
        }
        let mut rows = Vec::with_capacity(k * (self.obs_dim + self.act_dim));
        for a in proposals.chunks(self.act_dim) {
            rows.extend_from_slice(obs);
            if self.cfg.binary_actions {
                rows.extend(self.binarize(a));
            } else {
                rows.extend_from_slice(a);
            }
        }
        let mut sums = vec![0.0f32; k];
        for h in 0..k {
            let q = self.head(h).critic.forward_rows(&rows, k)?;
            sums.iter_mut().zip(&q).for_each(|(s, q)| *s += q);
        }
        Ok((crate::util::argmax(&sums), proposals))
    }

    /// [`Self::update`] of head `k` alone (a bootstrapped head's batch carries its mask as
    /// the rows' weights).
    pub fn update_head(&mut self, k: usize, batch: &Batch, mirror: Option<&MirrorMap>, rng: &mut Rng) -> Result<Losses> {
        self.head_mut(k).update(batch, mirror, rng)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ddpg::DdpgConfig;
    use crate::ddpg::agent::tests::unit_box;
    use crate::util::rng;
    use rand::Rng as _;

    #[test]
    fn the_ensemble_executes_the_proposal_the_heads_value_most() {
        let cfg = DdpgConfig {
            heads: 4,
            ..DdpgConfig::default()
        };
        let agent = Agent::new(49, &unit_box(), &cfg, &mut rng(1, 0)).unwrap();
        assert_eq!(agent.head_count(), 4);
        let single = Agent::new(49, &unit_box(), &DdpgConfig::default(), &mut rng(1, 0)).unwrap();
        let mut r = rng(5, 0);
        let mut winners = std::collections::BTreeSet::new();
        for _ in 0..200 {
            let obs: Vec<f32> = (0..49).map(|_| r.random_range(-3.0..3.0)).collect();
            // Head 0 is the one-head agent of the same seed.
            assert_eq!(agent.head(0).actor.forward_row(&obs).unwrap(), single.act(&obs).unwrap());
            let proposals: Vec<Vec<f32>> = (0..4).map(|k| agent.head(k).actor.forward_row(&obs).unwrap()).collect();
            // Head i's own critic (head 0's `q` is the ensemble's mean).
            let qi = |i: usize, a: &[f32]| agent.head(i).critic.forward_row(&[obs.as_slice(), a].concat()).unwrap()[0];
            let sums: Vec<f32> = proposals.iter().map(|a| (0..4).map(|i| qi(i, a)).sum()).collect();
            let best = crate::util::argmax(&sums);
            winners.insert(best);
            let (k, _) = agent.ensemble_choice(&obs).unwrap();
            assert_eq!(k, best);
            assert_eq!(agent.act(&obs).unwrap(), proposals[best]);
            let mean = (0..4).map(|i| qi(i, &proposals[0])).sum::<f32>() / 4.0;
            assert!((agent.q(&obs, &proposals[0]).unwrap() - mean).abs() < 1e-6);
        }
        assert!(winners.len() > 1, "one head won every state: {winners:?}");
        // Every head saved and loaded back: the same actions.
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("m.safetensors");
        agent.save(&file).unwrap();
        let mut back = Agent::new(49, &unit_box(), &cfg, &mut rng(9, 0)).unwrap();
        back.load(&file, true).unwrap();
        let obs: Vec<f32> = (0..49).map(|i| (i as f32 * 0.37).sin()).collect();
        assert_eq!(back.act(&obs).unwrap(), agent.act(&obs).unwrap());
        // Fewer heads in the file than the config asks for: an error naming the head.
        let six = DdpgConfig { heads: 6, ..cfg };
        let err = Agent::new(49, &unit_box(), &six, &mut rng(1, 0))
            .unwrap()
            .load(&file, false)
            .unwrap_err()
            .to_string();
        assert!(err.contains("head 4") && err.contains("ddpg.heads = 6"), "{err}");
    }
}
