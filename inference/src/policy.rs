//! The network the inference server runs, behind a small trait so the batching and
//! hot-swap machinery does not depend on one engine. `roam_rl::nn::Mlp` implements it
//! (`mlp_policy.rs`); [`LinearPolicy`] is a one-layer stand-in used by tests and by
//! `bench transport` to isolate the transport from the network's cost.

/// A deterministic policy: rows of observations in, rows of actions out.
pub trait Policy: Send {
    fn obs_dim(&self) -> usize;
    fn act_dim(&self) -> usize;
    /// Writes `batch * act_dim` actions for `batch * obs_dim` observations (row-major).
    fn act(&mut self, obs: &[f32], batch: usize, out: &mut [f32]);
    /// Number of floats `load_params` takes.
    fn params_len(&self) -> usize;
    /// Replaces every parameter (flat, in the engine's order) with those of `version`.
    fn load_params(&mut self, version: u64, flat: &[f32]) -> Result<(), PolicyError>;
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PolicyError {
    #[error("weights of version {version} have {got} floats, the network takes {want}")]
    Length { version: u64, got: usize, want: usize },
    #[error("weights of version {version} refused by the network engine: {detail}")]
    Engine { version: u64, detail: String },
}

/// `a = W o + b` with `W` (act_dim × obs_dim, row-major) then `b` as its flat parameters.
#[derive(Debug, Clone)]
pub struct LinearPolicy {
    obs_dim: usize,
    act_dim: usize,
    params: Vec<f32>,
}

impl LinearPolicy {
    /// All-zero weights: every action is 0 until weights are loaded.
    pub fn new(obs_dim: usize, act_dim: usize) -> Self {
        LinearPolicy { obs_dim, act_dim, params: vec![0.0; act_dim * obs_dim + act_dim] }
    }

    /// Flat parameters with `W = 0` and every bias `= value`: every action is `value`.
    pub fn constant_params(obs_dim: usize, act_dim: usize, value: f32) -> Vec<f32> {
        let mut p = vec![0.0; act_dim * obs_dim + act_dim];
        p[act_dim * obs_dim..].fill(value);
        p
    }
}

impl Policy for LinearPolicy {
    fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    fn act_dim(&self) -> usize {
        self.act_dim
    }

    fn act(&mut self, obs: &[f32], batch: usize, out: &mut [f32]) {
        let (od, ad) = (self.obs_dim, self.act_dim);
        let (w, b) = self.params.split_at(ad * od);
        for r in 0..batch {
            let x = &obs[r * od..(r + 1) * od];
            for j in 0..ad {
                let row = &w[j * od..(j + 1) * od];
                out[r * ad + j] = b[j] + row.iter().zip(x).map(|(a, b)| a * b).sum::<f32>();
            }
        }
    }

    fn params_len(&self) -> usize {
        self.params.len()
    }

    fn load_params(&mut self, version: u64, flat: &[f32]) -> Result<(), PolicyError> {
        if flat.len() != self.params.len() {
            return Err(PolicyError::Length { version, got: flat.len(), want: self.params.len() });
        }
        self.params.copy_from_slice(flat);
        Ok(())
    }
}
