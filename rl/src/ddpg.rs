//! DDPG — Deep Deterministic Policy Gradient (Lillicrap et al. 2016; the paper's
//! §3.1.4, eqs. 20–24), on the [`crate::nn`] engine.
//!
//! Four networks: actor-eval `π_θ`, critic-eval `Q_ω`, and their targets. One update:
//! 1. target `y = r + γ·(1 − terminated)·Q_ω'(s', π_θ'(s'))` (a timeout still bootstraps);
//! 2. critic loss (eq. 21) `J(ω) = mean (y − Q_ω(s, a))²`, one Adam step;
//! 3. actor loss (eq. 20) `J(θ) = −mean Q_ω(s, π_θ(s))`, gradient through the critic,
//!    one Adam step;
//! 4. soft update (eq. 22, in its standard form) `θ' ← τθ + (1−τ)θ'`, `ω' ← τω + (1−τ)ω'`.
//!
//! Exploration: Ornstein–Uhlenbeck noise (eqs. 23–24), reset every episode.
//! Defaults follow Fujimoto et al.'s re-tuned DDPG ("OurDDPG": 256×256 networks,
//! lr 3e-4, batch 256, τ 0.005) so it is comparable with TD3 on the same budget.

use crate::agent::{Agent, UpdateStats, concat_rows};
use crate::checkpoint::{Checkpoint, CheckpointError, TensorRef};
use crate::nn::{Activation, Adam, AdamConfig, Mlp};
use crate::ou_noise::{OuConfig, OuNoise};
use crate::replay::Batch;
use crate::update::{
    PolicyBuffers, RegressRows, layer_dims, load_state, policy_step, regress, save_state, soft_update,
    td_targets,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// DDPG's hyperparameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DdpgConfig {
    /// Actor learning rate (Adam).
    pub actor_lr: f32,
    /// Critic learning rate (Adam).
    pub critic_lr: f32,
    /// Minibatch size.
    pub batch_size: usize,
    /// Discount γ.
    pub gamma: f32,
    /// Soft-update coefficient τ (eq. 22).
    pub tau: f32,
    /// Ornstein–Uhlenbeck exploration noise (eqs. 23–24), normalised action units.
    pub ou: OuConfig,
    /// Hidden layer widths of actor and critic.
    pub hidden: Vec<usize>,
    /// Hidden activation (actor output tanh, critic output identity).
    pub activation: Activation,
    /// Layer-normalise the critic's hidden layers (`crate::nn::layer_norm`).
    pub critic_layer_norm: bool,
    /// Threads for the matrix products.
    pub threads: usize,
}

impl Default for DdpgConfig {
    fn default() -> Self {
        Self {
            actor_lr: 3e-4,
            critic_lr: 3e-4,
            batch_size: 256,
            gamma: 0.99,
            tau: 0.005,
            ou: OuConfig::default(),
            hidden: vec![256, 256],
            activation: Activation::Relu,
            critic_layer_norm: false,
            threads: 1,
        }
    }
}

pub struct Ddpg {
    cfg: DdpgConfig,
    obs_dim: usize,
    act_dim: usize,
    actor: Mlp,
    actor_target: Mlp,
    critic: Mlp,
    critic_target: Mlp,
    actor_opt: Adam,
    critic_opt: Adam,
    noise: OuNoise,
    updates: u64,
    sa: Vec<f32>,
    y: Vec<f32>,
    dq: Vec<f32>,
    td_abs: Vec<f32>,
    grad_a: Vec<f32>,
}

impl Ddpg {
    pub fn new(obs_dim: usize, act_dim: usize, cfg: DdpgConfig, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let act = cfg.activation;
        let mut actor = Mlp::new(&layer_dims(obs_dim, &cfg.hidden, act_dim), act, Activation::Tanh, &mut rng);
        let mut critic =
            Mlp::new(&layer_dims(obs_dim + act_dim, &cfg.hidden, 1), act, Activation::Identity, &mut rng);
        if cfg.critic_layer_norm {
            critic = critic.with_layer_norm();
        }
        let b = cfg.batch_size;
        for n in [&mut actor, &mut critic] {
            n.reserve(b);
            n.set_threads(cfg.threads);
        }
        let adam = |lr| AdamConfig { lr, ..AdamConfig::default() };
        Self {
            actor_opt: Adam::new(actor.params_len(), adam(cfg.actor_lr)),
            critic_opt: Adam::new(critic.params_len(), adam(cfg.critic_lr)),
            actor_target: actor.clone(),
            critic_target: critic.clone(),
            actor,
            critic,
            noise: OuNoise::new(act_dim, cfg.ou, seed ^ 0x0e_0001),
            updates: 0,
            sa: vec![0.0; b * (obs_dim + act_dim)],
            y: vec![0.0; b],
            dq: vec![0.0; b],
            td_abs: vec![0.0; b],
            grad_a: vec![0.0; b * act_dim],
            obs_dim,
            act_dim,
            cfg,
        }
    }
}

impl Ddpg {
    /// The critic `Q(s, a)` (for eq. 27's value linkage).
    pub fn critic(&self) -> &Mlp {
        &self.critic
    }
}

