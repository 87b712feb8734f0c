//! The interface every algorithm implements, so the trainer and the learner role
//! pick TD3, DDPG or Double DQN by configuration.
//!
//! Actions cross this interface *normalised* to `[-1, 1]` per dimension (the actor's
//! tanh range); the caller maps them to the environment's bounds with
//! [`scale_action`]. Replay stores normalised actions too, so the critics see the
//! same scale whatever the robot's limits.

use crate::action_grid::ActionGrid;
use crate::checkpoint::{self, Checkpoint, CheckpointError, TensorRef};
use crate::nn::Mlp;
use crate::replay::Batch;
use std::collections::BTreeMap;
use std::path::Path;

/// What one update reports (for `learner.csv`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UpdateStats {
    /// The critic loss (TD3: the sum of both critics' MSE, eq. 34).
    pub critic_loss: f32,
    /// The actor loss (eq. 20), when this update changed the actor.
    pub actor_loss: Option<f32>,
    /// Mean Q of the sampled (s, a) pairs.
    pub q_mean: f32,
}

pub trait Agent: Send {
    /// `"td3"`, `"ddpg"` or `"ddqn"`.
    fn name(&self) -> &'static str;
    fn obs_dim(&self) -> usize;
    fn act_dim(&self) -> usize;
    /// Minibatch size `update` expects.
    fn batch_size(&self) -> usize;
    /// The normalised action for one observation; `explore` adds the algorithm's
    /// exploration (Gaussian, OU or ε-greedy), else the policy is deterministic.
    fn act(&mut self, obs: &[f32], explore: bool, action: &mut [f32]);
    /// One learning step on a minibatch of `batch_size()` rows.
    fn update(&mut self, batch: &Batch) -> UpdateStats;
    /// `|y − Q(s, a)|` of each row of the last update's batch (TD3: the larger of
    /// the twin critics'), for prioritized replay (`crate::priority`).
    fn td_errors(&self) -> &[f32];
    /// Called at the end of every training episode (OU reset, ε decay).
    fn end_episode(&mut self) {}
    /// Scales the exploration noise of TD3 / DDPG from now on (`crate::noise_anneal`);
    /// 1 is the configured noise. Double DQN explores by its ε and ignores it.
    fn set_noise_scale(&mut self, _scale: f32) {}
    /// Updates done so far.
    fn updates(&self) -> u64;
    /// The network the inference role serves: the actor for TD3/DDPG (its output
    /// is the action), the Q-network for Double DQN (argmax over its action grid).
    fn policy(&self) -> &Mlp;
    /// The discrete action set of a discrete-action algorithm (Double DQN): the
    /// served network's outputs are Q-values over it, and every action the algorithm
    /// takes is on it. `None` for the continuous ones (TD3, DDPG).
    fn action_grid(&self) -> Option<ActionGrid> {
        None
    }
    /// Every tensor of the agent's state (networks, targets, optimiser moments) and
    /// its counters as metadata.
    fn state(&self) -> (Vec<TensorRef<'_>>, BTreeMap<String, String>);
    /// Restores what [`Agent::state`] saved.
    fn load_state(&mut self, ck: &Checkpoint) -> Result<(), CheckpointError>;

    /// Saves a checkpoint (a plain write; a run's checkpoints go through
    /// `roam_run::RunDir::write_checkpoint`, atomically and with their metadata).
    fn save(&self, path: &Path) -> Result<(), CheckpointError> {
        let (t, mut m) = self.state();
        m.insert("algo".to_string(), self.name().to_string());
        checkpoint::save(path, &t, &m)
    }

    /// Loads a checkpoint written by [`Agent::save`] of the same algorithm and shapes.
    fn load(&mut self, path: &Path) -> Result<(), CheckpointError> {
        let ck = Checkpoint::load(path)?;
        let algo = ck.meta_str("algo")?;
        if algo != self.name() {
            return Err(CheckpointError::Meta {
                path: path.to_path_buf(),
                key: "algo".into(),
                what: "this algorithm",
            });
        }
        self.load_state(&ck)
    }
}

/// Maps a normalised action in `[-1, 1]` to `[low, high]` per dimension.
pub fn scale_action(norm: &[f32], low: &[f32], high: &[f32], out: &mut [f32]) {
    for (((o, a), l), h) in out.iter_mut().zip(norm).zip(low).zip(high) {
        *o = l + (a.clamp(-1.0, 1.0) + 1.0) * 0.5 * (h - l);
    }
}

/// Writes `[obs_row | act_row]` for each of `batch` rows into `out` (the critic's
/// input).
pub(crate) fn concat_rows(obs: &[f32], act: &[f32], obs_dim: usize, act_dim: usize, out: &mut [f32]) {
    let w = obs_dim + act_dim;
    for ((row, o), a) in out.chunks_exact_mut(w).zip(obs.chunks_exact(obs_dim)).zip(act.chunks_exact(act_dim))
    {
        row[..obs_dim].copy_from_slice(o);
        row[obs_dim..].copy_from_slice(a);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scales_to_bounds() {
        let mut out = [0.0; 2];
        scale_action(&[-1.0, 0.5], &[-2.0, 0.0], &[2.0, 1.0], &mut out);
        assert_eq!(out, [-2.0, 0.75]);
        scale_action(&[3.0, -7.0], &[-2.0, 0.0], &[2.0, 1.0], &mut out);
        assert_eq!(out, [2.0, 0.0]);
    }
}
