//! Belief updates with zero-probability pruning (paper §3.1.1, eqs. 14–17).
//!
//! * `ω(b)` (eq. 14): the states all of whose variable values have non-zero
//!   marginal probability under `b` — the Cartesian product of the per-variable
//!   supports, a superset of `b`'s support that a factored belief can enumerate
//!   without touching the rest of `S`.
//! * `ω'(b)` (eq. 15): next states reachable from some `s ∈ ω(b)` under `a` that
//!   can emit `z`. (The paper writes "∀ s ∈ ω(b)", but a next state reachable
//!   from *any* current state carries mass; ∃ is what the update needs.)
//! * `P(z|a,b)` (eq. 16) and `b'_fc` (eq. 17) sum over `ω(b)` and `ω'(b)` only.
//!
//! States outside `ω(b)` have `b(s) = 0` and states outside `ω'(b)` get
//! `b'(s') = 0`, so pruning changes the work, not the belief (tests check this
//! against the plain update over all of `S`).
//!
//! [`update_pruned`] takes and returns dense beliefs, so it still walks |S|-long
//! vectors; [`PrunedUpdater`] is the form that saves time: beliefs as sparse
//! `(state, probability)` lists, `ω(b)` enumerated from the support's marginals, and
//! one reusable scratch accumulator, so an update costs
//! `O(|ω(b)| · successors + |ω'(b)| log |ω'(b)|)` whatever |S| is, and allocates
//! nothing once its buffers have grown.

use super::Pomdp;

/// `P(X_i = x | b)` for every variable `i` and value `x`.
pub fn marginals(p: &Pomdp, b: &[f64]) -> Vec<Vec<f64>> {
    let mut m: Vec<Vec<f64>> = p.dims.iter().map(|d| vec![0.0; *d]).collect();
    for (s, bs) in b.iter().enumerate() {
        if *bs != 0.0 {
            for (i, v) in p.state_values(s).into_iter().enumerate() {
                m[i][v] += bs;
            }
        }
    }
    m
}

/// `ω(b)` of eq. 14, ascending.
pub fn omega(p: &Pomdp, b: &[f64]) -> Vec<usize> {
    let supports: Vec<Vec<usize>> =
        marginals(p, b).iter().map(|m| (0..m.len()).filter(|&x| m[x] != 0.0).collect()).collect();
    let mut states = vec![0usize];
    // Mixed radix, variable 0 fastest: build from the last variable down.
    for (i, sup) in supports.iter().enumerate().rev() {
        let d = p.dims[i];
        states = states.iter().flat_map(|&base| sup.iter().map(move |&x| base * d + x)).collect();
    }
    states.sort_unstable();
    states
}

/// `ω'(b)` of eq. 15 for action `a` and observation `z`, ascending.
pub fn omega_next(p: &Pomdp, omega_b: &[usize], a: usize, z: usize) -> Vec<usize> {
    let mut mark = vec![false; p.n_states];
    for &s in omega_b {
        for &(s2, _) in &p.trans[a][s] {
            if p.obs[a][(s2, z)] != 0.0 {
                mark[s2] = true;
            }
        }
    }
    (0..p.n_states).filter(|&s| mark[s]).collect()
}

/// The plain (unpruned) update: `b'(s') = η O(z|s',a) Σ_s T(s'|s,a) b(s)` over all
/// of `S`; returns `(b', P(z|a,b))`, or `None` when `P(z|a,b) = 0`.
pub fn update_exact(p: &Pomdp, b: &[f64], a: usize, z: usize) -> Option<(Vec<f64>, f64)> {
    let mut next = vec![0.0; p.n_states];
    for (row, bs) in p.trans[a].iter().zip(b) {
        for &(s2, t) in row {
            next[s2] += t * bs;
        }
    }
    for (s2, x) in next.iter_mut().enumerate() {
        *x *= p.obs[a][(s2, z)];
    }
    normalise(next)
}

