//! Prioritized experience replay, the proportional variant of Schaul, Quan, Antonoglou
//! and Silver, "Prioritized Experience Replay" (ICLR 2016): transition `i` is drawn
//! with probability `P(i) = p_i^α / Σ_k p_k^α` (their eq. 1), `p_i = |δ_i| + ε` the
//! magnitude of its last TD error, and its loss term is weighted by the importance
//! weight `w_i = (N·P(i))^−β` (their eq. 2 and Algorithm 1), normalised by the
//! batch's largest weight (as Dopamine's prioritized replay does) so that weights
//! only ever scale updates down. β is annealed linearly from `beta_start` to 1 over
//! `beta_updates` updates: the bias of non-uniform sampling matters most at the end
//! of training.
//!
//! How it fits: [`crate::replay::Replay`] owns a [`Priorities`] when `alpha > 0`.
//! A new transition gets the largest priority seen so far (so it is sampled at
//! least once soon), [`crate::replay::Replay::sample`] draws the batch stratified
//! over `B` equal segments of the priority mass and fills the batch's weights and
//! slots, the agent's update weighs its critic loss and reports `|δ|` per row
//! ([`crate::agent::Agent::td_errors`]), and the owner of the replay hands those back
//! to [`crate::replay::Replay::update_priorities`]. With `alpha = 0` none of this
//! exists: the replay samples uniformly, bit for bit as without prioritization.
//!
//! What is deliberately absent: priorities are not saved with a replay; a restored
//! replay gives every restored row the largest priority, as new rows get, so a
//! resumed prioritized run continues with the same transitions but not the same
//! draws.

use rand::Rng;
use roam_config_core::check::{at_least, ensure, positive};
use roam_config_core::{ConfigError, KeyPath, Validate};
use serde::{Deserialize, Serialize};

/// `[replay.priority]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PriorityConfig {
    /// α of `P(i) ∝ p_i^α`, in [0, 1]: 0 samples uniformly (no prioritization),
    /// 1 fully proportionally to `|δ|`. Schaul et al. used 0.6.
    pub alpha: f64,
    /// β of the importance weights at the first update, in [0, 1]; annealed
    /// linearly to 1. Schaul et al. used 0.4.
    pub beta_start: f64,
    /// Updates over which β reaches 1 (>= 1).
    pub beta_updates: u64,
    /// ε of `p_i = |δ_i| + ε` (> 0): no transition's probability falls to 0.
    pub epsilon: f64,
}

impl Default for PriorityConfig {
    fn default() -> Self {
        Self { alpha: 0.0, beta_start: 0.4, beta_updates: 100_000, epsilon: 1e-6 }
    }
}

impl PriorityConfig {
    /// Whether sampling is prioritized at all.
    pub fn enabled(&self) -> bool {
        self.alpha > 0.0
    }
}

impl Validate for PriorityConfig {
    fn validate(&self, at: &KeyPath) -> Result<(), ConfigError> {
        let unit = |v: f64| (0.0..=1.0).contains(&v);
        ensure(unit(self.alpha), at, "alpha", self.alpha, "in [0, 1] (0: uniform sampling)")?;
        ensure(unit(self.beta_start), at, "beta_start", self.beta_start, "in [0, 1]")?;
        at_least(at, "beta_updates", self.beta_updates, 1)?;
        positive(at, "epsilon", self.epsilon)
    }
}

/// A sum tree over `capacity` leaves: set a leaf and find the leaf at a prefix sum
/// of the leaf values, both in `O(log capacity)`. Sums are `f64` and every inner
/// node is recomputed from its children, so no drift accumulates over many sets.
#[derive(Debug, Clone)]
pub struct SumTree {
    /// Leaves: a power of two >= capacity.
    leaves: usize,
    /// `node[1]` is the root, `node[leaves + i]` leaf `i`; `node[0]` is unused.
    node: Vec<f64>,
}

impl SumTree {
    pub fn new(capacity: usize) -> Self {
        let leaves = capacity.max(1).next_power_of_two();
        Self { leaves, node: vec![0.0; 2 * leaves] }
    }

