//! The discretised action set of Double DQN: `bins` evenly spaced values in
//! `[-1, 1]` per action dimension, and the mapping between an action index and a
//! normalised action.
//!
//! Its own module because three parties use exactly the same mapping: the
//! `ddqn::Ddqn` agent, the `agent::Agent` interface (which hands
//! it to the service roles) and the roles themselves — the inference server answers
//! `action_of(argmax Q)` ([`ActionGrid::greedy`]), the actor draws ε-greedy indices,
//! and the learner refuses transitions whose action is not on the grid
//! ([`ActionGrid::exact_index`]). `ddqn` re-exports it.

/// The discretised action set: `bins` evenly spaced values in `[-1, 1]` per action
/// dimension, `bins^act_dim` actions, index `k` the mixed-radix number of the
/// per-dimension bin indices (dimension 0 least significant).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ActionGrid {
    bins: usize,
    act_dim: usize,
}

/// How far (absolute, normalised units) a received action may lie from its grid value
/// and still count as on the grid: far below the spacing `2 / (bins − 1)` ≥ 0.03 of
/// the largest allowed `bins` (64), above the rounding of anyone computing
/// `−1 + 2j/(bins − 1)` in f32 another way.
pub const GRID_TOLERANCE: f32 = 1e-5;

impl ActionGrid {
    /// Panics if `bins < 2` (the config layer validates it first).
    pub fn new(bins: usize, act_dim: usize) -> Self {
        assert!(bins >= 2, "DDQN needs at least 2 bins per action dimension");
        Self { bins, act_dim }
    }

    pub fn bins(&self) -> usize {
        self.bins
    }

    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// `bins^act_dim`: the Q-network's outputs.
    pub fn n_actions(&self) -> usize {
        self.bins.pow(self.act_dim as u32)
    }

    /// The normalised continuous action of discrete index `k` (`out.len() == act_dim`).
    pub fn action_of(&self, mut k: usize, out: &mut [f32]) {
        let n = self.bins;
        for o in out.iter_mut() {
            *o = -1.0 + 2.0 * (k % n) as f32 / (n - 1) as f32;
            k /= n;
        }
    }

    /// The discrete index of a normalised action (nearest bin per dimension).
    pub fn index_of(&self, a: &[f32]) -> usize {
        let n = self.bins;
        a.iter().rev().fold(0, |k, v| k * n + self.bin_of(*v))
    }

    fn bin_of(&self, v: f32) -> usize {
        let n = self.bins;
        (((v.clamp(-1.0, 1.0) + 1.0) * 0.5 * (n - 1) as f32).round() as usize).min(n - 1)
    }

    /// The index of `a` if every entry is one of the grid values (within
    /// [`GRID_TOLERANCE`]), else `None`: what the learner accepts from the wire.
    pub fn exact_index(&self, a: &[f32]) -> Option<usize> {
        if a.len() != self.act_dim {
            return None;
        }
        let n = self.bins;
        let mut k = 0;
        for v in a.iter().rev() {
            let j = self.bin_of(*v);
            let grid = -1.0 + 2.0 * j as f32 / (n - 1) as f32;
            let d = (v - grid).abs();
            if d.is_nan() || d > GRID_TOLERANCE {
                return None;
            }
            k = k * n + j;
        }
        Some(k)
    }

    /// The greedy action of one row of Q-values: writes `action_of(argmax q)` into
    /// `out` and returns the index.
    pub fn greedy(&self, q: &[f32], out: &mut [f32]) -> usize {
        let k = argmax(q);
        self.action_of(k, out);
        k
    }
}

/// The index of the largest entry (the first one on ties).
pub fn argmax(row: &[f32]) -> usize {
    let mut best = 0;
    for (i, v) in row.iter().enumerate() {
        if *v > row[best] {
            best = i;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_index_accepts_grid_values_only_and_greedy_maps_argmax() {
        let g = ActionGrid::new(5, 2);
        assert_eq!(g.n_actions(), 25);
        let mut a = [0.0; 2];
        for k in 0..25 {
            g.action_of(k, &mut a);
            assert_eq!(g.exact_index(&a), Some(k));
            // Within the tolerance still counts; well off the grid does not.
            assert_eq!(g.exact_index(&[a[0] + 0.5 * GRID_TOLERANCE, a[1]]), Some(k));
        }
        for off in [[0.25, 0.0], [0.0, -0.3], [0.5 + 1e-3, 1.0], [1.5, 0.0], [f32::NAN, 0.0]] {
            assert_eq!(g.exact_index(&off), None, "{off:?}");
        }
        assert_eq!(g.exact_index(&[0.0]), None, "wrong length");
        // Index 1 + 3·5 = 16 ↔ (bin 1, bin 3) = (-0.5, 0.5).
        let mut q = [0.0f32; 25];
        q[16] = 2.0;
        q[3] = 1.0;
        assert_eq!(g.greedy(&q, &mut a), 16);
        assert_eq!(a, [-0.5, 0.5]);
        // Ties go to the first index.
        assert_eq!(g.greedy(&[1.0; 25], &mut a), 0);
        assert_eq!(a, [-1.0, -1.0]);
    }
}
