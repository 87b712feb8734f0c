//! The NMF encoder: the one definition of how a scan `v` (n ranges) becomes its
//! `r` NMF features `h ≥ 0` for a fixed basis `W` (n × r, entries ≥ 0), used by the
//! laser reducer on every env step ([`super::NmfReducer`]), by `roam_plan`'s
//! comparison of reductions and documented step by step in docs/nmf.md, so that an export can reproduce it.
//!
//! It solves `min_{h ≥ 0} ‖v − W h‖²` by Lee–Seung multiplicative updates — the H
//! step of the factorisation with `W` held fixed — not by a pseudo-inverse:
//!
//! 1. `v⁺ = max(v, 0)` entrywise (a scan is non-negative; the clamp only guards
//!    the contract), `b = Wᵀ v⁺` (`b_a = Σ_i W_ia v⁺_i`, summed over `i` in order).
//!    `G = WᵀW` ([`gram`]) is computed once per basis, `G_ab = Σ_i W_ia W_ib` in order.
//! 2. `h⁰_a = α` for every `a`, `α = Σ_a b_a / Σ_a Σ_c G_ac` ([`start`]): the
//!    uniform `h` that best fits `v⁺` in least squares. `α = 0` only for a scan
//!    that `W` does not see at all (`b = 0`), whose optimum is `h = 0`; otherwise
//!    no entry starts at 0 (a zero never moves under the updates).
//! 3. For `k = 1 ..= iters`: `d = G h` (`d_a = Σ_c G_ac h_c`, `c` in order); every `a` with
//!    `d_a > 0` gets `h_a ← h_a · (b_a / d_a)` (all `a` from the same `h`, Jacobi);
//!    then, when `tol > 0` and `Σ_a |h_a − h_a^old| ≤ tol · Σ_a h_a`, stop.
//!
//! Each sweep never increases `‖v⁺ − W h‖²` and keeps `h ≥ 0`; after one sweep
//! `h_a ≤ b_a / G_aa` (as `d_a ≥ G_aa h_a`), which bounds the features (see
//! [`super::NmfReducer`]'s `reduce_space`). The arithmetic is plain IEEE
//! (sums in index order, no fused multiply-add, no SIMD reordering), so the same
//! inputs give the same bits on every machine.

use std::ops::{Add, AddAssign, Div, Mul, Sub};

/// `f32` (the reducer's hot path) or `f64` (`roam_plan`'s comparison).
pub trait Real:
    Copy
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + AddAssign
{
    const ZERO: Self;
    fn from_f64(x: f64) -> Self;
    fn sqrt(self) -> Self;
    fn abs(self) -> Self;
}

impl Real for f32 {
    const ZERO: Self = 0.0;
    fn from_f64(x: f64) -> Self {
        x as f32
    }
    fn sqrt(self) -> Self {
        f32::sqrt(self)
    }
    fn abs(self) -> Self {
        f32::abs(self)
    }
}

impl Real for f64 {
    const ZERO: Self = 0.0;
    fn from_f64(x: f64) -> Self {
        x
    }
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    fn abs(self) -> Self {
        f64::abs(self)
    }
}

/// How long the encoder iterates (step 3): at most `iters` sweeps, fewer when the
/// relative L1 change of a sweep is at most `tol` (`tol = 0`: always `iters`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EncodeParams {
    pub iters: usize,
    pub tol: f64,
}

/// `G = WᵀW` (r × r, row-major, symmetric) of `w` (n × r, row-major: `W_ia` at
/// `i · r + a`): `G_ab = Σ_i W_ia W_ib`, summed over the beams `i` in order.
pub fn gram<T: Real>(w: &[T], n: usize, r: usize) -> Vec<T> {
    let mut g = vec![T::ZERO; r * r];
    for row in w.chunks_exact(r).take(n) {
        for (a, ga) in g.chunks_exact_mut(r).enumerate() {
            axpy(ga, row[a], row);
        }
    }
    g
}

/// `y += a · x`. Each `y_j` gets its terms in the callers' order, so writing the
/// sums this way (which the compiler vectorises over `j`) changes no bit.
#[inline(always)]
fn axpy<T: Real>(y: &mut [T], a: T, x: &[T]) {
    for (y, x) in y.iter_mut().zip(x) {
        *y += a * *x;
    }
}

/// Step 2's start `α = Σ_a b_a / Σ_ac G_ac` (0 when the sum of `G` is not > 0),
/// each sum in index order: the best uniform `h = α·1` for `v⁺`.
pub fn start<T: Real>(b: &[T], gram: &[T]) -> T {
    let (mut num, mut den) = (T::ZERO, T::ZERO);
    for x in b {
        num += *x;
    }
    for x in gram {
        den += *x;
    }
    if den > T::ZERO { num / den } else { T::ZERO }
}