    pub fn total(&self) -> f64 {
        self.node[1]
    }

    pub fn get(&self, i: usize) -> f64 {
        self.node[self.leaves + i]
    }

    pub fn set(&mut self, i: usize, value: f64) {
        let mut k = self.leaves + i;
        self.node[k] = value;
        while k > 1 {
            k /= 2;
            self.node[k] = self.node[2 * k] + self.node[2 * k + 1];
        }
    }

    /// The leaf `i` with `Σ_{j<i} v_j <= u < Σ_{j<=i} v_j`, for `u` in `[0, total)`;
    /// a `u` at or past the total (rounding) gives the last leaf of positive value
    /// on that path.
    pub fn find(&self, mut u: f64) -> usize {
        let mut k = 1;
        while k < self.leaves {
            let left = self.node[2 * k];
            if u < left || self.node[2 * k + 1] <= 0.0 {
                k *= 2;
            } else {
                u -= left;
                k = 2 * k + 1;
            }
        }
        k - self.leaves
    }
}

/// The priorities of a replay's slots and the sampling they drive.
#[derive(Debug, Clone)]
pub struct Priorities {
    cfg: PriorityConfig,
    /// `p_i^α` per slot.
    tree: SumTree,
    /// The largest `p = |δ| + ε` seen; new transitions get it. Starts at 1.
    max_priority: f64,
    /// Batches drawn, for β's schedule.
    draws: u64,
}

impl Priorities {
    pub fn new(capacity: usize, cfg: PriorityConfig) -> Self {
        Self { cfg, tree: SumTree::new(capacity), max_priority: 1.0, draws: 0 }
    }

    /// β for the next batch.
    pub fn beta(&self) -> f64 {
        let f = (self.draws as f64 / self.cfg.beta_updates as f64).min(1.0);
        self.cfg.beta_start + (1.0 - self.cfg.beta_start) * f
    }

    /// A transition was written into `slot`: it gets the largest priority.
    pub fn on_insert(&mut self, slot: usize) {
        self.tree.set(slot, self.max_priority.powf(self.cfg.alpha));
    }

    /// Draws `slots.len()` slots of the first `len` (all with positive priority),
    /// one uniformly within each of as many equal segments of the priority mass,
    /// and their normalised importance weights into `weights`.
    pub fn draw(&mut self, rng: &mut impl Rng, len: usize, slots: &mut [usize], weights: &mut [f32]) {
        let beta = self.beta();
        self.draws += 1;
        let total = self.tree.total();
        let segment = total / slots.len() as f64;
        let mut max_w = 0.0f64;
        for (r, (slot, w)) in slots.iter_mut().zip(weights.iter_mut()).enumerate() {
            let u = (r as f64 + rng.random::<f64>()) * segment;
            let i = self.tree.find(u.min(total)).min(len - 1);
            *slot = i;
            // P(i) = p_i^α / Σ p^α; w_i = (N·P(i))^−β.
            let wi = (len as f64 * self.tree.get(i) / total).powf(-beta);
            max_w = max_w.max(wi);
            *w = wi as f32;
        }
        let inv = if max_w > 0.0 && max_w.is_finite() { 1.0 / max_w } else { 0.0 };
        for w in weights.iter_mut() {
            *w = if inv > 0.0 { (*w as f64 * inv) as f32 } else { 1.0 };
        }
    }

    /// The new `|δ|` of sampled slots: `p = |δ| + ε`. A non-finite `|δ|` (a
    /// diverging update, which the learner's guard handles) leaves its slot as it was.
    pub fn update(&mut self, slots: &[usize], td_abs: &[f32]) {
        for (&i, &d) in slots.iter().zip(td_abs) {
            if !d.is_finite() {
                continue;
            }
            let p = d.abs() as f64 + self.cfg.epsilon;
            self.max_priority = self.max_priority.max(p);
            self.tree.set(i, p.powf(self.cfg.alpha));
        }
    }

