//! Laser-state reduction (docs/paper.md §4, the paper's §3.1.1): observations whose first `N`
//! entries are laser ranges are reduced to `k` entries per scan; the rest of the
//! observation (goal distance and bearing, velocities) passes through. Min-pooling
//! keeps the nearest obstacle of each angular sector, which is what collision
//! avoidance needs. The other reducer, NMF features (`crate::nmf::NmfReducer`),
//! plugs in through the same [`StateReducer`] trait; `crate::reducer` chooses one
//! from `env.reduction`.

use roam_sim::BoxSpace;

/// Maps an observation of `in_dim()` entries to one of `out_dim()` entries.
pub trait StateReducer: Send + Sync {
    fn in_dim(&self) -> usize;
    fn out_dim(&self) -> usize;
    /// `obs.len() == in_dim()`, `out.len() == out_dim()`.
    fn reduce(&self, obs: &[f32], out: &mut [f32]);
    /// The range of the reduced observation when the input lies in `input`
    /// (`input.dim() == in_dim()`): what the service checks reduced states against.
    fn reduce_space(&self, input: &BoxSpace) -> BoxSpace;
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ReductionError {
    #[error("min-pooling {beams} beams into {bins} bins: need 1 <= bins <= beams")]
    Bins { beams: usize, bins: usize },
    #[error("observation has {obs_dim} entries but {beams} laser beams were requested")]
    Beams { beams: usize, obs_dim: usize },
    #[error("{0}")]
    Basis(#[from] crate::nmf::BasisError),
}

/// Min-pooling of `beams` beams into `bins` contiguous sectors. When `beams` is not
/// a multiple of `bins`, sector `j` covers beams `⌊j·N/k⌋ .. ⌊(j+1)·N/k⌋`, so sector
/// sizes differ by at most one and every beam lands in exactly one sector.
#[derive(Debug, Clone)]
pub struct MinPool {
    beams: usize,
    bins: usize,
    obs_dim: usize,
    bounds: Vec<usize>,
}

impl MinPool {
    pub fn new(obs_dim: usize, beams: usize, bins: usize) -> Result<Self, ReductionError> {
        if bins == 0 || bins > beams {
            return Err(ReductionError::Bins { beams, bins });
        }
        if beams > obs_dim {
            return Err(ReductionError::Beams { beams, obs_dim });
        }
        let bounds = (0..=bins).map(|j| j * beams / bins).collect();
        Ok(Self { beams, bins, obs_dim, bounds })
    }
}

impl StateReducer for MinPool {
    fn in_dim(&self) -> usize {
        self.obs_dim
    }

    fn out_dim(&self) -> usize {
        self.obs_dim - self.beams + self.bins
    }

    fn reduce(&self, obs: &[f32], out: &mut [f32]) {
        assert!(obs.len() == self.obs_dim && out.len() == self.out_dim(), "MinPool: wrong lengths");
        let (scan, rest) = obs.split_at(self.beams);
        let (pooled, tail) = out.split_at_mut(self.bins);
        if self.beams.is_multiple_of(self.bins) {
            // Equal sectors (60 beams into 20 bins, the default): fixed-width chunks
            // without bounds checks, which the compiler unrolls; it runs every env step.
            for (o, sector) in pooled.iter_mut().zip(scan.chunks_exact(self.beams / self.bins)) {
                *o = sector.iter().copied().fold(f32::INFINITY, f32::min);
            }
        } else {
            for (j, o) in pooled.iter_mut().enumerate() {
                *o = scan[self.bounds[j]..self.bounds[j + 1]].iter().copied().fold(f32::INFINITY, f32::min);
            }
        }
        tail.copy_from_slice(rest);
    }

    /// The minimum is monotone in every input, so each sector lies between the
    /// minimum of its beams' lows and the minimum of their highs; the rest passes through.
    fn reduce_space(&self, input: &BoxSpace) -> BoxSpace {
        let mut out = BoxSpace { low: vec![0.0; self.out_dim()], high: vec![0.0; self.out_dim()] };
        self.reduce(&input.low, &mut out.low);
        self.reduce(&input.high, &mut out.high);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pools_minimum_per_sector_and_passes_the_rest() {
        let p = MinPool::new(8, 6, 3).unwrap();
        let obs = [3.0, 1.0, 5.0, 4.0, 2.0, 2.5, 0.7, -0.2];
        let mut out = [0.0; 5];
        p.reduce(&obs, &mut out);
        assert_eq!(out, [1.0, 4.0, 2.0, 0.7, -0.2]);
    }

    #[test]
    fn reduced_space_bounds_every_reduced_observation() {
        let p = MinPool::new(5, 4, 2).unwrap();
        let input = BoxSpace { low: vec![0.1, 0.2, 0.0, 0.3, -1.0], high: vec![1.0, 0.9, 0.8, 1.0, 1.0] };
        let s = p.reduce_space(&input);
        assert_eq!(s, BoxSpace { low: vec![0.1, 0.0, -1.0], high: vec![0.9, 0.8, 1.0] });
        let mut out = [0.0; 3];
        for obs in [input.low.clone(), input.high.clone(), vec![0.5, 0.2, 0.8, 0.3, 0.0]] {
            p.reduce(&obs, &mut out);
            assert!(s.contains(&out), "{out:?}");
        }
    }

    #[test]
    fn uneven_split_covers_every_beam_once() {
        let p = MinPool::new(64, 60, 7).unwrap();
        let sizes: Vec<usize> = p.bounds.windows(2).map(|w| w[1] - w[0]).collect();
        assert_eq!(sizes.iter().sum::<usize>(), 60);
        assert!(sizes.iter().all(|s| *s == 8 || *s == 9), "{sizes:?}");
        for hit in 0..60 {
            let mut obs = vec![10.0f32; 64];
            obs[hit] = 0.5;
            let mut out = vec![0.0; p.out_dim()];
            p.reduce(&obs, &mut out);
            assert_eq!(out[..7].iter().filter(|v| **v == 0.5).count(), 1);
        }
        assert_eq!(MinPool::new(10, 5, 6).unwrap_err(), ReductionError::Bins { beams: 5, bins: 6 });
        assert_eq!(MinPool::new(4, 5, 2).unwrap_err(), ReductionError::Beams { beams: 5, obs_dim: 4 });
    }
}
