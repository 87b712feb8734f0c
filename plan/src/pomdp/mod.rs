//! Discrete POMDPs and belief-space reduction (docs/paper.md §4, paper §3.1.1).
//!
//! * [`Pomdp`] — the flat model: `T(s'|s,a)` (sparse rows), `O(z|s',a)`,
//!   `R(s,a)`, discount; states carry the factor sizes of a factored model so
//!   beliefs can be marginalised per variable (eq. 14).
//! * [`factored`] — the decomposable (DBN) representation: per-variable
//!   conditional probability tables `P(X_i' | parents(X_i'), a)`, an observation
//!   CPT over next-state variables, and additive reward terms; flattened into a
//!   [`Pomdp`] by the product rule `P(X₁…X_n) = Π P(X_i | parents)`.
//! * [`belief`] — belief update (eq. 17 exact and pruned), the zero-probability
//!   pruning sets `ω(b)` (eq. 14) and `ω'(b)` (eq. 15), `P(z|a,b)` (eq. 16).
//! * [`compression`] — linear belief compression `b̃ = F b`: lossless Krylov
//!   (value-directed compression, Poupart & Boutilier 2002) and the lossy
//!   non-negative VDC-NMF; policy evaluation in the compressed space and the
//!   accumulated error bound (eq. 18).
//! * [`corridor`] — a small navigation-flavoured test model.
//! * [`study`] — what each reduction buys and costs on it (`orchestrator experiment pomdp`).

pub mod belief;
pub mod compression;
pub mod corridor;
pub mod factored;
pub mod study;

use crate::dense::Matrix;
use crate::error::PlanError;

/// A negative or NaN probability.
pub(crate) fn bad_prob(p: f64) -> bool {
    p.is_nan() || p < 0.0
}

/// A flat discrete POMDP.
#[derive(Debug, Clone, PartialEq)]
pub struct Pomdp {
    /// Sizes of the state variables (mixed radix, variable 0 varies fastest);
    /// `[n]` for an unfactored model.
    pub dims: Vec<usize>,
    pub n_states: usize,
    pub n_actions: usize,
    pub n_obs: usize,
    /// `trans[a][s] = [(s', T(s'|s,a))]`, non-zero entries only, `s'` ascending.
    pub trans: Vec<Vec<Vec<(usize, f64)>>>,
    /// `obs[a]` is `n_states × n_obs`: `O(z | s', a)`.
    pub obs: Vec<Matrix>,
    /// `reward[a][s] = R(s, a)`.
    pub reward: Vec<Vec<f64>>,
    pub discount: f64,
}

impl Pomdp {
    /// Checks shapes, non-negativity and that every distribution sums to 1 (±1e-9).
    pub fn validate(&self) -> Result<(), PlanError> {
        let n = self.n_states;
        if self.dims.iter().product::<usize>() != n {
            return Err(PlanError::shape("product of state variable sizes", n, self.dims.iter().product()));
        }
        if !(self.discount.is_finite() && (0.0..1.0).contains(&self.discount)) {
            return Err(PlanError::config("discount", self.discount, "[0, 1)"));
        }
        for a in 0..self.n_actions {
            for s in 0..n {
                let row = &self.trans[a][s];
                let sum: f64 = row.iter().map(|e| e.1).sum();
                if row.iter().any(|e| e.0 >= n || bad_prob(e.1)) || (sum - 1.0).abs() > 1e-9 {
                    return Err(PlanError::Distribution(format!("T(·|s={s}, a={a}) sums to {sum}")));
                }
                let sum: f64 = self.obs[a].row(s).iter().sum();
                if self.obs[a].row(s).iter().any(|p| bad_prob(*p)) || (sum - 1.0).abs() > 1e-9 {
                    return Err(PlanError::Distribution(format!("O(·|s'={s}, a={a}) sums to {sum}")));
                }
            }
            if self.reward[a].len() != n {
                return Err(PlanError::shape("reward vector", n, self.reward[a].len()));
            }
        }
        Ok(())
    }

    /// The values of the state variables of flat state `s` (variable 0 fastest).
    pub fn state_values(&self, mut s: usize) -> Vec<usize> {
        self.dims
            .iter()
            .map(|d| {
                let v = s % d;
                s /= d;
                v
            })
            .collect()
    }

    /// The flat index of the variable values `x`.
    pub fn state_index(&self, x: &[usize]) -> usize {
        x.iter().zip(&self.dims).rev().fold(0, |acc, (v, d)| acc * d + v)
    }

    /// `(G^{a,z} α)(s) = Σ_{s'} T(s'|s,a) O(z|s',a) α(s')`: the backward operator of
    /// an α-vector (one step of a conditional plan).
    pub fn backup(&self, a: usize, z: usize, alpha: &[f64]) -> Vec<f64> {
        (0..self.n_states)
            .map(|s| self.trans[a][s].iter().map(|&(s2, p)| p * self.obs[a][(s2, z)] * alpha[s2]).sum())
            .collect()
    }
}
