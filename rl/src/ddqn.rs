//! Double DQN (van Hasselt et al. 2016) over a discretised action set, with the
//! paper's ε-greedy schedule (§5, Fig. 2): ε starts at 1 and is multiplied by 0.96
//! after every episode, down to a floor.
//!
//! The paper's eq. 4 is the tabular Q-learning update
//! `Q(s, a) ← Q(s, a) + α(r + γ·max Q(s', ·) − Q(s, a))`; the deep version regresses
//! `Q_θ(s, a)` on the target with a Huber loss, where Double DQN picks the next
//! action with the online net and evaluates it with the target net:
//! `y = r + γ·(1 − terminated)·Q_θ'(s', argmax_a Q_θ(s', a))`.
//!
//! Actions: each of the `act_dim` dimensions takes `bins` evenly spaced values in
//! `[-1, 1]` (normalised), so the Q-network has `bins^act_dim` outputs; action
//! index `k` is the mixed-radix number of the per-dimension bin indices (dimension
//! 0 least significant). The agent hands out and stores continuous (normalised)
//! actions like the other algorithms, so replay and trainer are shared; the update
//! maps a stored action back to its index. [`ActionGrid`] is that mapping on its own,
//! so the service roles use exactly the same one: the inference server answers
//! `action_of(argmax Q)` ([`ActionGrid::greedy`]), the actor draws ε-greedy indices,
//! and the learner refuses transitions whose action is not on the grid
//! ([`ActionGrid::exact_index`]).

pub use crate::action_grid::{ActionGrid, GRID_TOLERANCE, argmax};
use crate::agent::{Agent, UpdateStats};
use crate::checkpoint::{Checkpoint, CheckpointError, TensorRef};
use crate::nn::{Activation, Adam, AdamConfig, Mlp, loss};
use crate::replay::Batch;
use crate::update::{
    adam_step, layer_dims, load_state, max_abs_errors, save_state, soft_update, td_targets, weigh_rows,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Double DQN's hyperparameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DdqnConfig {
    /// Learning rate (Adam).
    pub lr: f32,
    /// Minibatch size.
    pub batch_size: usize,
    /// Discount γ.
    pub gamma: f32,
    /// Polyak coefficient of the target network (1.0 = hard copy).
    pub tau: f32,
    /// The target network is updated every this many updates.
    pub target_update_every: u64,
    /// Values per action dimension (≥ 2).
    pub bins: usize,
    /// ε at the start.
    pub epsilon_start: f32,
    /// ε is multiplied by this after each episode (the paper's 0.96).
    pub epsilon_decay: f32,
    /// ε never falls below this.
    pub epsilon_min: f32,
    /// Huber threshold of the loss (PyTorch's smooth-L1 `beta`).
    pub huber_delta: f32,
    /// Hidden layer widths.
    pub hidden: Vec<usize>,
    /// Hidden activation.
    pub activation: Activation,
    /// Threads for the matrix products.
    pub threads: usize,
}

impl Default for DdqnConfig {
    fn default() -> Self {
        Self {
            lr: 1e-3,
            batch_size: 64,
            gamma: 0.99,
            tau: 1.0,
            target_update_every: 500,
            bins: 5,
            epsilon_start: 1.0,
            epsilon_decay: 0.96,
            epsilon_min: 0.05,
            huber_delta: 1.0,
            hidden: vec![256, 256],
            activation: Activation::Relu,
            threads: 1,
        }
    }
}

/// The paper's ε schedule (§5, Fig. 2): ε starts at `epsilon_start` and after every
/// episode becomes `max(ε · epsilon_decay, epsilon_min)`. The agent keeps one; the
/// service's actors keep one each (`roam_actor`), so both follow the same rule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpsilonSchedule {
    epsilon: f32,
    decay: f32,
    min: f32,
}

impl EpsilonSchedule {
    /// Starts at `cfg.epsilon_start`.
    pub fn new(cfg: &DdqnConfig) -> Self {
        Self { epsilon: cfg.epsilon_start, decay: cfg.epsilon_decay, min: cfg.epsilon_min }
    }

    /// The current ε.
    pub fn epsilon(&self) -> f32 {
        self.epsilon
    }

    /// Sets the current ε (a checkpoint's).
    pub fn set_epsilon(&mut self, epsilon: f32) {
        self.epsilon = epsilon;
    }

