//! Linear belief compression `b̃ = F b` (paper §3.1.1: value-directed compression
//! with NMF update rules, "VDC-NMF"), policy evaluation in the compressed space,
//! and the accumulated error bound of eq. 18.
//!
//! **Value-directed compression** (Poupart & Boutilier 2002). A conditional plan's
//! α-vector is built from the reward vectors `r^a` by the backward operators
//! `G^{a,z}α(s) = Σ_{s'} T(s'|s,a) O(z|s',a) α(s')`:
//! `α = r^a + γ Σ_z G^{a,z} α_z`. Every value `b·α` is therefore determined by the
//! projection of `b` on the Krylov subspace spanned by `{1, r^a}` and its images
//! under all `G^{a,z}`. With a basis `W` (n × l) of that subspace and
//! `F = Wᵀ` (`b̃ = Wᵀb`, l numbers instead of n):
//! * compressed operators `G̃^{a,z} = (WᵀW)⁻¹ Wᵀ G^{a,z} W` (least squares for
//!   `G W ≈ W G̃`; exact when span W is invariant), rewards `r̃^a = (WᵀW)⁻¹Wᵀ r^a`,
//!   and the normaliser `ẽ = (WᵀW)⁻¹Wᵀ 1`;
//! * belief update `b̃' = G̃ᵀ b̃ / (ẽ·G̃ᵀ b̃)` (because `Wᵀ Gᵀ b = (GW)ᵀ b ≈ G̃ᵀ Wᵀ b`),
//!   with `P(z|a,b) ≈ ẽ·G̃ᵀ b̃`;
//! * values `b·α ≈ b̃·α̃` with `α̃ = r̃^a + γ Σ_z G̃^{a,z} α̃_z`.
//!
//! [`vdc_lossless`] takes an orthonormal Krylov basis (Gram–Schmidt): the
//! compression is exact and its dimension is the Krylov dimension. [`vdc_nmf`]
//! (VDC-NMF) factors the matrix of non-negative Krylov iterates `K ≈ W H` with
//! Lee–Seung NMF of a chosen rank: `W ≥ 0`, so compressed beliefs `Wᵀb` stay
//! non-negative, and the rank can go below the Krylov dimension (lossy).
//! (Rewards are shifted to be non-negative, `r^a − min r^a`, which changes no
//! span since `1` is in the set; `G^{a,z} ≥ 0` keeps iterates non-negative.)
//!
//! **Eq. 18.** The paper bounds the accumulated compression error by
//! `ε + (1−γ)ε + … + (1−γ)^{t−1}ε ≤ ε/γ`. roam reads it for plan evaluation: if one
//! compressed backup adds at most `ε` (sup norm) and earlier error is carried
//! with the discount `δ = 1 − γ`, a depth-`t` plan's error is at most
//! `ε Σ_{k<t} δ^k`. This is a theorem here: writing `e = α − Wα̃`,
//! `e = (r − W r̃) + δ Σ_z (G W α̃_z − W G̃ α̃_z) + δ Σ_z G e_z`, and
//! `‖Σ_z G^{a,z} e_z‖∞ ≤ max_z ‖e_z‖∞` (Σ_z G^{a,z} is stochastic), so with
//! `ε` = the largest sup norm of the first two terms over the plan's nodes
//! ([`local_backup_error`]) the bound holds, and `|b·α − b̃·α̃| ≤ ‖e‖∞`.

use super::Pomdp;
use crate::dense::{Matrix, from_columns, mul_vec, solve, tr_mul_vec};
use crate::error::PlanError;
use crate::nmf::{NmfConfig, fit};

/// A linear compression of a POMDP's belief space.
#[derive(Debug, Clone, PartialEq)]
pub struct Compression {
    /// `W` (n × l): compressed vectors map back as `α ≈ W α̃`.
    pub basis: Matrix,
    /// `G̃^{a,z}` (l × l).
    g: Vec<Vec<Matrix>>,
    /// `r̃^a`.
    r: Vec<Vec<f64>>,
    /// `ẽ` with `1 ≈ W ẽ`.
    e: Vec<f64>,
}

