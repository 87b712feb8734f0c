//! [`Policy`] for `roam_rl::nn::Mlp`, the actor network the learner trains and
//! broadcasts: `act` is one forward pass over the batch (one thread; the server's
//! batching is what amortises per-call cost), `load_params` takes the flat vector
//! the learner publishes.

use roam_rl::nn::Mlp;

use crate::policy::{Policy, PolicyError};

impl Policy for Mlp {
    fn obs_dim(&self) -> usize {
        self.in_dim()
    }

    fn act_dim(&self) -> usize {
        self.out_dim()
    }

    fn act(&mut self, obs: &[f32], batch: usize, out: &mut [f32]) {
        let y = self.forward(obs, batch);
        out[..y.len()].copy_from_slice(y);
    }

    fn params_len(&self) -> usize {
        Mlp::params_len(self)
    }

    fn load_params(&mut self, version: u64, flat: &[f32]) -> Result<(), PolicyError> {
        Mlp::load_params(self, flat).map_err(|e| PolicyError::Engine { version, detail: e.to_string() })
    }
}