impl Agent for Ddpg {
    fn name(&self) -> &'static str {
        "ddpg"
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
        action.copy_from_slice(self.actor.forward(obs, 1));
        if explore {
            self.noise.perturb(action);
        }
    }

    fn end_episode(&mut self) {
        self.noise.reset();
    }

    fn set_noise_scale(&mut self, scale: f32) {
        // OU with μ = 0 is linear in σ: scaling σ scales the whole process.
        self.noise.cfg.sigma = self.cfg.ou.sigma * scale;
    }

    fn update(&mut self, batch: &Batch) -> UpdateStats {
        assert_eq!(batch.size, self.cfg.batch_size, "DDPG: batch size != config batch_size");
        let (b, o, a) = (batch.size, self.obs_dim, self.act_dim);
        // 1. y = r + γ(1 − terminated)·Q'(s', π'(s')).
        let ta = self.actor_target.forward(&batch.next_obs, b);
        concat_rows(&batch.next_obs, ta, o, a, &mut self.sa);
        let qt = self.critic_target.forward(&self.sa, b);
        td_targets(&mut self.y, &batch.reward, &batch.done, &batch.steps, self.cfg.gamma, qt.iter().copied());
        // 2. Eq. 21: critic regression.
        concat_rows(&batch.obs, &batch.action, o, a, &mut self.sa);
        self.td_abs.fill(0.0);
        let rows = RegressRows { y: &self.y, weight: batch.weights(), td_abs: &mut self.td_abs };
        let (critic_loss, q_mean) =
            regress(&mut self.critic, &mut self.critic_opt, &self.sa, rows, &mut self.dq);
        // 3. Eq. 20: actor ascent on Q through the (just updated) critic.
        let bufs = PolicyBuffers { sa: &mut self.sa, dq: &mut self.dq, grad_a: &mut self.grad_a };
        let actor_loss =
            policy_step(&mut self.actor, &mut self.actor_opt, &mut self.critic, &batch.obs, bufs);
        // 4. Eq. 22 (standard form).
        let targets = [(&mut self.actor_target, &self.actor), (&mut self.critic_target, &self.critic)];
        soft_update(targets, self.cfg.tau);
        self.updates += 1;
        UpdateStats { critic_loss, actor_loss: Some(actor_loss), q_mean }
    }

    fn updates(&self) -> u64 {
        self.updates
    }

    fn td_errors(&self) -> &[f32] {
        &self.td_abs
    }

    fn policy(&self) -> &Mlp {
        &self.actor
    }

    fn state(&self) -> (Vec<TensorRef<'_>>, BTreeMap<String, String>) {
        let nets = [
            ("actor", &self.actor),
            ("actor_target", &self.actor_target),
            ("critic", &self.critic),
            ("critic_target", &self.critic_target),
        ];
        save_state(
            &nets,
            &[("actor_optim", &self.actor_opt), ("critic_optim", &self.critic_opt)],
            self.updates,
        )
    }

    fn load_state(&mut self, ck: &Checkpoint) -> Result<(), CheckpointError> {
        let mut nets = [
            ("actor", &mut self.actor),
            ("actor_target", &mut self.actor_target),
            ("critic", &mut self.critic),
            ("critic_target", &mut self.critic_target),
        ];
        let mut opts = [("actor_optim", &mut self.actor_opt), ("critic_optim", &mut self.critic_opt)];
        self.updates = load_state(ck, &mut nets, &mut opts)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn critic_layer_norm_normalises_the_critic_only() {
        let cfg = DdpgConfig { hidden: vec![6, 5], critic_layer_norm: true, ..Default::default() };
        let d = Ddpg::new(3, 2, cfg, 0);
        assert!(d.critic.layer_norm() && d.critic_target.layer_norm());
        assert!(!d.actor.layer_norm() && !d.actor_target.layer_norm());
    }

    #[test]
    fn critic_learns_a_fixed_target_and_timeouts_bootstrap() {
        // With γ = 0 the critic regresses on r: the loss must fall.
        let cfg = DdpgConfig {
            hidden: vec![32, 32],
            batch_size: 32,
            gamma: 0.0,
            critic_lr: 1e-2,
            ..Default::default()
        };
        let mut d = Ddpg::new(2, 1, cfg, 0);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut bt = Batch::new(32, 2, 1);
        for i in 0..32 {
            bt.obs[2 * i] = rng.random_range(-1.0..1.0);
            bt.obs[2 * i + 1] = rng.random_range(-1.0..1.0);
            bt.action[i] = rng.random_range(-1.0..1.0);
            bt.reward[i] = bt.obs[2 * i] * bt.action[i];
        }
        let first = d.update(&bt).critic_loss;
        let mut last = first;
        for _ in 0..300 {
            last = d.update(&bt).critic_loss;
        }
        assert!(last < 0.1 * first, "{first} -> {last}");
        // With γ > 0 and done = 0 the target includes Q'(s', π'(s')); with done = 1 it is r.
        d.cfg.gamma = 0.5;
        bt.done.fill(1.0);
        d.update(&bt);
        assert_eq!(d.y[..32], bt.reward[..]);
        bt.done.fill(0.0);
        d.update(&bt);
        assert!(d.y.iter().zip(&bt.reward).any(|(y, r)| (y - r).abs() > 1e-4));
    }
}
