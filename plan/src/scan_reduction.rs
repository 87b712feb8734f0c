//! Laser-scan reduction compared (docs/paper.md §4): NMF features (Lee–Seung,
//! [`crate::nmf`]) against min-pooling into the same number of bins (the rl
//! crate's reducer), on scans recorded from NavEnv.
//!
//! Both reductions map a scan of `N` normalised ranges to `r` numbers; the
//! comparison is the reconstruction error on held-out scans: NMF reconstructs
//! `W·h`, min-pooling repeats each bin's minimum over the bin's beams. (Min-pooling
//! is conservative by design — it keeps the nearest obstacle of every sector — so
//! a lower reconstruction error for NMF says NMF keeps more of the scan, not that
//! it is the safer input for a policy.)

use crate::dense::{Matrix, from_columns};
use crate::error::PlanError;
use crate::nmf::{NmfConfig, fit};
use crate::policy::{GoToGoal, LocalPolicy};
use roam_sim::Env;
use roam_sim::nav::NavEnv;

/// Records `count` scans (the first `beams` observation entries, ranges
/// normalised to (0, 1]) as the columns of a `beams × count` matrix: episodes of
/// `NavEnv::reset(Some(seed + e))` driven by the go-to-goal controller, one scan
/// every `every` steps.
pub fn record_scans(env: &NavEnv, count: usize, seed: u64, every: usize) -> Matrix {
    let mut env = env.clone();
    let n = env.config().beams;
    let mut obs = vec![0.0f32; env.config().obs_dim()];
    let mut act = [0.0f32; 2];
    let mut policy = GoToGoal::default();
    let mut cols = Vec::with_capacity(count);
    let mut episode = 0;
    while cols.len() < count {
        env.reset(Some(seed + episode), &mut obs);
        episode += 1;
        for t in 0.. {
            if t % every.max(1) == 0 {
                cols.push(obs[..n].iter().map(|x| *x as f64).collect::<Vec<_>>());
                if cols.len() == count {
                    break;
                }
            }
            policy.act(&obs, &mut act);
            if env.step(&act, &mut obs).done() {
                break;
            }
        }
    }
    from_columns(&cols).expect("equal scan lengths")
}

/// Min-pooling of `scan` into `bins` contiguous bins (bin `b` covers beams
/// `⌊bN/r⌋ .. ⌊(b+1)N/r⌋`), and its reconstruction (each beam gets its bin's min).
pub fn min_pool_reconstruct(scan: &[f64], bins: usize) -> Vec<f64> {
    let n = scan.len();
    let mut out = vec![0.0; n];
    for b in 0..bins {
        let (lo, hi) = (b * n / bins, (b + 1) * n / bins);
        let m = scan[lo..hi].iter().copied().fold(f64::INFINITY, f64::min);
        out[lo..hi].fill(m);
    }
    out
}

/// Relative reconstruction errors `‖V − V̂‖_F / ‖V‖_F` on held-out scans.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReductionComparison {
    pub beams: usize,
    pub features: usize,
    pub train_scans: usize,
    pub test_scans: usize,
    pub nmf_error: f64,
    pub min_pool_error: f64,
}

/// Fits NMF of rank `features` on `train`, reduces each `test` scan with
/// `transform` (200 updates), and compares with min-pooling into `features` bins.
pub fn compare_reductions(
    train: &Matrix,
    test: &Matrix,
    features: usize,
    iters: usize,
) -> Result<ReductionComparison, PlanError> {
    if train.nrows() != test.nrows() {
        return Err(PlanError::shape("test scan length", train.nrows(), test.nrows()));
    }
    if features == 0 || features > train.nrows() {
        return Err(PlanError::config("features", features, &format!("1 ..= beams = {}", train.nrows())));
    }
    let f = fit(train, &NmfConfig { rank: features, iters, ..Default::default() })?;
    let (mut nmf2, mut pool2, mut norm2) = (0.0, 0.0, 0.0);
    for j in 0..test.ncols() {
        let col = test.column(j);
        let v = col.as_slice();
        let rec = f.model.reconstruct(&f.model.transform(v, 200));
        let pool = min_pool_reconstruct(v, features);
        for i in 0..v.len() {
            nmf2 += (rec[i] - v[i]).powi(2);
            pool2 += (pool[i] - v[i]).powi(2);
            norm2 += v[i] * v[i];
        }
    }
    Ok(ReductionComparison {
        beams: train.nrows(),
        features,
        train_scans: train.ncols(),
        test_scans: test.ncols(),
        nmf_error: (nmf2 / norm2).sqrt(),
        min_pool_error: (pool2 / norm2).sqrt(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use roam_sim::nav::{NavConfig, Scene};

    #[test]
    fn min_pool_keeps_the_nearest_return_per_bin() {
        let scan = [0.9, 0.2, 0.5, 1.0, 0.7, 0.3];
        assert_eq!(min_pool_reconstruct(&scan, 3), vec![0.2, 0.2, 0.5, 0.5, 0.3, 0.3]);
        assert_eq!(min_pool_reconstruct(&scan, 6), scan.to_vec());
    }

    #[test]
    fn nmf_reconstructs_navenv_scans_better_than_min_pooling() {
        let env = NavEnv::with_scene(NavConfig::default(), Scene::builtin(2).unwrap()).unwrap();
        let train = record_scans(&env, 300, 0, 5);
        let test = record_scans(&env, 100, 10_000, 5);
        assert_eq!((train.nrows(), train.ncols()), (60, 300));
        assert!(train.iter().all(|x| *x > 0.0 && *x <= 1.0));
        for features in [5, 20] {
            let c = compare_reductions(&train, &test, features, 150).unwrap();
            // Measured (train seed 0, test seed 10000): 5 → 0.35 vs 0.62, 20 → 0.19 vs 0.29;
            // the command-line comparison: docs/results.md, "Scan reduction". Margin: NMF ≥ 25 % better.
            assert!(c.nmf_error < 0.75 * c.min_pool_error, "{c:?}");
        }
    }
}