impl Compression {
    /// The compressed model for a basis `W` (n × l of full column rank).
    pub fn from_basis(p: &Pomdp, w: Matrix) -> Result<Compression, PlanError> {
        if w.nrows() != p.n_states {
            return Err(PlanError::shape("basis rows", p.n_states, w.nrows()));
        }
        let l = w.ncols();
        let wtw = w.tr_mul(&w);
        let lsq = |m: &Matrix| {
            solve(&wtw, &w.tr_mul(m)).ok_or_else(|| {
                PlanError::Distribution(format!(
                    "compression basis of rank < {l} (WᵀW singular); lower the rank"
                ))
            })
        };
        let col = |v: Vec<f64>| Matrix::from_vec(v.len(), 1, v);
        let mut g = Vec::with_capacity(p.n_actions);
        for a in 0..p.n_actions {
            let mut ga = Vec::with_capacity(p.n_obs);
            for z in 0..p.n_obs {
                let mut gw = Matrix::zeros(p.n_states, l);
                for j in 0..l {
                    gw.set_column(j, &p.backup(a, z, w.column(j).as_slice()).into());
                }
                ga.push(lsq(&gw)?);
            }
            g.push(ga);
        }
        let r = (0..p.n_actions)
            .map(|a| lsq(&col(p.reward[a].clone())).map(|m| m.as_slice().to_vec()))
            .collect::<Result<_, _>>()?;
        let e = lsq(&col(vec![1.0; p.n_states]))?.as_slice().to_vec();
        Ok(Compression { basis: w, g, r, e })
    }

    /// `l`: the compressed dimension.
    pub fn dim(&self) -> usize {
        self.basis.ncols()
    }

    /// `b̃ = F b` with `F = Wᵀ`.
    pub fn compress(&self, b: &[f64]) -> Vec<f64> {
        tr_mul_vec(&self.basis, b)
    }

    /// The compressed belief update; `(b̃', P(z|a,b))`, or `None` when the
    /// compressed `P(z|a,b) ≤ 0`.
    pub fn update(&self, bt: &[f64], a: usize, z: usize) -> Option<(Vec<f64>, f64)> {
        let u = tr_mul_vec(&self.g[a][z], bt);
        let pz: f64 = u.iter().zip(&self.e).map(|(x, y)| x * y).sum();
        if pz <= 0.0 {
            return None;
        }
        Some((u.into_iter().map(|x| x / pz).collect(), pz))
    }

    /// `R(b, a) ≈ r̃^a · b̃`.
    pub fn expected_reward(&self, bt: &[f64], a: usize) -> f64 {
        self.r[a].iter().zip(bt).map(|(x, y)| x * y).sum()
    }
}

