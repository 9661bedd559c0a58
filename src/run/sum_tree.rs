//! A sum tree over non-negative weights: set one in O(log n), draw an index with probability
//! proportional to its weight in O(log n). Prioritized replay's index (Schaul et al. 2016).
//!
//! Every inner node is recomputed from its two children, never adjusted by a difference, so
//! the tree is a function of its leaves alone: one rebuilt from saved leaves has the same bits.

/// A complete binary tree of `f64` sums over `capacity` leaves (rounded up to a power of two).
#[derive(Debug, Clone, PartialEq)]
pub struct SumTree {
    leaves: usize,
    nodes: Vec<f64>,
}

impl SumTree {
    /// `capacity` leaves of weight 0.
    pub fn new(capacity: usize) -> Self {
        let leaves = capacity.max(1).next_power_of_two();
        Self {
            leaves,
            nodes: vec![0.0; 2 * leaves],
        }
    }

    /// Leaf `i`'s weight.
    pub fn get(&self, i: usize) -> f64 {
        self.nodes[self.leaves + i]
    }

    /// Set leaf `i` to `w` (>= 0, finite) and every sum above it.
    pub fn set(&mut self, i: usize, w: f64) {
        debug_assert!(w >= 0.0 && w.is_finite(), "weight {w}");
        let mut k = self.leaves + i;
        self.nodes[k] = w;
        while k > 1 {
            k /= 2;
            self.nodes[k] = self.nodes[2 * k] + self.nodes[2 * k + 1];
        }
    }

    /// The sum of every weight.
    pub fn total(&self) -> f64 {
        self.nodes[1]
    }

    /// The leaf where the running sum of weights passes `u` (in `[0, total)`), among the first
    /// `len` leaves: a draw of `u` uniform on `[0, total)` picks leaf `i` with probability
    /// `w_i / total`. Rounding never lands past `len` or on a leaf of weight 0 while a
    /// weighted one exists to its left.
    pub fn find(&self, mut u: f64, len: usize) -> usize {
        let mut k = 1;
        while k < self.leaves {
            let left = self.nodes[2 * k];
            if u < left || self.nodes[2 * k + 1] == 0.0 {
                k *= 2;
            } else {
                u -= left;
                k = 2 * k + 1;
            }
        }
        (k - self.leaves).min(len.saturating_sub(1))
    }
}

#[cfg(test)]
mod tests {
    use super::SumTree;

    #[test]
    fn draws_are_proportional_to_the_weights_and_a_rebuilt_tree_has_the_same_bits() {
        let mut t = SumTree::new(5);
        for (i, w) in [1.0, 0.0, 3.0, 0.5, 2.5].into_iter().enumerate() {
            t.set(i, w);
        }
        t.set(0, 2.0); // an update replaces, it does not add
        assert_eq!(t.total(), 8.0);
        // The running sums 2, 2, 5, 5.5, 8: each u lands on the leaf whose interval holds it.
        let picks: Vec<usize> = [0.0, 1.999, 2.0, 4.999, 5.0, 5.4, 5.5, 7.999]
            .iter()
            .map(|&u| t.find(u, 5))
            .collect();
        assert_eq!(picks, [0, 0, 2, 2, 3, 3, 4, 4]);
        assert_eq!(t.find(8.0, 5), 4, "u at the total stays inside the stored leaves");
        let mut rebuilt = SumTree::new(5);
        for i in [4, 2, 0, 3, 1] {
            rebuilt.set(i, t.get(i));
        }
        assert_eq!(rebuilt, t);
    }
}
