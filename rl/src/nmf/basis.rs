//! [`NmfBasis`]: a checked NMF basis `W` (beams × rank, every entry finite and ≥ 0,
//! no zero column) with its Gram matrix, as the encoder reads it; and its tensor
//! form, `reduction.nmf.basis` of shape `[beams, rank]` (row-major f32, `W_ia` at
//! `i · rank + a`), in `<run>/nmf_basis.safetensors` and in every checkpoint.

use super::encode::gram;
use crate::checkpoint::{Checkpoint, CheckpointError, TensorRef};
use std::path::Path;

/// The basis tensor's name, in the basis file and in checkpoints.
pub const BASIS_TENSOR: &str = "reduction.nmf.basis";

/// What is wrong with a basis; [`BasisError::at`] adds the file it came from.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum BasisError {
    #[error("NMF basis has {got} entries, expected beams × rank = {beams} × {rank}")]
    Size { beams: usize, rank: usize, got: usize },
    #[error("NMF basis is {got_beams} beams × {got_rank} features, the configuration needs {beams} × {rank}")]
    Shape { beams: usize, rank: usize, got_beams: usize, got_rank: usize },
    #[error("NMF basis entry W[{beam}][{feature}] = {value}: entries must be finite and >= 0")]
    Entry { beam: usize, feature: usize, value: f32 },
    #[error("NMF basis column {feature} is all zero: its feature would never change")]
    ZeroColumn { feature: usize },
    #[error("NMF basis rank {rank}: need 1 <= rank <= {max} and rank <= beams ({beams})")]
    Rank { beams: usize, rank: usize, max: usize },
    #[error("{file}: {msg}")]
    File { file: String, msg: String },
}

impl BasisError {
    /// This error as one about `file`.
    pub fn at(self, file: &Path) -> BasisError {
        match self {
            e @ BasisError::File { .. } => e,
            e => BasisError::File { file: file.display().to_string(), msg: e.to_string() },
        }
    }
}

/// The most features the reducer encodes (its scratch lives on the stack).
pub const MAX_RANK: usize = 256;

/// A checked basis: `W` row-major (the tensor's and the encoder's layout) and `G = WᵀW`.
#[derive(Debug, Clone, PartialEq)]
pub struct NmfBasis {
    beams: usize,
    rank: usize,
    w: Vec<f32>,
    gram: Vec<f32>,
}

impl NmfBasis {
    /// From `W` row-major (`[beams, rank]`, the tensor layout), checked.
    pub fn from_rows(beams: usize, rank: usize, w: &[f32]) -> Result<Self, BasisError> {
        if rank == 0 || rank > MAX_RANK || rank > beams {
            return Err(BasisError::Rank { beams, rank, max: MAX_RANK });
        }
        if w.len() != beams * rank {
            return Err(BasisError::Size { beams, rank, got: w.len() });
        }
        if let Some(i) = w.iter().position(|x| !(x.is_finite() && *x >= 0.0)) {
            return Err(BasisError::Entry { beam: i / rank, feature: i % rank, value: w[i] });
        }
        if let Some(a) = (0..rank).find(|a| (0..beams).all(|i| w[i * rank + a] == 0.0)) {
            return Err(BasisError::ZeroColumn { feature: a });
        }
        let gram = gram(w, beams, rank);
        Ok(Self { beams, rank, w: w.to_vec(), gram })
    }

    pub fn beams(&self) -> usize {
        self.beams
    }
    pub fn rank(&self) -> usize {
        self.rank
    }
    /// `W` row-major `[beams, rank]` (`W_ia` at `i · rank + a`): the tensor's data.
    pub fn w(&self) -> &[f32] {
        &self.w
    }
    /// `G = WᵀW`, row-major `rank × rank`.
    pub fn gram(&self) -> &[f32] {
        &self.gram
    }

    /// Refuses a basis of another shape than the configuration's.
    pub fn check_shape(&self, beams: usize, rank: usize) -> Result<(), BasisError> {
        if (self.beams, self.rank) == (beams, rank) {
            return Ok(());
        }
        Err(BasisError::Shape { beams, rank, got_beams: self.beams, got_rank: self.rank })
    }

    /// The tensor to save.
    pub fn tensor(&self) -> TensorRef<'_> {
        TensorRef { name: BASIS_TENSOR.into(), shape: vec![self.beams, self.rank], data: &self.w }
    }

    /// The basis stored in a loaded checkpoint or basis file, if it has one.
    pub fn from_checkpoint(ck: &Checkpoint) -> Result<Option<Self>, BasisError> {
        let file = |msg: String| BasisError::File { file: ck.path.display().to_string(), msg };
        let Some((shape, _)) = ck.tensors.get(BASIS_TENSOR) else { return Ok(None) };
        let [beams, rank] = shape[..] else {
            return Err(file(format!("tensor `{BASIS_TENSOR}` has shape {shape:?}, expected [beams, rank]")));
        };
        let data =
            ck.tensor(BASIS_TENSOR, &[beams, rank]).map_err(|e: CheckpointError| file(e.to_string()))?;
        Self::from_rows(beams, rank, data).map(Some).map_err(|e| e.at(&ck.path))
    }
}
