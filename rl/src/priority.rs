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
//! `start_update` delays the prioritized draws: before it the replay samples
//! uniformly while it already keeps the priorities. It was built because
//! prioritized draws from the start slowed the first learning on Scene 2 and held
//! the success rate once it was reached; switching late did not combine the two
//! (docs/results.md, "Prioritized replay").
//!
//! What is deliberately absent: priorities are not saved with a replay; a restored
//! replay gives every restored row the largest priority, as new rows get, so a
//! resumed prioritized run continues with the same transitions but not the same
//! draws, and counts `start_update` again from its own first update.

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
    /// Draws before this many updates are uniform (unweighted) while the
    /// priorities are already kept; prioritized draws, and β's schedule, start
    /// here. 0: prioritized from the first update.
    pub start_update: u64,
}

impl Default for PriorityConfig {
    fn default() -> Self {
        Self { alpha: 0.0, beta_start: 0.4, beta_updates: 100_000, epsilon: 1e-6, start_update: 0 }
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

/// Children per node of [`SumTree`]: eight `f64` are one 64-byte cache line, so a
/// draw from a million leaves reads seven lines instead of twenty binary levels'
/// scattered nodes.
const FANOUT: usize = 8;

/// A sum tree over `capacity` leaves: set a leaf and find the leaf at a prefix sum
/// of the leaf values, both in `O(log capacity)`. Each node has [`FANOUT`] children
/// stored side by side. Sums are `f64` and every node is recomputed from its
/// children, so no drift accumulates over many sets.
#[derive(Debug, Clone)]
pub struct SumTree {
    /// `levels[0]` the leaves, `levels[l][k]` the sum of `levels[l − 1][8k..8k + 8]`;
    /// every level padded to a multiple of [`FANOUT`], the last one a single group.
    levels: Vec<Vec<f64>>,
}

impl SumTree {
    pub fn new(capacity: usize) -> Self {
        let mut levels = Vec::new();
        let mut n = capacity.max(1);
        loop {
            let groups = n.div_ceil(FANOUT);
            levels.push(vec![0.0; groups * FANOUT]);
            if groups == 1 {
                break;
            }
            n = groups;
        }
        Self { levels }
    }

    pub fn total(&self) -> f64 {
        self.levels.last().expect("at least one level").iter().sum()
    }

    pub fn get(&self, i: usize) -> f64 {
        self.levels[0][i]
    }

    pub fn set(&mut self, i: usize, value: f64) {
        self.levels[0][i] = value;
        let mut k = i;
        for l in 1..self.levels.len() {
            k /= FANOUT;
            let (below, above) = self.levels.split_at_mut(l);
            let children = &below[l - 1][k * FANOUT..(k + 1) * FANOUT];
            above[0][k] = children.iter().sum();
        }
    }

    /// The leaf `i` with `Σ_{j<i} v_j <= u < Σ_{j<=i} v_j`, for `u` in `[0, total)`;
    /// a `u` at or past the total (rounding) gives the last leaf of positive value
    /// on that path.
    pub fn find(&self, u: f64) -> usize {
        let (mut u, mut leaf) = ([u], [0]);
        self.find_many(&mut u, &mut leaf);
        leaf[0]
    }

    /// [`SumTree::find`] for every `u[r]` into `leaf[r]` (`u` is used up), level
    /// by level: the draws' loads at one level are independent, so their cache
    /// misses overlap instead of queueing one draw's seven behind another's.
    pub fn find_many(&self, u: &mut [f64], leaf: &mut [usize]) {
        leaf.fill(0);
        for level in self.levels.iter().rev() {
            for (u, group) in u.iter_mut().zip(leaf.iter_mut()) {
                let children = &level[*group * FANOUT..(*group + 1) * FANOUT];
                let mut pick = 0;
                for (k, &v) in children.iter().enumerate() {
                    if v > 0.0 {
                        pick = k;
                        if *u < v {
                            break;
                        }
                        *u -= v;
                    }
                }
                *group = *group * FANOUT + pick;
            }
        }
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
    /// Prioritized batches drawn, for β's schedule.
    draws: u64,
    /// Uniform draws left before the prioritized ones (`start_update`).
    uniform_left: u64,
    /// The draws' prefix sums (scratch, batch-sized after the first draw).
    prefix: Vec<f64>,
}

impl Priorities {
    pub fn new(capacity: usize, cfg: PriorityConfig) -> Self {
        Self {
            cfg,
            tree: SumTree::new(capacity),
            max_priority: 1.0,
            draws: 0,
            uniform_left: cfg.start_update,
            prefix: Vec::new(),
        }
    }

    /// β for the next batch.
    pub fn beta(&self) -> f64 {
        let f = (self.draws as f64 / self.cfg.beta_updates as f64).min(1.0);
        self.cfg.beta_start + (1.0 - self.cfg.beta_start) * f
    }

    /// Whether the next batch is drawn by priority (else uniformly: before
    /// `start_update`); counts it.
    pub fn next_draw_prioritized(&mut self) -> bool {
        if self.uniform_left > 0 {
            self.uniform_left -= 1;
            return false;
        }
        true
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
        self.prefix.resize(slots.len(), 0.0);
        for (r, u) in self.prefix.iter_mut().enumerate() {
            *u = ((r as f64 + rng.random::<f64>()) * segment).min(total);
        }
        self.tree.find_many(&mut self.prefix, slots);
        let mut max_w = 0.0f64;
        for (slot, w) in slots.iter_mut().zip(weights.iter_mut()) {
            let i = (*slot).min(len - 1);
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

    /// `p_i^α` of a slot (what the tests read back; draws read the tree).
    #[cfg(test)]
    fn get(&self, slot: usize) -> f64 {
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
        let cfg = PriorityConfig { alpha: 0.6, beta_updates: 10, ..PriorityConfig::default() };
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