    /// One episode ended: ε ← max(ε · decay, min).
    pub fn end_episode(&mut self) {
        self.epsilon = (self.epsilon * self.decay).max(self.min);
    }
}

pub struct Ddqn {
    cfg: DdqnConfig,
    obs_dim: usize,
    act_dim: usize,
    n_actions: usize,
    grid: ActionGrid,
    q: Mlp,
    q_target: Mlp,
    opt: Adam,
    rng: ChaCha8Rng,
    schedule: EpsilonSchedule,
    updates: u64,
    best: Vec<usize>,
    y: Vec<f32>,
    pred: Vec<f32>,
    dpred: Vec<f32>,
    td_abs: Vec<f32>,
    grad: Vec<f32>,
}

impl Ddqn {
    /// Panics if `cfg.bins < 2` (the config layer validates it first).
    pub fn new(obs_dim: usize, act_dim: usize, cfg: DdqnConfig, seed: u64) -> Self {
        assert!(cfg.bins >= 2, "DDQN needs at least 2 bins per action dimension");
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let grid = ActionGrid::new(cfg.bins, act_dim);
        let n_actions = grid.n_actions();
        let mut q = Mlp::new(
            &layer_dims(obs_dim, &cfg.hidden, n_actions),
            cfg.activation,
            Activation::Identity,
            &mut rng,
        );
        q.reserve(cfg.batch_size);
        q.set_threads(cfg.threads);
        let b = cfg.batch_size;
        Self {
            opt: Adam::new(q.params_len(), AdamConfig { lr: cfg.lr, ..AdamConfig::default() }),
            q_target: q.clone(),
            q,
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0xd09_0001),
            schedule: EpsilonSchedule::new(&cfg),
            updates: 0,
            best: vec![0; b],
            y: vec![0.0; b],
            pred: vec![0.0; b],
            dpred: vec![0.0; b],
            td_abs: vec![0.0; b],
            grad: vec![0.0; b * n_actions],
            obs_dim,
            act_dim,
            n_actions,
            grid,
            cfg,
        }
    }

    pub fn epsilon(&self) -> f32 {
        self.schedule.epsilon()
    }

    pub fn n_actions(&self) -> usize {
        self.n_actions
    }

    /// The action grid (the mapping between indices and normalised actions).
    pub fn grid(&self) -> ActionGrid {
        self.grid
    }

    /// The normalised continuous action of discrete index `k`.
    pub fn action_of(&self, k: usize, out: &mut [f32]) {
        self.grid.action_of(k, out)
    }

    /// The discrete index of a normalised action (nearest bin per dimension).
    pub fn index_of(&self, a: &[f32]) -> usize {
        self.grid.index_of(a)
    }
}

