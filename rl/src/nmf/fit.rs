//! Fitting the laser basis: scans recorded from seeded random-action rollouts
//! ([`record_scans`]) factorised by the Lee–Seung multiplicative updates for
//! `‖V − WH‖²_F` ([`fit_basis`]), `V` = the scans as columns (beams × scans).
//!
//! Every process that reduces or bounds observations (`train`, and in `up` the
//! learner, the inference server and each actor) fits the basis itself from the
//! configuration: the rollouts are the simulator's (bit-reproducible per seed) and
//! the arithmetic here is plain scalar IEEE in a fixed order (no BLAS kernel chosen
//! by the CPU, no fused multiply-add), so every host gets the same bits, and
//! actors on other hosts need no file. The run directory keeps the basis anyway
//! (`<run>/nmf_basis.safetensors` and every checkpoint): resuming uses the saved
//! basis, and the learner refuses a saved basis that differs from the fitted one.
//! `roam_plan::nmf` is the general factorisation (KL objective, VDC-NMF's large
//! matrices on nalgebra); this file fits the one basis the policy's state uses.

use super::basis::{BasisError, NmfBasis};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use roam_sim::Env;

/// `count` scans (the first `beams` observation entries) as one row-major
/// `count × beams` buffer: episodes of `env.reset(Some(seed + e))` driven by
/// uniformly random actions (ChaCha8 from `seed`), one scan every `every` steps.
pub fn record_scans<E: Env>(env: &mut E, beams: usize, count: usize, seed: u64, every: usize) -> Vec<f32> {
    let mut obs = vec![0.0f32; env.observation_space().dim()];
    let (low, high) = (env.action_space().low.clone(), env.action_space().high.clone());
    let mut act = vec![0.0f32; low.len()];
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(count * beams);
    let mut episode = 0;
    while out.len() < count * beams {
        env.reset(Some(seed.wrapping_add(episode)), &mut obs);
        episode += 1;
        for t in 0usize.. {
            if t % every.max(1) == 0 {
                out.extend_from_slice(&obs[..beams]);
                if out.len() == count * beams {
                    break;
                }
            }
            for ((a, lo), hi) in act.iter_mut().zip(&low).zip(&high) {
                *a = lo + (hi - lo) * rng.random::<f32>();
            }
            if env.step(&act, &mut obs).done() {
                break;
            }
        }
    }
    out
}

