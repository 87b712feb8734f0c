//! The laser reduction a run uses (`env.reduction`, `env.laser_bins`,
//! `env.laser_beams`, `[env.nmf]`): [`ReductionSpec`] is what the configuration
//! says, [`Reducer`] the reducer built from it — min-pooling or NMF features —
//! which the actor, `train`, the experiments and the Python envs apply and whose
//! `reduce_space` bounds what the service accepts.

use crate::nmf::{NmfBasis, NmfConfig, NmfReducer, fit_basis, record_scans};
use crate::reduction::{MinPool, ReductionError, StateReducer};
use roam_sim::{BoxSpace, Env};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// `env.reduction`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ReductionKind {
    /// The minimum of each of `laser_bins` contiguous sectors.
    #[default]
    Minpool,
    /// `laser_bins` NMF features of a basis fitted on recorded scans.
    Nmf,
}

impl ReductionKind {
    pub fn as_str(self) -> &'static str {
        match self {
            ReductionKind::Minpool => "minpool",
            ReductionKind::Nmf => "nmf",
        }
    }
}

/// The reduction of the first `beams` observation entries into `bins` numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct ReductionSpec {
    pub kind: ReductionKind,
    pub beams: usize,
    pub bins: usize,
    pub nmf: NmfConfig,
}

impl ReductionSpec {
    /// The NMF basis of this spec, fitted on scans of `env` (a fresh copy of the
    /// run's env: the rollouts reseed it).
    pub fn fit_basis<E: Env>(&self, env: &mut E) -> Result<NmfBasis, ReductionError> {
        if self.beams > env.observation_space().dim() {
            return Err(ReductionError::Beams { beams: self.beams, obs_dim: env.observation_space().dim() });
        }
        let n = &self.nmf;
        let scans = record_scans(env, self.beams, n.scans, n.seed, n.scan_every);
        Ok(fit_basis(&scans, self.beams, self.bins, n.fit_iters, n.seed)?)
    }
}

/// A built reducer.
#[derive(Debug, Clone)]
pub enum Reducer {
    MinPool(MinPool),
    Nmf(NmfReducer),
}

impl Reducer {
    /// The reducer of `spec` for observations of `obs_dim`; NMF fits its basis on
    /// scans of `env` ([`ReductionSpec::fit_basis`]).
    pub fn build<E: Env>(spec: &ReductionSpec, obs_dim: usize, env: &mut E) -> Result<Self, ReductionError> {
        match spec.kind {
            ReductionKind::Minpool => Ok(Reducer::MinPool(MinPool::new(obs_dim, spec.beams, spec.bins)?)),
            ReductionKind::Nmf => Self::with_basis(spec, obs_dim, Arc::new(spec.fit_basis(env)?)),
        }
    }

    /// The reducer of `spec` with a given NMF basis (a saved one), checked against
    /// the spec's beams and bins; min-pooling ignores it.
    pub fn with_basis(
        spec: &ReductionSpec,
        obs_dim: usize,
        basis: Arc<NmfBasis>,
    ) -> Result<Self, ReductionError> {
        match spec.kind {
            ReductionKind::Minpool => Ok(Reducer::MinPool(MinPool::new(obs_dim, spec.beams, spec.bins)?)),
            ReductionKind::Nmf => {
                basis.check_shape(spec.beams, spec.bins)?;
                Ok(Reducer::Nmf(NmfReducer::new(obs_dim, basis, spec.nmf.encode_params())?))
            }
        }
    }

    /// The NMF basis, if this is the NMF reducer.
    pub fn nmf_basis(&self) -> Option<&Arc<NmfBasis>> {
        match self {
            Reducer::MinPool(_) => None,
            Reducer::Nmf(r) => Some(r.basis()),
        }
    }

    pub fn kind(&self) -> ReductionKind {
        match self {
            Reducer::MinPool(_) => ReductionKind::Minpool,
            Reducer::Nmf(_) => ReductionKind::Nmf,
        }
    }
}

impl StateReducer for Reducer {
    fn in_dim(&self) -> usize {
        match self {
            Reducer::MinPool(r) => r.in_dim(),
            Reducer::Nmf(r) => r.in_dim(),
        }
    }
    fn out_dim(&self) -> usize {
        match self {
            Reducer::MinPool(r) => r.out_dim(),
            Reducer::Nmf(r) => r.out_dim(),
        }
    }
    fn reduce(&self, obs: &[f32], out: &mut [f32]) {
        match self {
            Reducer::MinPool(r) => r.reduce(obs, out),
            Reducer::Nmf(r) => r.reduce(obs, out),
        }
    }
    fn reduce_space(&self, input: &BoxSpace) -> BoxSpace {
        match self {
            Reducer::MinPool(r) => r.reduce_space(input),
            Reducer::Nmf(r) => r.reduce_space(input),
        }
    }
}

/// Checks `[env]`'s reduction keys (shared by `roam_config` and the Python envs'
/// own `[env]` section): `[env.nmf]` always; with `reduction = "nmf"` a lidar
/// environment (`nav`) and `1 <= laser_bins <= MAX_RANK`.
pub fn validate_keys(
    at: &roam_config_core::KeyPath,
    reduction: ReductionKind,
    nav: bool,
    bins: usize,
    nmf: &NmfConfig,
) -> Result<(), roam_config_core::ConfigError> {
    use roam_config_core::check::ensure;
    roam_config_core::Validate::validate(nmf, &at.join("nmf"))?;
    if reduction == ReductionKind::Nmf {
        let why = "\"minpool\" unless env.kind = \"nav\" (NMF is fitted on lidar scans)";
        ensure(nav, at, "reduction", "\"nmf\"", why)?;
        let allowed =
            format!("1..={} with env.reduction = \"nmf\" (0 turns the reduction off)", crate::nmf::MAX_RANK);
        ensure((1..=crate::nmf::MAX_RANK).contains(&bins), at, "laser_bins", bins, &allowed)?;
    }
    Ok(())
}
