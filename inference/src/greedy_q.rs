//! [`Policy`] for Double DQN: the learner publishes its Q-network (`bins^act_dim`
//! outputs, one per discrete action of `roam_rl::ddqn::ActionGrid`), and the server
//! answers each observation with the greedy action, `action_of(argmax_a Q(s, a))`,
//! the same mapping the single-process trainer uses (`Ddqn::act` without
//! exploration). One forward pass per batch like [`crate::mlp_policy`]; the argmax
//! and the index → action mapping run on the network's output buffer, so a batch
//! allocates nothing. ε-greedy exploration is the actor's business.
//!
//! The serving mode is chosen from the configuration (`algo.kind = ddqn`) by whoever
//! builds the [`crate::Policies`], never guessed from the network's shape.

use roam_rl::ddqn::ActionGrid;
use roam_rl::nn::Mlp;

use crate::policy::{Policy, PolicyError};

/// A Q-network served greedily over its action grid.
#[derive(Debug, Clone)]
pub struct GreedyQPolicy {
    q: Mlp,
    grid: ActionGrid,
}

impl GreedyQPolicy {
    /// `q` must have `grid.n_actions()` outputs.
    pub fn new(q: Mlp, grid: ActionGrid) -> Result<Self, crate::InferenceError> {
        if q.out_dim() != grid.n_actions() {
            return Err(crate::InferenceError::Policy(format!(
                "the Q-network has {} outputs, the action grid ({} bins ^ {} dims) has {} actions",
                q.out_dim(),
                grid.bins(),
                grid.act_dim(),
                grid.n_actions()
            )));
        }
        Ok(GreedyQPolicy { q, grid })
    }

    pub fn grid(&self) -> ActionGrid {
        self.grid
    }
}

impl Policy for GreedyQPolicy {
    fn obs_dim(&self) -> usize {
        self.q.in_dim()
    }

    /// The continuous action's dimension (what travels), not the number of Q-values.
    fn act_dim(&self) -> usize {
        self.grid.act_dim()
    }

    fn act(&mut self, obs: &[f32], batch: usize, out: &mut [f32]) {
        let (na, ad) = (self.grid.n_actions(), self.grid.act_dim());
        let q = self.q.forward(obs, batch);
        for (row, a) in q.chunks_exact(na).zip(out.chunks_exact_mut(ad)) {
            self.grid.greedy(row, a);
        }
    }

    fn params_len(&self) -> usize {
        self.q.params_len()
    }

    fn load_params(&mut self, version: u64, flat: &[f32]) -> Result<(), PolicyError> {
        self.q.load_params(flat).map_err(|e| PolicyError::Engine { version, detail: e.to_string() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use roam_rl::nn::Activation;

    #[test]
    fn answers_the_argmax_action_of_every_row() {
        let grid = ActionGrid::new(3, 2);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut q = Mlp::new(&[4, 8, 9], Activation::Relu, Activation::Identity, &mut rng);
        let mut p = GreedyQPolicy::new(q.clone(), grid).unwrap();
        assert_eq!((p.obs_dim(), p.act_dim(), p.params_len()), (4, 2, q.params_len()));
        let obs: Vec<f32> = (0..5 * 4).map(|i| ((i * 37 % 11) as f32 - 5.0) * 0.3).collect();
        let mut out = vec![9.0; 5 * 2];
        p.act(&obs, 5, &mut out);
        let qv = q.forward(&obs, 5).to_vec();
        let mut want = [0.0; 2];
        for r in 0..5 {
            let row = &qv[r * 9..(r + 1) * 9];
            let k = (0..9).max_by(|&a, &b| row[a].total_cmp(&row[b])).unwrap();
            grid.action_of(k, &mut want);
            assert_eq!(&out[r * 2..r * 2 + 2], &want, "row {r}");
            assert_eq!(grid.exact_index(&out[r * 2..r * 2 + 2]), Some(k));
        }
        // Hand-made Q: loading weights that make action 7 best everywhere.
        let mut flat = vec![0.0; q.params_len()];
        let bias_at = q.tensor_layout().last().unwrap().2.start;
        flat[bias_at + 7] = 1.0;
        p.load_params(2, &flat).unwrap();
        p.act(&obs, 5, &mut out);
        grid.action_of(7, &mut want);
        assert!(out.chunks_exact(2).all(|a| a == want), "{out:?}");
        assert!(p.load_params(3, &flat[1..]).is_err());
    }

    #[test]
    fn refuses_a_network_that_does_not_match_the_grid() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let q = Mlp::new(&[4, 8, 2], Activation::Relu, Activation::Identity, &mut rng);
        let e = GreedyQPolicy::new(q, ActionGrid::new(3, 2)).unwrap_err();
        assert!(e.to_string().contains("9 actions"), "{e}");
    }
}