/// Work counters of one pruned update.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PruneStats {
    /// `|ω(b)|`.
    pub omega: usize,
    /// `|ω'(b)|`.
    pub omega_next: usize,
}

/// Eq. 16: `P(z|a,b) = Σ_{s'∈ω'(b)} O(z|s',a) Σ_{s∈ω(b)} T(s'|s,a) b(s)`.
pub fn observation_probability(p: &Pomdp, b: &[f64], a: usize, z: usize) -> f64 {
    let w = omega(p, b);
    let pred = predict(p, b, &w, a);
    omega_next(p, &w, a, z).iter().map(|&s2| p.obs[a][(s2, z)] * pred[s2]).sum()
}

/// `Σ_{s∈ω(b)} T(s'|s,a) b(s)` for every `s'` (zero off the successors).
fn predict(p: &Pomdp, b: &[f64], omega_b: &[usize], a: usize) -> Vec<f64> {
    let mut pred = vec![0.0; p.n_states];
    for &s in omega_b {
        for &(s2, t) in &p.trans[a][s] {
            pred[s2] += t * b[s];
        }
    }
    pred
}

/// Eq. 17: `b'_fc(s') = η O(z|s',a) Σ_{s∈ω(b)} T(s'|s,a) b(s)` for `s' ∈ ω'(b)`
/// (zero elsewhere), with `η = 1 / P(z|a,b)` of eq. 16. Returns
/// `(b', P(z|a,b), stats)`, or `None` when `z` cannot be observed.
pub fn update_pruned(p: &Pomdp, b: &[f64], a: usize, z: usize) -> Option<(Vec<f64>, f64, PruneStats)> {
    let w = omega(p, b);
    let pred = predict(p, b, &w, a);
    let w2 = omega_next(p, &w, a, z);
    let mut next = vec![0.0; p.n_states];
    for &s2 in &w2 {
        next[s2] = p.obs[a][(s2, z)] * pred[s2];
    }
    let stats = PruneStats { omega: w.len(), omega_next: w2.len() };
    normalise(next).map(|(b, pz)| (b, pz, stats))
}

fn normalise(mut v: Vec<f64>) -> Option<(Vec<f64>, f64)> {
    let s: f64 = v.iter().sum();
    if s <= 0.0 {
        return None;
    }
    v.iter_mut().for_each(|x| *x /= s);
    Some((v, s))
}

/// A belief as its non-zero entries `(state, b(state))`, states ascending.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SparseBelief {
    pub entries: Vec<(usize, f64)>,
}

impl SparseBelief {
    /// The non-zero entries of a dense belief.
    pub fn from_dense(b: &[f64]) -> Self {
        SparseBelief { entries: b.iter().copied().enumerate().filter(|e| e.1 != 0.0).collect() }
    }

    /// The dense belief over `n` states.
    pub fn to_dense(&self, n: usize) -> Vec<f64> {
        let mut b = vec![0.0; n];
        for &(s, x) in &self.entries {
            b[s] = x;
        }
        b
    }

    fn get(&self, s: usize) -> f64 {
        self.entries.binary_search_by_key(&s, |e| e.0).map_or(0.0, |i| self.entries[i].1)
    }
}

/// Eqs. 14–17 on sparse beliefs with reusable scratch (module docs).
#[derive(Debug, Clone)]
pub struct PrunedUpdater {
    /// `Σ_{s∈ω(b)} T(s'|s,a) b(s)` per successor `s'`; zero outside `touched`.
    acc: Vec<f64>,
    /// Whether `s'` is in `touched` (cleared after each update).
    seen: Vec<bool>,
    touched: Vec<usize>,
    /// Per variable: the values with non-zero marginal (eq. 14's supports).
    supports: Vec<Vec<usize>>,
    value_seen: Vec<Vec<bool>>,
    omega: Vec<usize>,
    omega_scratch: Vec<usize>,
}