/// The features of `v` (length `n`) into `h` (length `r`) for the basis `w`
/// (n × r, row-major) with `gram = G` ([`gram`]); `scratch` holds `2r`. Returns
/// the sweeps run. No allocation. Panics on other lengths.
pub fn encode<T: Real>(
    w: &[T],
    gram: &[T],
    v: &[T],
    params: EncodeParams,
    h: &mut [T],
    scratch: &mut [T],
) -> usize {
    let (n, r) = (v.len(), h.len());
    assert!(w.len() == n * r && gram.len() == r * r && scratch.len() >= 2 * r, "encode: wrong lengths");
    let (b, d) = scratch[..2 * r].split_at_mut(r);
    // Step 1: b = Wᵀv⁺, each b_a summed over i in order.
    b.fill(T::ZERO);
    for (row, x) in w.chunks_exact(r).zip(v) {
        axpy(b, if *x > T::ZERO { *x } else { T::ZERO }, row);
    }
    // Step 2.
    h.fill(start(b, gram));
    // Step 3: d = G h (each d_a summed over c in order: row c of the symmetric G
    // is its column c), then the update and the stopping test.
    let tol = T::from_f64(params.tol);
    for k in 1..=params.iters {
        d.fill(T::ZERO);
        for (gc, hc) in gram.chunks_exact(r).zip(h.iter()) {
            axpy(d, *hc, gc);
        }
        let (mut change, mut size) = (T::ZERO, T::ZERO);
        for ((x, ba), da) in h.iter_mut().zip(b.iter()).zip(d.iter()) {
            if *da > T::ZERO {
                let new = *x * (*ba / *da);
                change += (new - *x).abs();
                *x = new;
            }
            size += *x;
        }
        if tol > T::ZERO && change <= tol * size {
            return k;
        }
    }
    params.iters
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The same steps written out with nested loops over matrices, in f64.
    fn reference(w: &[Vec<f64>], v: &[f64], iters: usize, tol: f64) -> Vec<f64> {
        let (n, r) = (w.len(), w[0].len());
        let vp: Vec<f64> = v.iter().map(|x| x.max(0.0)).collect();
        let b: Vec<f64> = (0..r).map(|a| (0..n).map(|i| w[i][a] * vp[i]).sum()).collect();
        let g: Vec<Vec<f64>> =
            (0..r).map(|a| (0..r).map(|c| (0..n).map(|i| w[i][a] * w[i][c]).sum()).collect()).collect();
        let gsum: f64 = g.iter().flatten().sum();
        let mut h = vec![b.iter().sum::<f64>() / gsum; r];
        for _ in 0..iters {
            let d: Vec<f64> = (0..r).map(|a| (0..r).map(|c| g[a][c] * h[c]).sum()).collect();
            let old = h.clone();
            for a in 0..r {
                if d[a] > 0.0 {
                    h[a] = old[a] * (b[a] / d[a]);
                }
            }
            let change: f64 = h.iter().zip(&old).map(|(x, y)| (x - y).abs()).sum();
            if tol > 0.0 && change <= tol * h.iter().sum::<f64>() {
                break;
            }
        }
        h
    }

    fn lcg(state: &mut u64) -> f64 {
        *state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*state >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn matches_the_reference_on_fixed_inputs() {
        let (n, r) = (12, 4);
        let mut st = 7;
        let w: Vec<Vec<f64>> = (0..n).map(|_| (0..r).map(|_| lcg(&mut st)).collect()).collect();
        let rows: Vec<f64> = w.iter().flatten().copied().collect();
        let g = gram(&rows, n, r);
        for (iters, tol) in [(0, 0.0), (1, 0.0), (30, 0.0), (200, 1e-4)] {
            let mut v: Vec<f64> = (0..n).map(|_| lcg(&mut st)).collect();
            v[3] = -0.25; // clamped to 0
            let (mut h, mut s) = (vec![0.0; r], vec![0.0; 2 * r]);
            encode(&rows, &g, &v, EncodeParams { iters, tol }, &mut h, &mut s);
            let want = reference(&w, &v, iters, tol);
            for (a, b) in h.iter().zip(&want) {
                assert!((a - b).abs() <= 1e-12 * b.abs().max(1.0), "iters {iters}: {h:?} vs {want:?}");
            }
            assert!(h.iter().all(|x| *x >= 0.0));
        }
    }

    #[test]
    fn residual_never_increases_and_tolerance_stops_early() {
        let (n, r) = (20, 5);
        let mut st = 3;
        let w: Vec<f64> = (0..n * r).map(|_| lcg(&mut st)).collect();
        let g = gram(&w, n, r);
        let v: Vec<f64> = (0..n).map(|_| lcg(&mut st)).collect();
        let res = |h: &[f64]| -> f64 {
            (0..n).map(|i| (v[i] - (0..r).map(|a| w[i * r + a] * h[a]).sum::<f64>()).powi(2)).sum()
        };
        let (mut h, mut s) = (vec![0.0; r], vec![0.0; 2 * r]);
        let mut prev = f64::INFINITY;
        for iters in [0, 1, 2, 5, 20, 100] {
            assert_eq!(encode(&w, &g, &v, EncodeParams { iters, tol: 0.0 }, &mut h, &mut s), iters);
            assert!(res(&h) <= prev * (1.0 + 1e-12), "{iters}: {} > {prev}", res(&h));
            prev = res(&h);
        }
        let ran = encode(&w, &g, &v, EncodeParams { iters: 10_000, tol: 1e-3 }, &mut h, &mut s);
        assert!((1..10_000).contains(&ran), "{ran}");
    }
}