/// Orthonormal basis of the Krylov subspace of `{1, r^a}` under all `G^{a,z}`.
///
/// Level by level: the images of the vectors accepted last are scaled to max 1,
/// projected off the basis (twice: classical Gram–Schmidt with re-orthogonalisation),
/// and accepted largest residual first (column pivoting, as a rank-revealing QR).
/// Floating point decides what "in the span" means, so every vector carries a
/// running estimate of its rounding error: a candidate whose residual is not
/// [`SIGNAL_TO_NOISE`] times its estimated error (nor above `tol`) is noise, not a
/// direction. Without it, a nearly dependent but genuine direction (residual ρ)
/// scales its rounding noise by 1/ρ when normalised, its images carry that noise
/// on, and the noise ends up spanning directions no value depends on (the
/// corridor's flickering light): plain Gram–Schmidt found the corridor's lossless
/// dimension to be |S| instead of its number of cells from 10 cells up.
pub fn krylov_basis(p: &Pomdp, tol: f64) -> Matrix {
    let n = p.n_states;
    let unit = f64::EPSILON * (n as f64).sqrt();
    let dot = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(a, b)| a * b).sum::<f64>();
    // (vector, estimated 2-norm of its rounding error)
    let mut basis: Vec<(Vec<f64>, f64)> = Vec::new();
    let mut frontier: Vec<(Vec<f64>, f64)> =
        std::iter::once(vec![1.0; n]).chain(p.reward.iter().cloned()).map(|v| (v, 0.0)).collect();
    while !frontier.is_empty() && basis.len() < n {
        let mut cands: Vec<(Vec<f64>, f64)> = frontier
            .into_iter()
            .filter_map(|(v, noise)| {
                let m = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                (m > 0.0).then(|| (v.into_iter().map(|x| x / m).collect::<Vec<f64>>(), noise / m))
            })
            .collect();
        for (c, noise) in cands.iter_mut() {
            *noise += unit * dot(c, c).sqrt();
            for _ in 0..2 {
                for (q, q_noise) in &basis {
                    let d = dot(c, q);
                    c.iter_mut().zip(q).for_each(|(x, y)| *x -= d * y);
                    *noise += d.abs() * q_noise;
                }
            }
        }
        let mut accepted = Vec::new();
        while basis.len() < n {
            let norms: Vec<f64> = cands.iter().map(|(c, _)| dot(c, c).sqrt()).collect();
            let Some((i, &norm)) = norms.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)) else { break };
            if norm <= tol {
                break;
            }
            let (mut q, noise) = cands.swap_remove(i);
            if norm <= SIGNAL_TO_NOISE * noise {
                continue;
            }
            q.iter_mut().for_each(|x| *x /= norm);
            let q_noise = noise / norm + unit;
            for (c, c_noise) in cands.iter_mut() {
                let d = dot(c, &q);
                c.iter_mut().zip(&q).for_each(|(x, y)| *x -= d * y);
                *c_noise += d.abs() * q_noise;
            }
            basis.push((q.clone(), q_noise));
            accepted.push((q, q_noise));
        }
        // Σ_{s'} T O ≤ 1 per row: a backup does not grow an error (in sup norm).
        frontier = accepted
            .iter()
            .flat_map(|(v, noise)| {
                (0..p.n_actions).flat_map(move |a| (0..p.n_obs).map(move |z| (p.backup(a, z, v), *noise)))
            })
            .collect();
    }
    let columns: Vec<Vec<f64>> = basis.into_iter().map(|(q, _)| q).collect();
    from_columns(&columns).expect("equal lengths")
}

/// How many times its estimated rounding error a residual must be to count as a
/// new Krylov direction (see [`krylov_basis`]).
pub const SIGNAL_TO_NOISE: f64 = 1e3;

/// Lossless value-directed compression (orthonormal Krylov basis; a residual
/// below 1e-12 of a max-1 vector, or within [`SIGNAL_TO_NOISE`] of its rounding
/// error, is not a direction).
pub fn vdc_lossless(p: &Pomdp) -> Result<Compression, PlanError> {
    Compression::from_basis(p, krylov_basis(p, 1e-12))
}

/// VDC-NMF parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct VdcNmfConfig {
    /// `l`: compressed dimension (NMF rank).
    pub rank: usize,
    /// Levels of Krylov iterates collected (`G^{a,z}` applied up to this many times). Default: `4`.
    pub depth: usize,
    /// Cap on collected iterates (columns of K). Default: `400`.
    pub max_vectors: usize,
    /// NMF sweeps. Default: `2000`.
    pub iters: usize,
    pub seed: u64,
}

impl VdcNmfConfig {
    pub fn new(rank: usize) -> Self {
        Self { rank, depth: 4, max_vectors: 400, iters: 2000, seed: 0 }
    }
}