impl PrunedUpdater {
    pub fn new(p: &Pomdp) -> Self {
        PrunedUpdater {
            acc: vec![0.0; p.n_states],
            seen: vec![false; p.n_states],
            touched: Vec::new(),
            supports: p.dims.iter().map(|_| Vec::new()).collect(),
            value_seen: p.dims.iter().map(|&d| vec![false; d]).collect(),
            omega: Vec::new(),
            omega_scratch: Vec::new(),
        }
    }

    /// `ω(b)` of eq. 14 from the support's variable values (ascending).
    fn omega_of(&mut self, p: &Pomdp, b: &SparseBelief) {
        for sup in &mut self.supports {
            sup.clear();
        }
        for &(s, _) in &b.entries {
            let mut rest = s;
            for (i, &d) in p.dims.iter().enumerate() {
                let v = rest % d;
                rest /= d;
                if !self.value_seen[i][v] {
                    self.value_seen[i][v] = true;
                    self.supports[i].push(v);
                }
            }
        }
        self.omega.clear();
        self.omega.push(0);
        // Mixed radix, variable 0 fastest: build from the last variable down.
        for (i, sup) in self.supports.iter_mut().enumerate().rev() {
            sup.sort_unstable();
            for &v in sup.iter() {
                self.value_seen[i][v] = false;
            }
            let d = p.dims[i];
            self.omega_scratch.clear();
            for &base in &self.omega {
                self.omega_scratch.extend(sup.iter().map(|&v| base * d + v));
            }
            std::mem::swap(&mut self.omega, &mut self.omega_scratch);
        }
    }