    /// `p_i^α` of a slot.
    pub fn get(&self, slot: usize) -> f64 {
        self.tree.get(slot)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn sum_tree_finds_prefix_sums_and_survives_rounding() {
        let mut t = SumTree::new(5);
        for (i, v) in [1.0, 0.0, 2.0, 3.0, 0.5].into_iter().enumerate() {
            t.set(i, v);
        }
        assert_eq!(t.total(), 6.5);
        let cases = [(0.0, 0), (0.99, 0), (1.0, 2), (2.99, 2), (3.0, 3), (5.99, 3), (6.0, 4), (6.49, 4)];
        for (u, want) in cases {
            assert_eq!(t.find(u), want, "u = {u}");
        }
        assert_eq!(t.find(6.5), 4, "at the total: the last positive leaf, not an empty one");
        assert_eq!(t.find(100.0), 4);
        t.set(3, 0.0);
        assert_eq!(t.total(), 3.5);
        assert_eq!(t.find(3.0), 4);
    }

    #[test]
    fn draws_follow_the_priorities_and_weights_undo_them() {
        let cfg = PriorityConfig { alpha: 1.0, beta_start: 1.0, ..PriorityConfig::default() };
        let mut p = Priorities::new(4, cfg);
        for i in 0..4 {
            p.on_insert(i);
        }
        // |δ| 1, 2, 3, 4 (ε aside): P = 0.1, 0.2, 0.3, 0.4.
        p.update(&[0, 1, 2, 3], &[1.0, 2.0, 3.0, 4.0]);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (mut slots, mut w) = (vec![0; 100], vec![0.0; 100]);
        let mut counts = [0usize; 4];
        for _ in 0..200 {
            p.draw(&mut rng, 4, &mut slots, &mut w);
            for (&s, &wi) in slots.iter().zip(&w) {
                counts[s] += 1;
                // β = 1: w ∝ 1/P, normalised by the largest (slot 0's).
                assert!((wi as f64 - 1.0 / (s as f64 + 1.0)).abs() < 1e-5, "slot {s}: {wi}");
            }
        }
        let n = 20_000.0;
        for (i, c) in counts.iter().enumerate() {
            let want = (i + 1) as f64 / 10.0;
            assert!((*c as f64 / n - want).abs() < 0.01, "slot {i}: {c}");
        }
        // A new transition gets the largest priority seen (4 + ε).
        let mut q = Priorities::new(8, cfg);
        q.update(&[0], &[4.0]);
        q.on_insert(5);
        assert!((q.get(5) - 4.0).abs() < 1e-5);
        // A NaN leaves the slot alone.
        q.update(&[5], &[f32::NAN]);
        assert!((q.get(5) - 4.0).abs() < 1e-5);
    }

    #[test]
    fn beta_anneals_to_one() {
        let cfg = PriorityConfig { alpha: 0.6, beta_start: 0.4, beta_updates: 10, epsilon: 1e-6 };
        let mut p = Priorities::new(2, cfg);
        p.on_insert(0);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let (mut s, mut w) = ([0usize; 1], [0.0f32; 1]);
        assert!((p.beta() - 0.4).abs() < 1e-12);
        for _ in 0..5 {
            p.draw(&mut rng, 1, &mut s, &mut w);
        }
        assert!((p.beta() - 0.7).abs() < 1e-12);
        for _ in 0..20 {
            p.draw(&mut rng, 1, &mut s, &mut w);
        }
        assert_eq!(p.beta(), 1.0);
    }

    #[test]
    fn bad_settings_name_their_key() {
        let at = KeyPath::new("replay.priority");
        PriorityConfig::default().validate(&at).unwrap();
        let e = PriorityConfig { alpha: 1.5, ..PriorityConfig::default() }.validate(&at).unwrap_err();
        assert!(e.to_string().contains("`replay.priority.alpha` = 1.5"), "{e}");
        let e = PriorityConfig { epsilon: 0.0, ..PriorityConfig::default() }.validate(&at).unwrap_err();
        assert!(e.to_string().contains("`replay.priority.epsilon` = 0"), "{e}");
        let e = PriorityConfig { beta_updates: 0, ..PriorityConfig::default() }.validate(&at).unwrap_err();
        assert!(e.to_string().contains("`replay.priority.beta_updates` = 0"), "{e}");
    }
}