/// The non-negative Krylov iterates (each scaled to max 1) as columns.
pub fn krylov_iterates(p: &Pomdp, depth: usize, max_vectors: usize) -> Matrix {
    let mut level: Vec<Vec<f64>> = vec![vec![1.0; p.n_states]];
    for r in &p.reward {
        let m = r.iter().copied().fold(f64::INFINITY, f64::min);
        level.push(r.iter().map(|x| x - m).collect());
    }
    let scale = |v: Vec<f64>| -> Option<Vec<f64>> {
        let m = v.iter().copied().fold(0.0f64, f64::max);
        (m > 0.0).then(|| v.into_iter().map(|x| x / m).collect())
    };
    let mut all: Vec<Vec<f64>> = level.iter().cloned().filter_map(scale).collect();
    for _ in 0..depth {
        let mut next = Vec::new();
        'outer: for v in &level {
            for a in 0..p.n_actions {
                for z in 0..p.n_obs {
                    if let Some(u) = scale(p.backup(a, z, v)) {
                        next.push(u);
                        if all.len() + next.len() >= max_vectors {
                            break 'outer;
                        }
                    }
                }
            }
        }
        all.extend(next.iter().cloned());
        if all.len() >= max_vectors {
            break;
        }
        level = next;
    }
    all.truncate(max_vectors);
    from_columns(&all).expect("equal lengths")
}

/// VDC-NMF: `K ≈ W H` by Lee–Seung NMF, compression with the basis `W ≥ 0`.
pub fn vdc_nmf(p: &Pomdp, cfg: &VdcNmfConfig) -> Result<Compression, PlanError> {
    let k = krylov_iterates(p, cfg.depth, cfg.max_vectors);
    let f = fit(&k, &NmfConfig { rank: cfg.rank, iters: cfg.iters, seed: cfg.seed, ..Default::default() })?;
    Compression::from_basis(p, f.model.basis().clone())
}

/// A conditional plan: do `action`, then follow `children[z]` after observing
/// `z` (a leaf has no children).
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub action: usize,
    pub children: Vec<Plan>,
}

impl Plan {
    /// A full plan of `depth` levels with actions drawn by `pick(level, index)`.
    pub fn full(p: &Pomdp, depth: usize, pick: &mut impl FnMut() -> usize) -> Plan {
        let action = pick() % p.n_actions;
        let children = if depth <= 1 {
            Vec::new()
        } else {
            (0..p.n_obs).map(|_| Plan::full(p, depth - 1, pick)).collect()
        };
        Plan { action, children }
    }
    pub fn depth(&self) -> usize {
        1 + self.children.iter().map(Plan::depth).max().unwrap_or(0)
    }
}

/// Exact α-vector of a plan: `α = r^a + γ Σ_z G^{a,z} α_z`.
pub fn alpha(p: &Pomdp, plan: &Plan) -> Vec<f64> {
    let mut v = p.reward[plan.action].clone();
    for (z, c) in plan.children.iter().enumerate() {
        let ac = alpha(p, c);
        for (x, y) in v.iter_mut().zip(p.backup(plan.action, z, &ac)) {
            *x += p.discount * y;
        }
    }
    v
}

/// Compressed α-vector: `α̃ = r̃^a + γ Σ_z G̃^{a,z} α̃_z`.
pub fn alpha_compressed(c: &Compression, discount: f64, plan: &Plan) -> Vec<f64> {
    let mut v = c.r[plan.action].clone();
    for (z, ch) in plan.children.iter().enumerate() {
        let ac = alpha_compressed(c, discount, ch);
        for (x, y) in v.iter_mut().zip(mul_vec(&c.g[plan.action][z], &ac)) {
            *x += discount * y;
        }
    }
    v
}

