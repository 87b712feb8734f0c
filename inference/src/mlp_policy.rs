//! `roam_rl::nn::Mlp` as the inference server's [`Policy`]: the TD3/DDPG actor
//! network (tanh output, actions in `[-1, 1]`). Its buffers are reserved once for
//! the largest batch, so serving allocates nothing.

use crate::policy::{Policy, PolicyError};
use roam_rl::nn::Mlp;

/// An actor network ready to serve batches of up to `max_rows` rows.
pub struct MlpPolicy {
    net: Mlp,
}

impl MlpPolicy {
    pub fn new(mut net: Mlp, max_rows: usize) -> Self {
        net.reserve(max_rows.max(1));
        MlpPolicy { net }
    }

    pub fn net(&self) -> &Mlp {
        &self.net
    }
}

impl Policy for MlpPolicy {
    fn obs_dim(&self) -> usize {
        self.net.in_dim()
    }

    fn act_dim(&self) -> usize {
        self.net.out_dim()
    }

    fn act(&mut self, obs: &[f32], batch: usize, out: &mut [f32]) {
        out.copy_from_slice(self.net.forward(obs, batch));
    }

    fn params_len(&self) -> usize {
        self.net.params_len()
    }

    fn load_params(&mut self, version: u64, flat: &[f32]) -> Result<(), PolicyError> {
        if flat.len() != self.net.params_len() {
            return Err(PolicyError::Length { version, got: flat.len(), want: self.net.params_len() });
        }
        self.net.load_params(flat).map_err(|e| PolicyError::Invalid { version, msg: e.to_string() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use roam_rl::nn::Activation;

    #[test]
    fn serves_the_networks_output_and_swaps_weights() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut net = Mlp::new(&[3, 8, 2], Activation::Relu, Activation::Tanh, &mut rng);
        let mut p = MlpPolicy::new(net.clone(), 4);
        let obs = [0.1, -0.2, 0.3, 0.5, 0.5, -1.0];
        let mut out = [0.0; 4];
        p.act(&obs, 2, &mut out);
        assert_eq!(&out[..], net.forward(&obs, 2));
        let zeros = vec![0.0; p.params_len()];
        p.load_params(7, &zeros).unwrap();
        p.act(&obs, 2, &mut out);
        assert_eq!(out, [0.0; 4]);
        assert!(matches!(p.load_params(8, &zeros[1..]), Err(PolicyError::Length { .. })));
        let mut nan = zeros.clone();
        nan[0] = f32::NAN;
        assert!(matches!(p.load_params(9, &nan), Err(PolicyError::Invalid { .. })));
    }
}
