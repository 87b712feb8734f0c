//! NMF laser state (docs/paper.md §4, the paper's §3.1.1; `env.reduction = "nmf"`):
//! a basis `W` fitted on recorded scans ([`fit`]), checked and stored as a tensor
//! ([`basis`]), and the one encoder that turns a scan into its features with `W`
//! fixed ([`encode`], documented in docs/nmf.md), applied to
//! observations by [`NmfReducer`] wherever min-pooling runs. `[env.nmf]` holds its
//! settings ([`NmfConfig`]).

pub mod basis;
pub mod encode;
pub mod fit;
mod reducer;

pub use basis::{BASIS_TENSOR, BasisError, MAX_RANK, NmfBasis};
pub use encode::{EncodeParams, encode, gram, start};
pub use fit::{fit_basis, record_scans};
pub use reducer::NmfReducer;

use roam_config_core::check::{in_range, within};
use roam_config_core::{ConfigError, KeyPath, Validate};
use serde::{Deserialize, Serialize};

/// `[env.nmf]`: how the basis is fitted and how a scan is encoded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NmfConfig {
    /// Scans recorded for the fit (random-action rollouts of the configured scene).
    pub scans: usize,
    /// One scan every this many steps of a rollout.
    pub scan_every: usize,
    /// Lee–Seung sweeps of the fit.
    pub fit_iters: usize,
    /// Seed of the rollouts and of the initial factors.
    pub seed: u64,
    /// The encoder's most sweeps per scan.
    pub encode_iters: usize,
    /// The encoder stops when a sweep changes `h` by at most this relative L1 amount.
    pub encode_tol: f64,
}

impl Default for NmfConfig {
    fn default() -> Self {
        Self { scans: 2000, scan_every: 4, fit_iters: 200, seed: 0, encode_iters: 20, encode_tol: 1e-3 }
    }
}

impl NmfConfig {
    pub fn encode_params(&self) -> EncodeParams {
        EncodeParams { iters: self.encode_iters, tol: self.encode_tol }
    }
}

impl Validate for NmfConfig {
    fn validate(&self, at: &KeyPath) -> Result<(), ConfigError> {
        in_range(at, "scans", self.scans, 1, 1_000_000)?;
        in_range(at, "scan_every", self.scan_every, 1, 10_000)?;
        in_range(at, "fit_iters", self.fit_iters, 1, 100_000)?;
        in_range(at, "encode_iters", self.encode_iters, 1, 10_000)?;
        within(at, "encode_tol", self.encode_tol, 0.0, 0.5)
    }
}