impl Agent for Ddqn {
    fn name(&self) -> &'static str {
        "ddqn"
    }

    fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    fn act_dim(&self) -> usize {
        self.act_dim
    }

    fn batch_size(&self) -> usize {
        self.cfg.batch_size
    }

    fn act(&mut self, obs: &[f32], explore: bool, action: &mut [f32]) {
        let k = if explore && self.rng.random::<f32>() < self.schedule.epsilon() {
            self.rng.random_range(0..self.n_actions)
        } else {
            argmax(self.q.forward(obs, 1))
        };
        self.action_of(k, action);
    }

    /// The paper's schedule: ε ← max(ε·0.96, ε_min) after every episode.
    fn end_episode(&mut self) {
        self.schedule.end_episode();
    }

    fn update(&mut self, batch: &Batch) -> UpdateStats {
        assert_eq!(batch.size, self.cfg.batch_size, "DDQN: batch size != config batch_size");
        let (b, na, a) = (batch.size, self.n_actions, self.act_dim);
        // Double DQN: the online net chooses a* at s', the target net evaluates it.
        let qn = self.q.forward(&batch.next_obs, b);
        for (best, row) in self.best.iter_mut().zip(qn.chunks_exact(na)) {
            *best = argmax(row);
        }
        let qt = self.q_target.forward(&batch.next_obs, b);
        let at_best = qt.chunks_exact(na).zip(&self.best).map(|(row, k)| row[*k]);
        td_targets(&mut self.y, &batch.reward, &batch.done, &batch.steps, self.cfg.gamma, at_best);
        // Regress Q(s, a_taken) on y; the other outputs get zero gradient.
        for i in 0..b {
            self.best[i] = self.grid.index_of(&batch.action[i * a..(i + 1) * a]);
        }
        let q = self.q.forward(&batch.obs, b);
        for i in 0..b {
            self.pred[i] = q[i * na + self.best[i]];
        }
        let q_mean = self.pred.iter().sum::<f32>() / b as f32;
        let l = loss::huber(&self.pred, &self.y, self.cfg.huber_delta, &mut self.dpred);
        self.td_abs.fill(0.0);
        max_abs_errors(&self.pred, &self.y, &mut self.td_abs);
        weigh_rows(batch.weights(), &mut self.dpred);
        self.grad.fill(0.0);
        for i in 0..b {
            self.grad[i * na + self.best[i]] = self.dpred[i];
        }
        self.q.backward(&self.grad);
        adam_step(&mut self.q, &mut self.opt);
        self.updates += 1;
        if self.updates.is_multiple_of(self.cfg.target_update_every) {
            soft_update([(&mut self.q_target, &self.q)], self.cfg.tau);
        }
        UpdateStats { critic_loss: l, actor_loss: None, q_mean }
    }

    fn updates(&self) -> u64 {
        self.updates
    }

    fn td_errors(&self) -> &[f32] {
        &self.td_abs
    }

    fn policy(&self) -> &Mlp {
        &self.q
    }

    fn action_grid(&self) -> Option<ActionGrid> {
        Some(self.grid)
    }

    fn state(&self) -> (Vec<TensorRef<'_>>, BTreeMap<String, String>) {
        let (t, mut m) = save_state(
            &[("q", &self.q), ("q_target", &self.q_target)],
            &[("q_optim", &self.opt)],
            self.updates,
        );
        m.insert("epsilon".into(), self.schedule.epsilon().to_string());
        (t, m)
    }

    fn load_state(&mut self, ck: &Checkpoint) -> Result<(), CheckpointError> {
        let mut nets = [("q", &mut self.q), ("q_target", &mut self.q_target)];
        self.updates = load_state(ck, &mut nets, &mut [("q_optim", &mut self.opt)])?;
        let eps = ck.meta_str("epsilon")?.parse().map_err(|_| CheckpointError::Meta {
            path: ck.path.clone(),
            key: "epsilon".into(),
            what: "a number",
        })?;
        self.schedule.set_epsilon(eps);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn action_grid_roundtrips_and_epsilon_follows_the_paper() {
        let mut d = Ddqn::new(3, 2, DdqnConfig { bins: 3, hidden: vec![8], ..Default::default() }, 0);
        assert_eq!(d.n_actions(), 9);
        let mut a = [0.0; 2];
        for k in 0..9 {
            d.action_of(k, &mut a);
            assert!(a.iter().all(|v| [-1.0, 0.0, 1.0].contains(v)));
            assert_eq!(d.index_of(&a), k);
        }
        d.action_of(5, &mut a);
        assert_eq!(a, [1.0, 0.0]);
        assert_eq!(d.epsilon(), 1.0);
        d.end_episode();
        assert!((d.epsilon() - 0.96).abs() < 1e-7);
        for _ in 0..200 {
            d.end_episode();
        }
        assert_eq!(d.epsilon(), 0.05);
    }

    #[test]
    fn double_q_target_uses_online_argmax_and_target_value() {
        let cfg = DdqnConfig { bins: 3, hidden: vec![8], batch_size: 4, gamma: 0.5, ..Default::default() };
        let mut d = Ddqn::new(2, 1, cfg, 1);
        // Make target and online nets differ.
        d.q_target.params_mut().iter_mut().for_each(|p| *p *= -0.5);
        let mut bt = Batch::new(4, 2, 1);
        bt.next_obs.copy_from_slice(&[0.1, 0.2, -0.3, 0.4, 0.5, -0.6, 0.7, 0.8]);
        bt.reward.copy_from_slice(&[1.0, 2.0, 3.0, 4.0]);
        bt.done.copy_from_slice(&[0.0, 1.0, 0.0, 0.0]);
        let online = d.q.forward(&bt.next_obs, 4).to_vec();
        let target = d.q_target.forward(&bt.next_obs, 4).to_vec();
        d.update(&bt);
        for i in 0..4 {
            let k = argmax(&online[i * 3..i * 3 + 3]);
            let boot = if i == 1 { 0.0 } else { 0.5 * target[i * 3 + k] };
            assert!((d.y[i] - (bt.reward[i] + boot)).abs() < 1e-6);
        }
    }
}