/// SplitMix64 in `[0, 1)`: the initial factors.
fn splitmix(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

/// `y += a · x`.
fn axpy(y: &mut [f64], a: f64, x: &[f64]) {
    for (y, x) in y.iter_mut().zip(x) {
        *y += a * x;
    }
}

fn dot(x: &[f64], y: &[f64]) -> f64 {
    x.iter().zip(y).fold(0.0, |s, (a, b)| s + a * b)
}

/// `x ← x · num / den` where `den > 0` (a zero denominator comes with a zero numerator).
fn scale_by(x: &mut [f64], num: &[f64], den: &[f64]) {
    for ((x, n), d) in x.iter_mut().zip(num).zip(den) {
        if *d > 0.0 {
            *x *= n / d;
        }
    }
}

/// The NMF basis of rank `rank` of `scans` (row-major `count × beams`, entries
/// clamped at 0) after `iters` sweeps (one H and one W update each) from factors
/// uniform in `(0.5, 1.5) · √(mean V / rank)` (SplitMix64 from `seed`); each column
/// of W is then scaled to a maximum of 1, so a feature is on the scale of a range.
pub fn fit_basis(
    scans: &[f32],
    beams: usize,
    rank: usize,
    iters: usize,
    seed: u64,
) -> Result<NmfBasis, BasisError> {
    let count = scans.len() / beams.max(1);
    if rank == 0 || rank > beams || count == 0 {
        return Err(BasisError::Rank { beams, rank, max: beams.min(super::basis::MAX_RANK) });
    }
    let v: Vec<f64> = scans[..count * beams].iter().map(|x| f64::from(x.max(0.0))).collect();
    let scale = ((v.iter().sum::<f64>() / v.len() as f64).max(1e-12) / rank as f64).sqrt();
    let mut st = seed ^ 0x6e6d_665f_6c61_7365;
    let mut init = |len: usize| -> Vec<f64> { (0..len).map(|_| scale * (0.5 + splitmix(&mut st))).collect() };
    // W column by column (rank × beams), H scan by scan (count × rank).
    let (mut w, mut h) = (init(rank * beams), init(count * rank));
    for _ in 0..iters {
        update_h(&v, &w, &mut h, beams, rank);
        update_w(&v, &mut w, &h, beams, rank);
    }
    for col in w.chunks_exact_mut(beams) {
        let max = col.iter().fold(0.0f64, |m, x| m.max(*x));
        if max > 0.0 {
            col.iter_mut().for_each(|x| *x /= max);
        }
    }
    let rows: Vec<f32> = (0..beams)
        .flat_map(|i| (0..rank).map(move |a| (i, a)))
        .map(|(i, a)| w[a * beams + i] as f32)
        .collect();
    NmfBasis::from_rows(beams, rank, &rows)
}

/// `H ← H ⊙ (WᵀV) ⊘ (WᵀW H)`, scan by scan.
fn update_h(v: &[f64], w: &[f64], h: &mut [f64], n: usize, r: usize) {
    let g: Vec<f64> = (0..r * r).map(|k| dot(&w[(k / r) * n..][..n], &w[(k % r) * n..][..n])).collect();
    let (mut num, mut den) = (vec![0.0; r], vec![0.0; r]);
    for (vj, hj) in v.chunks_exact(n).zip(h.chunks_exact_mut(r)) {
        for a in 0..r {
            num[a] = dot(&w[a * n..(a + 1) * n], vj);
            den[a] = dot(&g[a * r..(a + 1) * r], hj);
        }
        scale_by(hj, &num, &den);
    }
}

/// `W ← W ⊙ (V Hᵀ) ⊘ (W H Hᵀ)`, column by column.
fn update_w(v: &[f64], w: &mut [f64], h: &[f64], n: usize, r: usize) {
    let (mut num, mut hht) = (vec![0.0; r * n], vec![0.0; r * r]);
    for (vj, hj) in v.chunks_exact(n).zip(h.chunks_exact(r)) {
        for a in 0..r {
            axpy(&mut num[a * n..(a + 1) * n], hj[a], vj);
            axpy(&mut hht[a * r..(a + 1) * r], hj[a], hj);
        }
    }
    let mut den = vec![0.0; r * n];
    for a in 0..r {
        for b in 0..r {
            axpy(&mut den[a * n..(a + 1) * n], hht[b * r + a], &w[b * n..(b + 1) * n]);
        }
    }
    scale_by(w, &num, &den);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nmf::{EncodeParams, NmfReducer};
    use crate::reduction::StateReducer;
    use roam_sim::nav::{NavConfig, NavEnv};
    use std::sync::Arc;

    fn scans(seed: u64) -> (NavEnv, Vec<f32>) {
        let mut env = NavEnv::new(NavConfig { beams: 30, scene: 1, ..NavConfig::default() }).unwrap();
        let s = record_scans(&mut env, 30, 300, seed, 4);
        (env, s)
    }

    #[test]
    fn the_fit_is_deterministic_and_reconstructs_held_out_scans_better_than_min_pooling() {
        let (_, s) = scans(0);
        assert_eq!(s.len(), 300 * 30);
        assert!(s.iter().all(|x| x.is_finite() && *x >= 0.0 && *x <= 1.0));
        let a = fit_basis(&s, 30, 6, 100, 1).unwrap();
        assert_eq!(a, fit_basis(&s, 30, 6, 100, 1).unwrap());
        assert_ne!(a, fit_basis(&s, 30, 6, 100, 2).unwrap());
        assert_ne!(s, scans(1).1);
        // Columns scaled to a maximum of 1.
        for k in 0..6 {
            assert_eq!((0..30).map(|i| a.w()[i * 6 + k]).fold(0.0f32, f32::max), 1.0);
        }
        // Encoded and reconstructed, held-out scans keep most of their shape.
        let (_, test) = scans(99);
        let (mut h, mut scratch) = (vec![0.0f32; 6], vec![0.0f32; 12]);
        // Against min-pooling into 6 sectors of 5 beams, each beam given its sector's minimum.
        let (mut err, mut pool, mut norm) = (0.0f64, 0.0f64, 0.0f64);
        for v in test.chunks(30) {
            crate::nmf::encode(
                a.w(),
                a.gram(),
                v,
                EncodeParams { iters: 200, tol: 0.0 },
                &mut h,
                &mut scratch,
            );
            for i in 0..30 {
                let rec: f32 = (0..6).map(|k| a.w()[i * 6 + k] * h[k]).sum();
                let min = v[i / 5 * 5..i / 5 * 5 + 5].iter().fold(f32::INFINITY, |m, x| m.min(*x));
                err += f64::from(rec - v[i]).powi(2);
                pool += f64::from(min - v[i]).powi(2);
                norm += f64::from(v[i]).powi(2);
            }
        }
        let (err, pool) = ((err / norm).sqrt(), (pool / norm).sqrt());
        assert!(err < 0.8 * pool && err < 0.35, "relative error {err}, min-pooling's {pool}");
    }

    #[test]
    fn reduced_space_bounds_every_encoding() {
        let (env, s) = scans(3);
        let basis = Arc::new(fit_basis(&s, 30, 5, 80, 0).unwrap());
        let raw = env.observation_space().dim();
        let bounds = env.config().bounds().obs;
        for iters in [0, 1, 3, 100] {
            let r = NmfReducer::new(raw, basis.clone(), EncodeParams { iters, tol: 1e-4 }).unwrap();
            let space = r.reduce_space(&bounds);
            let mut out = vec![0.0; r.out_dim()];
            let mut obs = bounds.high.clone();
            r.reduce(&obs, &mut out);
            assert!(space.contains(&out), "iters {iters}: {out:?} outside {space:?}");
            for v in s.chunks(30).take(100) {
                obs[..30].copy_from_slice(v);
                r.reduce(&obs, &mut out);
                assert!(space.contains(&out) && out[..5].iter().all(|x| *x >= 0.0), "{out:?}");
                assert_eq!(out[5..], obs[30..]);
            }
        }
    }

    #[test]
    fn a_bad_basis_is_refused_with_the_entry() {
        use crate::nmf::{BasisError, NmfBasis};
        let mut w = vec![0.5f32; 12];
        assert!(NmfBasis::from_rows(4, 3, &w).is_ok());
        w[7] = -0.1;
        assert_eq!(
            NmfBasis::from_rows(4, 3, &w).unwrap_err(),
            BasisError::Entry { beam: 2, feature: 1, value: -0.1 }
        );
        w[7] = f32::NAN;
        assert!(NmfBasis::from_rows(4, 3, &w).unwrap_err().to_string().contains("W[2][1] = NaN"));
        let w: Vec<f32> = (0..12).map(|i| if i % 3 == 2 { 0.0 } else { 1.0 }).collect();
        assert_eq!(NmfBasis::from_rows(4, 3, &w).unwrap_err(), BasisError::ZeroColumn { feature: 2 });
        assert!(matches!(NmfBasis::from_rows(4, 3, &[1.0; 11]), Err(BasisError::Size { got: 11, .. })));
        assert!(matches!(NmfBasis::from_rows(2, 3, &[1.0; 6]), Err(BasisError::Rank { .. })));
        let b = NmfBasis::from_rows(4, 3, &[1.0; 12]).unwrap();
        assert!(b.check_shape(4, 2).unwrap_err().to_string().contains("needs 4 × 2"));
    }
}