/// `ε` of eq. 18 for a plan: the largest sup norm over its nodes of the error one
/// compressed backup adds, `‖(r^a − W r̃^a) + γ Σ_z (G^{a,z} W α̃_z − W G̃^{a,z} α̃_z)‖∞`.
pub fn local_backup_error(p: &Pomdp, c: &Compression, plan: &Plan) -> f64 {
    let w = &c.basis;
    let mut err: Vec<f64> =
        p.reward[plan.action].iter().zip(mul_vec(w, &c.r[plan.action])).map(|(a, b)| a - b).collect();
    let mut worst: f64 = 0.0;
    for (z, ch) in plan.children.iter().enumerate() {
        worst = worst.max(local_backup_error(p, c, ch));
        let ac = alpha_compressed(c, p.discount, ch);
        let exact = p.backup(plan.action, z, &mul_vec(w, &ac));
        let approx = mul_vec(w, &mul_vec(&c.g[plan.action][z], &ac));
        for ((x, e), a) in err.iter_mut().zip(exact).zip(approx) {
            *x += p.discount * (e - a);
        }
    }
    worst.max(err.iter().fold(0.0, |m, x| m.max(x.abs())))
}

/// Eq. 18: `ε + (1−γ)ε + … + (1−γ)^{t−1}ε` (≤ `ε/γ`). With `γ = 1 − discount`
/// this bounds the error of a depth-`t` plan's compressed value (module docs).
pub fn accumulated_error_bound(eps: f64, gamma: f64, t: usize) -> f64 {
    (0..t).map(|k| eps * (1.0 - gamma).powi(k as i32)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pomdp::belief::update_exact;
    use crate::pomdp::corridor::corridor;

    fn lcg(seed: u64) -> impl FnMut() -> usize {
        let mut s = seed;
        move || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 33) as usize
        }
    }

    fn beliefs(p: &Pomdp) -> Vec<Vec<f64>> {
        // Point beliefs, a uniform one, and the beliefs along a scripted walk.
        let mut out: Vec<Vec<f64>> =
            (0..p.n_states).map(|s| (0..p.n_states).map(|i| (i == s) as u8 as f64).collect()).collect();
        out.push(vec![1.0 / p.n_states as f64; p.n_states]);
        let mut b = out[0].clone();
        for (a, z) in [(1, 6), (1, 5), (1, 4), (2, 4), (1, 3), (1, 2)] {
            b = update_exact(p, &b, a, z).unwrap().0;
            out.push(b.clone());
        }
        out
    }

    #[test]
    fn lossless_vdc_drops_the_irrelevant_factor_and_is_exact() {
        let p = corridor(8).flatten().unwrap();
        let c = vdc_lossless(&p).unwrap();
        // The light never matters: at most one dimension per corridor cell.
        assert!(c.dim() <= 8, "Krylov dimension {}", c.dim());
        let mut pick = lcg(1);
        for _ in 0..5 {
            let plan = Plan::full(&p, 3, &mut pick);
            let (a, at) = (alpha(&p, &plan), alpha_compressed(&c, p.discount, &plan));
            for b in beliefs(&p) {
                let exact: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
                let comp: f64 = at.iter().zip(c.compress(&b)).map(|(x, y)| x * y).sum();
                assert!((exact - comp).abs() < 1e-6, "{exact} vs {comp}");
            }
        }
        // Compressed belief updates track the exact ones: F·b_t = b̃_t, same P(z) and reward.
        let mut b = beliefs(&p)[0].clone();
        let mut bt = c.compress(&b);
        for (a, z) in [(1, 6), (1, 5), (0, 6), (1, 5), (1, 4), (2, 3), (1, 2)] {
            let (nb, pz) = update_exact(&p, &b, a, z).unwrap();
            let (nbt, pzt) = c.update(&bt, a, z).unwrap();
            assert!((pz - pzt).abs() < 1e-6);
            let fb = c.compress(&nb);
            assert!(fb.iter().zip(&nbt).all(|(x, y)| (x - y).abs() < 1e-6));
            for act in 0..3 {
                let r: f64 = p.reward[act].iter().zip(&nb).map(|(x, y)| x * y).sum();
                assert!((r - c.expected_reward(&nbt, act)).abs() < 1e-6);
            }
            (b, bt) = (nb, nbt);
        }
    }

    #[test]
    fn the_lossless_dimension_does_not_grow_with_rounding_noise() {
        // Values depend on the cell only, so the Krylov space has (at most) one
        // dimension per cell however long the corridor: plain Gram–Schmidt gave |S|
        // from 10 cells up (amplified rounding noise spanned the light's directions).
        for length in [12, 24, 40] {
            let p = corridor(length).flatten().unwrap();
            let c = vdc_lossless(&p).unwrap();
            assert_eq!(c.dim(), length, "corridor of {length} cells");
            let mut pick = lcg(length as u64);
            let plan = Plan::full(&p, 2, &mut pick);
            let (a, at) = (alpha(&p, &plan), alpha_compressed(&c, p.discount, &plan));
            // Every point belief (the scripted walk of `beliefs` fits 8 cells only).
            for s in 0..p.n_states {
                let b: Vec<f64> = (0..p.n_states).map(|i| (i == s) as u8 as f64).collect();
                let exact: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
                let comp: f64 = at.iter().zip(c.compress(&b)).map(|(x, y)| x * y).sum();
                assert!((exact - comp).abs() < 1e-9, "{length} cells: {exact} vs {comp}");
            }
        }
    }

    #[test]
    fn vdc_nmf_values_stay_within_the_eq18_bound() {
        let p = corridor(8).flatten().unwrap();
        let lossless = vdc_lossless(&p).unwrap().dim();
        for rank in [3, 5, lossless] {
            let c = vdc_nmf(&p, &VdcNmfConfig::new(rank)).unwrap();
            assert!(c.basis.iter().all(|x| *x >= 0.0));
            let mut pick = lcg(7 + rank as u64);
            let mut worst_rel: f64 = 0.0;
            for _ in 0..4 {
                let plan = Plan::full(&p, 3, &mut pick);
                let eps = local_backup_error(&p, &c, &plan);
                let bound = accumulated_error_bound(eps, 1.0 - p.discount, plan.depth());
                assert!(bound <= eps / (1.0 - p.discount) + 1e-12);
                let (a, at) = (alpha(&p, &plan), alpha_compressed(&c, p.discount, &plan));
                let span = a.iter().copied().fold(f64::NEG_INFINITY, f64::max)
                    - a.iter().copied().fold(f64::INFINITY, f64::min);
                for b in beliefs(&p) {
                    let exact: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
                    let comp: f64 = at.iter().zip(c.compress(&b)).map(|(x, y)| x * y).sum();
                    assert!(
                        (exact - comp).abs() <= bound + 1e-9,
                        "rank {rank}: {exact} vs {comp}, bound {bound}"
                    );
                    worst_rel = worst_rel.max((exact - comp).abs() / span.max(1e-9));
                }
            }
            eprintln!("rank {rank}: worst value error {:.4} of the value range", worst_rel);
            if rank == lossless {
                assert!(worst_rel < 0.05, "rank {rank}: {worst_rel}");
                // Compressed belief tracking at the lossless rank: P(z) and expected rewards.
                let mut b = beliefs(&p)[0].clone();
                let mut bt = c.compress(&b);
                let mut worst: f64 = 0.0;
                for (a, z) in [(1, 6), (1, 5), (0, 6), (1, 5), (1, 4), (2, 3), (1, 2)] {
                    let (nb, pz) = update_exact(&p, &b, a, z).unwrap();
                    let (nbt, pzt) = c.update(&bt, a, z).unwrap();
                    worst = worst.max((pz - pzt).abs());
                    for act in 0..3 {
                        let r: f64 = p.reward[act].iter().zip(&nb).map(|(x, y)| x * y).sum();
                        worst = worst.max((r - c.expected_reward(&nbt, act)).abs() / 10.0);
                    }
                    (b, bt) = (nb, nbt);
                }
                eprintln!("rank {rank}: worst tracking error {worst:.2e}");
                assert!(worst < 0.01, "{worst}");
            }
        }
    }
}
