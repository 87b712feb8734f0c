//! Non-negative matrix factorisation with the Lee–Seung multiplicative update
//! rules (docs/paper.md §4): `V ≈ W·H` with `V` (n × s, non-negative), `W` (n × r),
//! `H` (r × s), all entries ≥ 0.
//!
//! Used twice: laser-scan reduction (`V`'s columns are scans of `n` beams; a
//! scan `v` reduces to the `r` features `h = transform(v)`, see
//! [`crate::scan_reduction`]) and the compression matrix of VDC-NMF
//! ([`crate::pomdp::compression`]).
//!
//! Updates (Lee & Seung 2001), for the Frobenius objective `‖V − WH‖²`:
//! `H ← H ⊙ (WᵀV) ⊘ (WᵀWH)`, `W ← W ⊙ (VHᵀ) ⊘ (WHHᵀ)`; for the generalised KL
//! divergence `D(V‖WH) = Σ V log(V/WH) − V + WH`:
//! `H_aμ ← H_aμ · Σ_i W_ia V_iμ/(WH)_iμ / Σ_i W_ia`,
//! `W_ia ← W_ia · Σ_μ H_aμ V_iμ/(WH)_iμ / Σ_μ H_aμ`.
//! Each update is a majorise–minimise step, so the objective never increases, and
//! multiplying non-negative numbers keeps the factors non-negative. A zero
//! denominator only arises with a zero numerator (a zero row/column), and then the
//! entry is left as it is (no `ε` is added, which would break monotonicity).
//!
//! The products run on nalgebra ([`crate::dense::Matrix`] is its `DMatrix<f64>`).
//! Encoding a scan with `W` fixed ([`Nmf::transform_into`]) is roam's one NMF
//! encoder, `roam_rl::nmf::encode` (the policy's NMF state uses it too), in caller
//! buffers, so transforming a scan allocates nothing.

use crate::dense::{Matrix, mul_vec};
use crate::error::PlanError;
use roam_rl::nmf::{EncodeParams, encode, gram};

/// The objective the updates minimise.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Objective {
    /// `‖V − WH‖²_F`.
    #[default]
    Frobenius,
    /// Generalised Kullback–Leibler divergence `D(V‖WH)`.
    KullbackLeibler,
}

/// NMF parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct NmfConfig {
    /// `r`: the number of features. Default: `20` (the paper's laser dimension).
    pub rank: usize,
    /// Update sweeps (one H and one W update each). Default: `300`.
    pub iters: usize,
    pub objective: Objective,
    /// Seed of the initial factors. Default: `0`.
    pub seed: u64,
}

impl Default for NmfConfig {
    fn default() -> Self {
        Self { rank: 20, iters: 300, objective: Objective::Frobenius, seed: 0 }
    }
}

/// A fitted basis `W` (what [`Nmf::transform`] needs).
#[derive(Debug, Clone, PartialEq)]
pub struct Nmf {
    w: Matrix,
    /// `W` row-major (n × r): the encoder's layout.
    w_rows: Vec<f64>,
    /// `WᵀW` (r × r, row-major, `roam_rl::nmf::gram`), cached for [`Nmf::transform`].
    wtw: Vec<f64>,
}

/// The result of [`fit`].
#[derive(Debug, Clone, PartialEq)]
pub struct NmfFit {
    pub model: Nmf,
    pub h: Matrix,
    /// Final objective value (`‖V − WH‖_F` for Frobenius, `D(V‖WH)` for KL).
    pub error: f64,
    /// Objective after each sweep (non-increasing).
    pub history: Vec<f64>,
}

