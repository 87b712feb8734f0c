//! [`NmfReducer`]: the laser reduction by NMF features — the first `beams`
//! observation entries become the `rank` features of [`super::encode()`] for a
//! fixed basis, the rest of the observation passes through (as with min-pooling).

use super::basis::{MAX_RANK, NmfBasis};
use super::encode::{EncodeParams, encode, start};
use crate::reduction::{ReductionError, StateReducer};
use roam_sim::BoxSpace;
use std::sync::Arc;

#[derive(Debug, Clone)]
pub struct NmfReducer {
    basis: Arc<NmfBasis>,
    obs_dim: usize,
    params: EncodeParams,
}

impl NmfReducer {
    pub fn new(obs_dim: usize, basis: Arc<NmfBasis>, params: EncodeParams) -> Result<Self, ReductionError> {
        if basis.beams() > obs_dim {
            return Err(ReductionError::Beams { beams: basis.beams(), obs_dim });
        }
        Ok(Self { basis, obs_dim, params })
    }
    pub fn basis(&self) -> &Arc<NmfBasis> {
        &self.basis
    }
    pub fn params(&self) -> EncodeParams {
        self.params
    }
}

impl StateReducer for NmfReducer {
    fn in_dim(&self) -> usize {
        self.obs_dim
    }

    fn out_dim(&self) -> usize {
        self.obs_dim - self.basis.beams() + self.basis.rank()
    }

    /// Runs every env step: the scratch lives on the stack, nothing is allocated.
    fn reduce(&self, obs: &[f32], out: &mut [f32]) {
        assert!(obs.len() == self.obs_dim && out.len() == self.out_dim(), "NmfReducer: wrong lengths");
        let (n, r) = (self.basis.beams(), self.basis.rank());
        let (scan, rest) = obs.split_at(n);
        let (h, tail) = out.split_at_mut(r);
        let mut scratch = [0.0f32; 2 * MAX_RANK];
        encode(self.basis.w(), self.basis.gram(), scan, self.params, h, &mut scratch);
        tail.copy_from_slice(rest);
    }

    /// Features are ≥ 0; after one sweep `h_a ≤ b_a / G_aa` with `b = Wᵀv⁺`, which is
    /// monotone in `v`, so the scan's upper bound bounds it; so is the start `α`
    /// (monotone in `b`), which a feature keeps when `d_a = 0`. A margin of 1e-3
    /// covers f32 rounding.
    fn reduce_space(&self, input: &BoxSpace) -> BoxSpace {
        let (n, r) = (self.basis.beams(), self.basis.rank());
        let (w, g) = (self.basis.w(), self.basis.gram());
        let vmax: Vec<f32> = input.high[..n].iter().map(|x| x.max(0.0)).collect();
        let b: Vec<f32> = (0..r).map(|a| (0..n).map(|i| w[i * r + a] * vmax[i]).sum()).collect();
        let start = start(&b, g);
        let mut low = vec![0.0; r];
        let mut high: Vec<f32> = (0..r)
            .map(|a| {
                let bound = if self.params.iters == 0 { start } else { start.max(b[a] / g[a * r + a]) };
                bound * 1.001 + 1e-6
            })
            .collect();
        low.extend_from_slice(&input.low[n..]);
        high.extend_from_slice(&input.high[n..]);
        BoxSpace { low, high }
    }
}