    /// `b' = τ(b, a, z)` into `out`; returns `P(z|a,b)` and the work counters, or
    /// `None` (and `out` empty) when `z` cannot be observed.
    pub fn update(
        &mut self,
        p: &Pomdp,
        b: &SparseBelief,
        a: usize,
        z: usize,
        out: &mut SparseBelief,
    ) -> Option<(f64, PruneStats)> {
        self.omega_of(p, b);
        // Every state of ω(b), zero-mass ones included: ω'(b) (eq. 15) is defined
        // over ω(b), and the counters must say what eq. 17 sums over.
        for &s in &self.omega {
            let bs = b.get(s);
            for &(s2, t) in &p.trans[a][s] {
                if !self.seen[s2] {
                    self.seen[s2] = true;
                    self.touched.push(s2);
                }
                self.acc[s2] += t * bs;
            }
        }
        self.touched.sort_unstable();
        out.entries.clear();
        let mut total = 0.0;
        for &s2 in &self.touched {
            let o = p.obs[a][(s2, z)];
            if o != 0.0 {
                let x = o * self.acc[s2];
                total += x;
                out.entries.push((s2, x));
            }
            self.acc[s2] = 0.0;
            self.seen[s2] = false;
        }
        self.touched.clear();
        let stats = PruneStats { omega: self.omega.len(), omega_next: out.entries.len() };
        if total <= 0.0 {
            out.entries.clear();
            return None;
        }
        for e in &mut out.entries {
            e.1 /= total;
        }
        out.entries.retain(|e| e.1 != 0.0);
        Some((total, stats))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pomdp::corridor::corridor;

    fn point_belief(p: &Pomdp, x: &[usize]) -> Vec<f64> {
        let mut b = vec![0.0; p.n_states];
        b[p.state_index(x)] = 1.0;
        b
    }

    #[test]
    fn omega_is_the_product_of_marginal_supports() {
        let p = corridor(8).flatten().unwrap();
        let mut b = vec![0.0; p.n_states];
        b[p.state_index(&[2, 0])] = 0.5;
        b[p.state_index(&[3, 1])] = 0.5;
        // Supports {2, 3} × {0, 1}: four states, a superset of b's two.
        let w = omega(&p, &b);
        let mut want: Vec<usize> =
            [[2, 0], [3, 0], [2, 1], [3, 1]].iter().map(|x| p.state_index(x)).collect();
        want.sort_unstable();
        assert_eq!(w, want);
        assert!(b.iter().enumerate().all(|(s, x)| *x == 0.0 || w.contains(&s)));
        // ω': from {2,3} moving right, the range sensor reading z = 3 (pos' = 4 exactly, or 3/5 off by one).
        let w2 = omega_next(&p, &w, 1, 3);
        let pos: Vec<usize> = w2.iter().map(|&s| p.state_values(s)[0]).collect();
        assert!(pos.iter().all(|x| (3..=5).contains(x)), "{pos:?}");
    }

    #[test]
    fn pruning_never_changes_the_belief() {
        let p = corridor(8).flatten().unwrap();
        let mut b = point_belief(&p, &[0, 0]);
        // A trajectory of actions and plausible observations (deterministic).
        let script = [(1, 6), (1, 5), (1, 5), (2, 4), (1, 3), (0, 4), (1, 2), (1, 1), (1, 0), (2, 0)];
        let mut saved_work = false;
        for (a, z) in script {
            let (be, pe) = update_exact(&p, &b, a, z).unwrap();
            let (bp, pp, st) = update_pruned(&p, &b, a, z).unwrap();
            assert!((pe - pp).abs() < 1e-12);
            assert!((observation_probability(&p, &b, a, z) - pe).abs() < 1e-12);
            assert!(be.iter().zip(&bp).all(|(x, y)| (x - y).abs() < 1e-12), "{be:?} vs {bp:?}");
            assert!(st.omega <= p.n_states && st.omega_next <= p.n_states);
            saved_work |= st.omega < p.n_states;
            b = bp;
        }
        assert!(saved_work, "a localised belief must prune something");
        // Observation probabilities over z sum to 1.
        let total: f64 = (0..p.n_obs).map(|z| observation_probability(&p, &b, 1, z)).sum();
        assert!((total - 1.0).abs() < 1e-12);
        // An impossible observation: range 0 right after starting at the left wall.
        assert!(update_pruned(&p, &point_belief(&p, &[0, 0]), 2, 0).is_none());
    }

    #[test]
    fn the_sparse_updater_matches_the_plain_update() {
        let p = corridor(8).flatten().unwrap();
        let mut b = point_belief(&p, &[0, 0]);
        b[p.state_index(&[0, 0])] = 0.5;
        b[p.state_index(&[0, 1])] = 0.5;
        let mut sparse = SparseBelief::from_dense(&b);
        let (mut updater, mut next) = (PrunedUpdater::new(&p), SparseBelief::default());
        let script = [(1, 6), (1, 5), (1, 5), (2, 4), (1, 3), (0, 4), (1, 2), (1, 1), (1, 0), (2, 0)];
        for (a, z) in script {
            let (be, pe) = update_exact(&p, &b, a, z).unwrap();
            let (_, _, dense_stats) = update_pruned(&p, &b, a, z).unwrap();
            let (ps, stats) = updater.update(&p, &sparse, a, z, &mut next).unwrap();
            assert!((pe - ps).abs() < 1e-12, "P(z): {pe} vs {ps}");
            assert_eq!(stats, dense_stats, "same ω(b), ω'(b) as the dense pruned update");
            let bs = next.to_dense(p.n_states);
            assert!(be.iter().zip(&bs).all(|(x, y)| (x - y).abs() < 1e-12), "{be:?} vs {bs:?}");
            assert!(next.entries.windows(2).all(|w| w[0].0 < w[1].0), "states ascending");
            (b, sparse) = (be, next.clone());
        }
        // An impossible observation leaves `out` empty; the scratch is clean after it.
        let start = SparseBelief::from_dense(&point_belief(&p, &[0, 0]));
        assert!(updater.update(&p, &start, 2, 0, &mut next).is_none());
        assert!(next.entries.is_empty());
        let (pz, _) = updater.update(&p, &start, 2, 7, &mut next).unwrap();
        assert!((pz - update_exact(&p, &point_belief(&p, &[0, 0]), 2, 7).unwrap().1).abs() < 1e-12);
    }
}