/// SplitMix64: a tiny seeded generator for the initial factors (keeps this file
/// free of crate dependencies).
fn splitmix(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

fn check_input(v: &Matrix, rank: usize) -> Result<(), PlanError> {
    if rank == 0 || rank > v.nrows().max(1) * v.ncols().max(1) {
        return Err(PlanError::config("rank", rank, "1 ..= rows·cols of V"));
    }
    if v.nrows() == 0 || v.ncols() == 0 {
        return Err(PlanError::shape("V (non-empty)", 1, 0));
    }
    if let Some(x) = v.iter().find(|x| !(x.is_finite() && **x >= 0.0)) {
        return Err(PlanError::Distribution(format!(
            "NMF input has an entry {x}; entries must be finite and ≥ 0"
        )));
    }
    Ok(())
}

/// `V ≈ W·H` by multiplicative updates; returns `(W, H, error)` via [`NmfFit`].
pub fn fit(v: &Matrix, cfg: &NmfConfig) -> Result<NmfFit, PlanError> {
    check_input(v, cfg.rank)?;
    let (n, s, r) = (v.nrows(), v.ncols(), cfg.rank);
    // Initial entries uniform in (0.5, 1.5)·√(mean V / r): W·H then has about V's
    // scale, and no entry starts at 0 (a zero never moves under the updates).
    let mean = v.sum() / (n * s) as f64;
    let scale = (mean.max(1e-12) / r as f64).sqrt();
    let mut st = cfg.seed ^ 0x6e6d_665f_696e_6974;
    // Drawn in row-major order, W's entries first: the same factors for a seed as
    // before the move to nalgebra's column-major storage.
    let mut w = Matrix::from_row_iterator(n, r, (0..n * r).map(|_| scale * (0.5 + splitmix(&mut st))));
    let mut h = Matrix::from_row_iterator(r, s, (0..r * s).map(|_| scale * (0.5 + splitmix(&mut st))));
    let mut history = Vec::with_capacity(cfg.iters);
    for _ in 0..cfg.iters {
        match cfg.objective {
            Objective::Frobenius => {
                let num = w.tr_mul(v); // WᵀV
                let den = w.tr_mul(&w) * &h; // WᵀWH
                scale_by(&mut h, &num, &den);
                let num = v * h.transpose(); // VHᵀ
                let den = &w * (&h * h.transpose()); // WHHᵀ
                scale_by(&mut w, &num, &den);
            }
            Objective::KullbackLeibler => {
                kl_update_h(v, &w, &mut h);
                kl_update_w(v, &mut w, &h);
            }
        }
        history.push(objective(v, &w, &h, cfg.objective));
    }
    let error = history.last().copied().unwrap_or_else(|| objective(v, &w, &h, cfg.objective));
    Ok(NmfFit { model: Nmf::with_basis(w), h, error, history })
}

/// `(W, H, ‖V − WH‖_F)` with the Frobenius updates and seed 0.
pub fn factorize(v: &Matrix, rank: usize, iters: usize) -> Result<(Matrix, Matrix, f64), PlanError> {
    let f = fit(v, &NmfConfig { rank, iters, ..Default::default() })?;
    Ok((f.model.w, f.h, f.error))
}

/// `x ← x ⊙ num ⊘ den` (entries with `den = 0` kept).
fn scale_by(x: &mut Matrix, num: &Matrix, den: &Matrix) {
    for ((x, n), d) in x.iter_mut().zip(num.iter()).zip(den.iter()) {
        if *d > 0.0 {
            *x *= n / d;
        }
    }
}

fn kl_update_h(v: &Matrix, w: &Matrix, h: &mut Matrix) {
    let ratio = kl_ratio(v, &(w * &*h));
    let num = w.tr_mul(&ratio); // Σ_i W_ia V_iμ/(WH)_iμ
    let colsum: Vec<f64> = w.column_iter().map(|c| c.sum()).collect();
    for a in 0..h.nrows() {
        if colsum[a] > 0.0 {
            for m in 0..h.ncols() {
                h[(a, m)] *= num[(a, m)] / colsum[a];
            }
        }
    }
}

fn kl_update_w(v: &Matrix, w: &mut Matrix, h: &Matrix) {
    let ratio = kl_ratio(v, &(&*w * h));
    let num = ratio * h.transpose(); // Σ_μ V_iμ/(WH)_iμ H_aμ
    let rowsum: Vec<f64> = h.row_iter().map(|r| r.sum()).collect();
    for i in 0..w.nrows() {
        for a in 0..w.ncols() {
            if rowsum[a] > 0.0 {
                w[(i, a)] *= num[(i, a)] / rowsum[a];
            }
        }
    }
}

/// `V ⊘ WH` with `0/0 = 0`.
fn kl_ratio(v: &Matrix, wh: &Matrix) -> Matrix {
    let mut r = v.clone();
    for (x, d) in r.iter_mut().zip(wh.iter()) {
        *x = if *d > 0.0 { *x / d } else { 0.0 };
    }
    r
}

/// The objective value: `‖V − WH‖_F` or `D(V‖WH)`.
pub fn objective(v: &Matrix, w: &Matrix, h: &Matrix, obj: Objective) -> f64 {
    let wh = w * h;
    match obj {
        Objective::Frobenius => (v - wh).norm(),
        Objective::KullbackLeibler => {
            v.iter().zip(wh.iter()).map(|(a, b)| if *a > 0.0 { a * (a / b).ln() - a + b } else { *b }).sum()
        }
    }
}

impl Nmf {
    /// A model from a given basis (n × r, non-negative).
    pub fn from_basis(w: Matrix) -> Result<Nmf, PlanError> {
        check_input(&w, w.ncols().max(1))?;
        Ok(Nmf::with_basis(w))
    }

    fn with_basis(w: Matrix) -> Nmf {
        let w_rows: Vec<f64> = w.row_iter().flat_map(|r| r.iter().copied().collect::<Vec<_>>()).collect();
        let wtw = gram(&w_rows, w.nrows(), w.ncols());
        Nmf { w, w_rows, wtw }
    }
    pub fn basis(&self) -> &Matrix {
        &self.w
    }
    /// `n`: the input dimension.
    pub fn input_dim(&self) -> usize {
        self.w.nrows()
    }
    pub fn rank(&self) -> usize {
        self.w.ncols()
    }

    /// `h = argmin_{h ≥ 0} ‖v − Wh‖²` (W fixed) by `iters` multiplicative updates:
    /// roam's one NMF encoder, `roam_rl::nmf::encode` (with no early stop), the same
    /// rule as `fit`'s H step, so the residual never increases.
    pub fn transform(&self, v: &[f64], iters: usize) -> Vec<f64> {
        let mut h = vec![0.0; self.rank()];
        let mut scratch = vec![0.0; 2 * self.rank()];
        self.transform_into(v, iters, &mut h, &mut scratch);
        h
    }

    /// [`Nmf::transform`] into caller buffers (`v`: [`Nmf::input_dim`], `h`: r,
    /// `scratch`: 2r); no allocation. Panics on other lengths.
    pub fn transform_into(&self, v: &[f64], iters: usize, h: &mut [f64], scratch: &mut [f64]) {
        encode(&self.w_rows, &self.wtw, v, EncodeParams { iters, tol: 0.0 }, h, scratch);
    }

    /// `W·h`.
    pub fn reconstruct(&self, h: &[f64]) -> Vec<f64> {
        mul_vec(&self.w, h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dense::from_row_major;

    fn random_nonneg(rows: usize, cols: usize, seed: u64) -> Matrix {
        let mut st = seed;
        Matrix::from_row_iterator(rows, cols, (0..rows * cols).map(|_| splitmix(&mut st)))
    }

    #[test]
    fn objective_never_increases_and_factors_stay_nonnegative() {
        for objective in [Objective::Frobenius, Objective::KullbackLeibler] {
            for seed in 0..4 {
                let v = random_nonneg(30, 40, 100 + seed);
                let f = fit(&v, &NmfConfig { rank: 5, iters: 150, objective, seed }).unwrap();
                for w in f.history.windows(2) {
                    assert!(
                        w[1] <= w[0] * (1.0 + 1e-12) + 1e-12,
                        "{objective:?} seed {seed}: {} → {}",
                        w[0],
                        w[1]
                    );
                }
                assert!(f.history[149] < 0.9 * f.history[0]);
                assert!(f.model.basis().iter().chain(f.h.iter()).all(|x| *x >= 0.0));
            }
        }
    }

    #[test]
    fn recovers_an_exactly_low_rank_matrix() {
        let (w0, h0) = (random_nonneg(20, 3, 1), random_nonneg(3, 50, 2));
        let v = &w0 * &h0;
        let (w, h, err) = factorize(&v, 3, 2000).unwrap();
        assert!(err / v.norm() < 1e-2, "relative error {}", err / v.norm());
        assert_eq!((w.nrows(), w.ncols(), h.nrows(), h.ncols()), (20, 3, 3, 50));
        // Same seed, same factors.
        let (w2, _, err2) = factorize(&v, 3, 2000).unwrap();
        assert_eq!((w, err), (w2, err2));
    }

    #[test]
    fn transform_matches_fit_and_reduces_residual() {
        let v = random_nonneg(24, 60, 7);
        let f = fit(&v, &NmfConfig { rank: 6, iters: 400, ..Default::default() }).unwrap();
        let col: Vec<f64> = v.column(3).iter().copied().collect();
        let res = |h: &[f64]| {
            f.model.reconstruct(h).iter().zip(&col).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt()
        };
        let mut prev = f64::INFINITY;
        for iters in [0, 5, 50, 500] {
            let h = f.model.transform(&col, iters);
            assert!(h.iter().all(|x| *x >= 0.0));
            let r = res(&h);
            assert!(r <= prev * (1.0 + 1e-12), "{iters}: {r} > {prev}");
            prev = r;
        }
        // With enough iterations, transform's fit of a training column is as good as fit's H.
        assert!(prev <= res(f.h.column(3).as_slice()) * 1.05 + 1e-9);
    }

    #[test]
    fn bad_input_is_rejected() {
        let v = from_row_major(2, 2, &[1.0, -1.0, 0.0, 2.0]).unwrap();
        assert!(
            fit(&v, &NmfConfig { rank: 1, ..Default::default() }).unwrap_err().to_string().contains("-1")
        );
        let v = random_nonneg(3, 3, 0);
        assert!(
            fit(&v, &NmfConfig { rank: 0, ..Default::default() }).unwrap_err().to_string().contains("rank")
        );
    }
}
