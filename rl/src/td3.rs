//! TD3 — Twin Delayed Deep Deterministic policy gradient (Fujimoto et al. 2018;
//! the paper's §4.2, eqs. 33–35), on the [`crate::nn`] engine.
//!
//! One update, top to bottom:
//! 1. target policy smoothing (eq. 35): `ã = clip(π'(s') + clip(N(0, σ), −c, c), −1, 1)`;
//! 2. clipped double-Q target (eq. 33): `y = r + γ·(1 − terminated)·min(Q1'(s', ã), Q2'(s', ã))`
//!    — a timeout (`truncated`) is stored as not terminated and still bootstraps;
//! 3. critic loss (eq. 34): `L = MSE(Q1(s, a), y) + MSE(Q2(s, a), y)`, one Adam step each;
//! 4. every `policy_delay` updates: actor loss `−mean Q1(s, π(s))` (eq. 20), the
//!    gradient `∂Q1/∂a` backpropagated through the critic into the actor, one Adam
//!    step, then Polyak averaging of all three targets `θ' ← τθ + (1−τ)θ'`.
//!
//! Exploration: Gaussian noise `N(0, σ_explore)` on the normalised action.
//!
//! With `threads = n ≥ 2` the update is data-parallel: the minibatch's rows are
//! split into `n` contiguous shards, each thread runs steps 1–4's passes for its
//! rows through the *same* parameters with its own [`Workspace`]s, the shards'
//! gradients are summed, and one Adam step follows — the same arithmetic as one
//! thread (up to float summation order), with no matrix product split across
//! threads: each thread runs whole products on its rows. The whole update runs
//! inside the agent's own rayon pool (one hand-off per update instead of one per
//! parallel section, so no thread sleeps and wakes between sections), and the
//! gradient sum, the Adam steps and the Polyak averaging are chunked across the
//! pool too rather than run by one thread while the other waits (+15 % updates/s
//! on two threads, docs/benchmarks.md).

use crate::agent::{Agent, UpdateStats, concat_rows};
use crate::checkpoint::{Checkpoint, CheckpointError, TensorRef};
use crate::nn::{Activation, Adam, AdamConfig, Mlp, Workspace};
use crate::noise::{GaussianNoise, clipped_normal};
use crate::replay::Batch;
use crate::update::{
    PolicyBuffers, RegressRows, action_grads, layer_dims, load_state, max_abs_errors, policy_step, regress,
    save_state, soft_update, td_targets, weigh_rows,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::ops::Range;

/// TD3's hyperparameters. Defaults: the TD3 paper / DeepMind Acme.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Td3Config {
    /// Actor learning rate (Adam).
    pub actor_lr: f32,
    /// Critic learning rate (Adam, each critic).
    pub critic_lr: f32,
    /// Minibatch size.
    pub batch_size: usize,
    /// Discount γ.
    pub gamma: f32,
    /// Polyak coefficient τ of the target networks.
    pub tau: f32,
    /// σ of the target policy smoothing noise (eq. 35), in normalised action units.
    pub policy_noise: f32,
    /// Clip `c` of the smoothing noise (eq. 35).
    pub noise_clip: f32,
    /// Actor and targets are updated every `policy_delay` critic updates (`d`).
    pub policy_delay: u32,
    /// σ of the Gaussian exploration noise, in normalised action units.
    pub exploration_noise: f32,
    /// Hidden layer widths of actor and critics.
    pub hidden: Vec<usize>,
    /// Hidden activation (the actor's output is tanh, the critics' identity).
    pub activation: Activation,
    /// Layer-normalise the critics' hidden layers (`crate::nn::layer_norm`); the
    /// actor stays plain.
    pub critic_layer_norm: bool,
    /// Threads for one update (1 = the calling thread).
    pub threads: usize,
}

impl Default for Td3Config {
    fn default() -> Self {
        Self {
            actor_lr: 3e-4,
            critic_lr: 3e-4,
            batch_size: 256,
            gamma: 0.99,
            tau: 0.005,
            policy_noise: 0.2,
            noise_clip: 0.5,
            policy_delay: 2,
            exploration_noise: 0.1,
            hidden: vec![256, 256],
            activation: Activation::Relu,
            critic_layer_norm: false,
            threads: 1,
        }
    }
}

pub struct Td3 {
    cfg: Td3Config,
    obs_dim: usize,
    act_dim: usize,
    actor: Mlp,
    actor_target: Mlp,
    critic1: Mlp,
    critic2: Mlp,
    critic1_target: Mlp,
    critic2_target: Mlp,
    actor_opt: Adam,
    critic1_opt: Adam,
    critic2_opt: Adam,
    explore: GaussianNoise,
    rng: ChaCha8Rng,
    updates: u64,
    // Preallocated per-update buffers.
    next_a: Vec<f32>,
    smooth: Vec<f32>,
    sa: Vec<f32>,
    y: Vec<f32>,
    dq1: Vec<f32>,
    dq2: Vec<f32>,
    grad_a: Vec<f32>,
    /// The last update's `|y − Q|` per row, the larger of the twins'.
    td_abs: Vec<f32>,
    /// Per-thread workspaces of the data-parallel update (empty with one thread).
    shards: Vec<Shard>,
    /// The data-parallel update's own thread pool (`None` with one thread).
    pool: Option<std::sync::Arc<rayon::ThreadPool>>,
}

/// One thread's share of a data-parallel update: a workspace per network and the
/// row buffers for its block of the minibatch.
struct Shard {
    actor: Workspace,
    actor_target: Workspace,
    critic1: Workspace,
    critic2: Workspace,
    critic1_target: Workspace,
    critic2_target: Workspace,
    next_a: Vec<f32>,
    sa: Vec<f32>,
    y: Vec<f32>,
    dq: Vec<f32>,
    grad_a: Vec<f32>,
    td_abs: Vec<f32>,
}

impl Shard {
    /// Eq. 34 on this shard's rows for critic `c` (its workspace: `critic2` when
    /// `second`, else `critic1`) on the inputs in `sa`: forward, the MSE gradient
    /// (importance-weighted for a prioritized batch), `|y − Q|` maxed into
    /// `td_abs`, backward. Returns the rows' squared error and the sum of their Q.
    fn critic_grads(&mut self, c: &Mlp, second: bool, weight: Option<&[f32]>, inv_b: f32) -> (f64, f64) {
        let Shard { critic1, critic2, sa, y, dq, td_abs, .. } = self;
        let ws = if second { critic2 } else { critic1 };
        let q = c.forward_in(ws, sa, y.len());
        let sums = mse_grads(q, y, inv_b, dq);
        max_abs_errors(q, y, td_abs);
        weigh_rows(weight, dq);
        c.backward_in(ws, dq);
        sums
    }
}

/// Rows of shard `i` of `n` over a batch of `b`.
fn shard_rows(i: usize, n: usize, b: usize) -> Range<usize> {
    i * b / n..(i + 1) * b / n
}

/// Runs `f` on every shard in parallel with that shard's rows of a batch of `b`:
/// the one setup of both data-parallel passes.
fn par_shards<'s, T: Send>(
    shards: &'s mut [Shard],
    b: usize,
    f: impl Fn(Range<usize>, &mut Shard) -> T + Sync + Send + 's,
) -> impl ParallelIterator<Item = T> + 's {
    let n = shards.len();
    shards.par_iter_mut().enumerate().map(move |(i, sh)| f(shard_rows(i, n, b), sh))
}

/// Eq. 34's output gradient on a shard's rows, `dq = 2 (q − y) / B` with
/// `inv_b = 1 / B`; returns the rows' squared error and the sum of their `q`.
#[inline]
fn mse_grads(q: &[f32], y: &[f32], inv_b: f32, dq: &mut [f32]) -> (f64, f64) {
    let (mut sse, mut qsum) = (0.0f64, 0.0f64);
    for ((d, q), y) in dq.iter_mut().zip(q).zip(y) {
        let e = q - y;
        sse += (e * e) as f64;
        qsum += *q as f64;
        *d = 2.0 * e * inv_b;
    }
    (sse, qsum)
}

/// Adam on `net` with the shards' summed gradients (`first` plus `grads_of` of each
/// of `rest`), fused chunk by chunk with the Polyak averaging of `target` when
/// given; chunked across the current rayon pool.
fn sum_and_step(
    net: &mut Mlp,
    opt: &mut Adam,
    first: &mut [f32],
    rest: &[Shard],
    grads_of: fn(&Shard) -> &[f32],
    target: Option<(&mut Mlp, f32)>,
) {
    let target = target.map(|(t, tau)| (t.params_mut(), tau));
    opt.step_summed_parallel(net.params_mut(), first, rest, grads_of, target);
}

impl Td3 {
    pub fn new(obs_dim: usize, act_dim: usize, cfg: Td3Config, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let act = cfg.activation;
        let mut actor = Mlp::new(&layer_dims(obs_dim, &cfg.hidden, act_dim), act, Activation::Tanh, &mut rng);
        let cdims = layer_dims(obs_dim + act_dim, &cfg.hidden, 1);
        let critic = |rng: &mut ChaCha8Rng| {
            let net = Mlp::new(&cdims, act, Activation::Identity, rng);
            if cfg.critic_layer_norm { net.with_layer_norm() } else { net }
        };
        let mut critic1 = critic(&mut rng);
        let mut critic2 = critic(&mut rng);
        let b = cfg.batch_size;
        for n in [&mut actor, &mut critic1, &mut critic2] {
            n.reserve(b);
        }
        let n = if cfg.threads >= 2 { cfg.threads.min(b.max(1)) } else { 0 };
        let shards = (0..n)
            .map(|i| {
                let rows = shard_rows(i, n, b).len();
                Shard {
                    actor: actor.workspace(rows),
                    actor_target: actor.workspace(rows),
                    critic1: critic1.workspace(rows),
                    critic2: critic2.workspace(rows),
                    critic1_target: critic1.workspace(rows),
                    critic2_target: critic2.workspace(rows),
                    next_a: vec![0.0; rows * act_dim],
                    sa: vec![0.0; rows * (obs_dim + act_dim)],
                    y: vec![0.0; rows],
                    dq: vec![0.0; rows],
                    grad_a: vec![0.0; rows * act_dim],
                    td_abs: vec![0.0; rows],
                }
            })
            .collect();
        let adam = |lr| AdamConfig { lr, ..AdamConfig::default() };
        Self {
            actor_opt: Adam::new(actor.params_len(), adam(cfg.actor_lr)),
            critic1_opt: Adam::new(critic1.params_len(), adam(cfg.critic_lr)),
            critic2_opt: Adam::new(critic2.params_len(), adam(cfg.critic_lr)),
            actor_target: actor.clone(),
            critic1_target: critic1.clone(),
            critic2_target: critic2.clone(),
            actor,
            critic1,
            critic2,
            explore: GaussianNoise::new(cfg.exploration_noise, seed ^ 0x5eed_0001),
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_0002),
            updates: 0,
            next_a: vec![0.0; b * act_dim],
            smooth: vec![0.0; b * act_dim],
            sa: vec![0.0; b * (obs_dim + act_dim)],
            y: vec![0.0; b],
            dq1: vec![0.0; b],
            dq2: vec![0.0; b],
            grad_a: vec![0.0; b * act_dim],
            td_abs: vec![0.0; b],
            shards,
            // If the OS refuses the threads, the shards run on rayon's global pool.
            pool: (n > 0)
                .then(|| rayon::ThreadPoolBuilder::new().num_threads(n).build().ok().map(std::sync::Arc::new))
                .flatten(),
            obs_dim,
            act_dim,
            cfg,
        }
    }

    pub fn config(&self) -> &Td3Config {
        &self.cfg
    }

    pub fn critics(&self) -> (&Mlp, &Mlp) {
        (&self.critic1, &self.critic2)
    }

    /// Floating-point operations of one update averaged over the policy delay
    /// (forward = 2·MACs per row; a backward with weight and input gradients = 2×
    /// forward, input gradients only = 1×).
    pub fn flops_per_update(&self) -> f64 {
        let b = self.cfg.batch_size as f64;
        let fa = 2.0 * self.actor.macs_per_row() as f64 * b;
        let fc = 2.0 * self.critic1.macs_per_row() as f64 * b;
        let critic = fa + 2.0 * fc + 2.0 * (fc + 2.0 * fc);
        let actor = fa + fc + fc + 2.0 * fa;
        critic + actor / self.cfg.policy_delay as f64
    }

    /// The clipped double-Q target `y` of eqs. 33 and 35 for the batch, into `self.y`.
    fn compute_target(&mut self, batch: &Batch) {
        let (b, o, a) = (batch.size, self.obs_dim, self.act_dim);
        // Eq. 35: target policy smoothing.
        clipped_normal(&mut self.rng, self.cfg.policy_noise, self.cfg.noise_clip, &mut self.smooth[..b * a]);
        let ta = self.actor_target.forward(&batch.next_obs, b);
        for ((n, t), s) in self.next_a.iter_mut().zip(ta).zip(&self.smooth) {
            *n = (t + s).clamp(-1.0, 1.0);
        }
        concat_rows(&batch.next_obs, &self.next_a, o, a, &mut self.sa);
        self.critic1_target.forward(&self.sa, b);
        self.critic2_target.forward(&self.sa, b);
        // Eq. 33: clipped double Q; `done` is 1 only for true terminals.
        let (q1, q2) = (self.critic1_target.output(), self.critic2_target.output());
        let twin_min = q1.iter().zip(q2).map(|(x, y)| x.min(*y));
        td_targets(&mut self.y[..b], &batch.reward, &batch.done, &batch.steps, self.cfg.gamma, twin_min);
    }

    /// Eq. 34: both critics regress on `y`.
    fn update_critics(&mut self, batch: &Batch) -> (f32, f32) {
        let b = batch.size;
        concat_rows(&batch.obs, &batch.action, self.obs_dim, self.act_dim, &mut self.sa);
        let (sa, y, weight) = (&self.sa[..], &self.y[..b], batch.weights());
        let td = &mut self.td_abs[..b];
        td.fill(0.0);
        let (c1, o1, d1) = (&mut self.critic1, &mut self.critic1_opt, &mut self.dq1[..b]);
        let (c2, o2, d2) = (&mut self.critic2, &mut self.critic2_opt, &mut self.dq2[..b]);
        let (l1, q1) = regress(c1, o1, sa, RegressRows { y, weight, td_abs: &mut *td }, d1);
        let (l2, _) = regress(c2, o2, sa, RegressRows { y, weight, td_abs: td }, d2);
        (l1 + l2, q1)
    }

    /// Eq. 20 through Q1: `∂(−mean Q1(s, π(s)))/∂θ_π` by backprop through the
    /// critic (its own weights untouched), then Adam on the actor.
    fn update_actor(&mut self, batch: &Batch) -> f32 {
        let (b, a) = (batch.size, self.act_dim);
        let bufs =
            PolicyBuffers { sa: &mut self.sa, dq: &mut self.dq1[..b], grad_a: &mut self.grad_a[..b * a] };
        policy_step(&mut self.actor, &mut self.actor_opt, &mut self.critic1, &batch.obs, bufs)
    }

    /// Steps 1–3 data-parallel: each shard computes the target and both critics'
    /// gradients for its rows; gradients are summed, then one Adam step per critic,
    /// and with `polyak` the critics' targets are averaged (step 4's share).
    fn update_critics_parallel(&mut self, batch: &Batch, polyak: bool) -> (f32, f32) {
        let (b, o, a) = (batch.size, self.obs_dim, self.act_dim);
        clipped_normal(&mut self.rng, self.cfg.policy_noise, self.cfg.noise_clip, &mut self.smooth[..b * a]);
        let (gamma, smooth) = (self.cfg.gamma, &self.smooth[..]);
        let (actor_t, c1t, c2t) = (&self.actor_target, &self.critic1_target, &self.critic2_target);
        let (c1, c2) = (&self.critic1, &self.critic2);
        let inv_b = 1.0 / b as f32;
        let weight = batch.weights();
        let (sse1, sse2, qsum) = par_shards(&mut self.shards, b, |r, sh| {
            let m = r.len();
            let next_obs = &batch.next_obs[r.start * o..r.end * o];
            // Eq. 35 on this shard's rows.
            let ta = actor_t.forward_in(&mut sh.actor_target, next_obs, m);
            for ((na, t), s) in sh.next_a.iter_mut().zip(ta).zip(&smooth[r.start * a..r.end * a]) {
                *na = (t + s).clamp(-1.0, 1.0);
            }
            concat_rows(next_obs, &sh.next_a, o, a, &mut sh.sa);
            let q1t = c1t.forward_in(&mut sh.critic1_target, &sh.sa, m);
            let q2t = c2t.forward_in(&mut sh.critic2_target, &sh.sa, m);
            // Eq. 33.
            let twin_min = q1t.iter().zip(q2t).map(|(x, y)| x.min(*y));
            td_targets(
                &mut sh.y,
                &batch.reward[r.clone()],
                &batch.done[r.clone()],
                &batch.steps[r.clone()],
                gamma,
                twin_min,
            );
            // Eq. 34: each critic's MSE over the whole batch, this shard's share.
            concat_rows(
                &batch.obs[r.start * o..r.end * o],
                &batch.action[r.start * a..r.end * a],
                o,
                a,
                &mut sh.sa,
            );
            let w = weight.map(|w| &w[r.clone()]);
            sh.td_abs.fill(0.0);
            let (sse1, qsum) = sh.critic_grads(c1, false, w, inv_b);
            let (sse2, _) = sh.critic_grads(c2, true, w, inv_b);
            (sse1, sse2, qsum)
        })
        .reduce(|| (0.0, 0.0, 0.0), |x, y| (x.0 + y.0, x.1 + y.1, x.2 + y.2));
        self.gather_td_abs(b);
        // Sum, Adam and (on policy-delay updates) the critics' Polyak averaging —
        // which needs only the stepped critics, so it can run before the actor
        // step — fused chunk by chunk, both critics in one parallel section.
        let (first, rest) = self.shards.split_first_mut().expect("parallel update without shards");
        let (g1, g2) = (first.critic1.grads_mut(), first.critic2.grads_mut());
        let tau = self.cfg.tau;
        let (c1, o1, t1) = (&mut self.critic1, &mut self.critic1_opt, &mut self.critic1_target);
        let (c2, o2, t2) = (&mut self.critic2, &mut self.critic2_opt, &mut self.critic2_target);
        rayon::join(
            || sum_and_step(c1, o1, g1, rest, |s| s.critic1.grads(), polyak.then_some((t1, tau))),
            || sum_and_step(c2, o2, g2, rest, |s| s.critic2.grads(), polyak.then_some((t2, tau))),
        );
        (((sse1 + sse2) / b as f64) as f32, (qsum / b as f64) as f32)
    }

    /// The shards' `|y − Q|` into `td_abs`, in row order.
    fn gather_td_abs(&mut self, b: usize) {
        let n = self.shards.len();
        for (i, sh) in self.shards.iter().enumerate() {
            self.td_abs[shard_rows(i, n, b)].copy_from_slice(&sh.td_abs);
        }
    }

    /// Step 4 data-parallel: each shard backpropagates `−mean Q1(s, π(s))` for its
    /// rows through critic 1 into the actor; gradients summed, one Adam step fused
    /// with the actor target's Polyak averaging.
    fn update_actor_parallel(&mut self, batch: &Batch) -> f32 {
        let (b, o, a) = (batch.size, self.obs_dim, self.act_dim);
        let (actor, c1) = (&self.actor, &self.critic1);
        let d = -1.0 / b as f32;
        let qsum = par_shards(&mut self.shards, b, |r, sh| {
            let m = r.len();
            let obs = &batch.obs[r.start * o..r.end * o];
            let pi = actor.forward_in(&mut sh.actor, obs, m);
            concat_rows(obs, pi, o, a, &mut sh.sa);
            let q: f64 = c1.forward_in(&mut sh.critic1, &sh.sa, m).iter().map(|v| *v as f64).sum();
            sh.dq.fill(d);
            let dsa = c1.input_grad_in(&mut sh.critic1, &sh.dq);
            action_grads(dsa, o, a, &mut sh.grad_a);
            actor.backward_in(&mut sh.actor, &sh.grad_a);
            q
        })
        .sum::<f64>();
        let (first, rest) = self.shards.split_first_mut().expect("parallel update without shards");
        let target = Some((&mut self.actor_target, self.cfg.tau));
        sum_and_step(
            &mut self.actor,
            &mut self.actor_opt,
            first.actor.grads_mut(),
            rest,
            |s| s.actor.grads(),
            target,
        );
        (-qsum / b as f64) as f32
    }

    /// One update (eqs. 33–35), on the calling thread or, data-parallel, inside
    /// the update's pool.
    fn update_inner(&mut self, batch: &Batch) -> UpdateStats {
        self.updates += 1;
        let delayed = self.updates.is_multiple_of(self.cfg.policy_delay as u64);
        if !self.shards.is_empty() {
            let (critic_loss, q_mean) = self.update_critics_parallel(batch, delayed);
            let actor_loss = delayed.then(|| self.update_actor_parallel(batch));
            return UpdateStats { critic_loss, actor_loss, q_mean };
        }
        self.compute_target(batch);
        let (critic_loss, q_mean) = self.update_critics(batch);
        let mut actor_loss = None;
        if delayed {
            actor_loss = Some(self.update_actor(batch));
            soft_update(
                [
                    (&mut self.actor_target, &self.actor),
                    (&mut self.critic1_target, &self.critic1),
                    (&mut self.critic2_target, &self.critic2),
                ],
                self.cfg.tau,
            );
        }
        UpdateStats { critic_loss, actor_loss, q_mean }
    }
}

impl Agent for Td3 {
    fn name(&self) -> &'static str {
        "td3"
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
            self.explore.perturb(action);
        }
    }

    fn set_noise_scale(&mut self, scale: f32) {
        self.explore.sigma = self.cfg.exploration_noise * scale;
    }

    fn update(&mut self, batch: &Batch) -> UpdateStats {
        assert_eq!(batch.size, self.cfg.batch_size, "TD3: batch size != config batch_size");
        match self.pool.clone() {
            Some(pool) => pool.install(|| self.update_inner(batch)),
            None => self.update_inner(batch),
        }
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
            ("critic1", &self.critic1),
            ("critic2", &self.critic2),
            ("critic1_target", &self.critic1_target),
            ("critic2_target", &self.critic2_target),
        ];
        let opts = [
            ("actor_optim", &self.actor_opt),
            ("critic1_optim", &self.critic1_opt),
            ("critic2_optim", &self.critic2_opt),
        ];
        save_state(&nets, &opts, self.updates)
    }

    fn load_state(&mut self, ck: &Checkpoint) -> Result<(), CheckpointError> {
        let mut nets = [
            ("actor", &mut self.actor),
            ("actor_target", &mut self.actor_target),
            ("critic1", &mut self.critic1),
            ("critic2", &mut self.critic2),
            ("critic1_target", &mut self.critic1_target),
            ("critic2_target", &mut self.critic2_target),
        ];
        let mut opts = [
            ("actor_optim", &mut self.actor_opt),
            ("critic1_optim", &mut self.critic1_opt),
            ("critic2_optim", &mut self.critic2_opt),
        ];
        self.updates = load_state(ck, &mut nets, &mut opts)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    fn batch(rng: &mut ChaCha8Rng, b: usize, o: usize, a: usize) -> Batch {
        let mut bt = Batch::new(b, o, a);
        for v in bt.obs.iter_mut().chain(bt.next_obs.iter_mut()).chain(bt.action.iter_mut()) {
            *v = rng.random_range(-1.0..1.0);
        }
        for (i, r) in bt.reward.iter_mut().enumerate() {
            *r = rng.random_range(-1.0..1.0);
            bt.done[i] = if i % 3 == 0 { 1.0 } else { 0.0 };
        }
        bt
    }

    #[test]
    fn critic_layer_norm_normalises_the_critics_only() {
        for on in [false, true] {
            let cfg = Td3Config { hidden: vec![6, 5], critic_layer_norm: on, ..Default::default() };
            let t = Td3::new(3, 2, cfg, 0);
            let critics = [&t.critic1, &t.critic2, &t.critic1_target, &t.critic2_target];
            assert!(critics.iter().all(|c| c.layer_norm() == on));
            assert!(!t.actor.layer_norm() && !t.actor_target.layer_norm());
        }
    }

    /// The actor gradient (dQ/da backpropagated through the critic into the actor)
    /// matches finite differences of `−mean Q1(s, π(s))` w.r.t. the actor's weights.
    #[test]
    fn actor_gradient_through_critic_matches_finite_differences() {
        let cfg = Td3Config { hidden: vec![6, 5], batch_size: 4, ..Default::default() };
        let mut td3 = Td3::new(3, 2, cfg, 1);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let bt = batch(&mut rng, 4, 3, 2);
        let objective = |td3: &mut Td3| -> f64 {
            let pi = td3.actor.forward(&bt.obs, 4).to_vec();
            let mut sa = vec![0.0; 4 * 5];
            concat_rows(&bt.obs, &pi, 3, 2, &mut sa);
            -td3.critic1.forward(&sa, 4).iter().map(|q| *q as f64).sum::<f64>() / 4.0
        };
        // Analytic gradient, without the optimiser step: replicate update_actor's backprop.
        objective(&mut td3);
        let pi = td3.actor.output().to_vec();
        concat_rows(&bt.obs, &pi, 3, 2, &mut td3.sa);
        td3.critic1.forward(&td3.sa, 4);
        let dsa = td3.critic1.input_grad(&[-0.25; 4]).to_vec();
        let ga: Vec<f32> = dsa.chunks_exact(5).flat_map(|r| r[3..].to_vec()).collect();
        td3.actor.forward(&bt.obs, 4);
        td3.actor.backward(&ga);
        let grads = td3.actor.grads().to_vec();
        let eps = 1e-3;
        for (i, &grad) in grads.iter().enumerate() {
            let p0 = td3.actor.params()[i];
            td3.actor.params_mut()[i] = p0 + eps;
            let lp = objective(&mut td3);
            td3.actor.params_mut()[i] = p0 - eps;
            let lm = objective(&mut td3);
            td3.actor.params_mut()[i] = p0;
            let num = (lp - lm) / (2.0 * eps as f64);
            let tol = 2e-2 * num.abs().max(grad.abs() as f64) + 1e-3;
            assert!((num - grad as f64).abs() <= tol, "param {i}: {grad} vs {num}");
        }
    }

    #[test]
    fn target_cuts_at_terminal_and_takes_the_min_of_twins() {
        let cfg = Td3Config { hidden: vec![8, 8], batch_size: 6, gamma: 0.9, ..Default::default() };
        let mut td3 = Td3::new(3, 2, cfg, 4);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let bt = batch(&mut rng, 6, 3, 2);
        td3.compute_target(&bt);
        let y = td3.y.clone();
        let next_sa = td3.sa.clone();
        let q1 = td3.critic1_target.forward(&next_sa, 6).to_vec();
        let q2 = td3.critic2_target.forward(&next_sa, 6).to_vec();
        for i in 0..6 {
            let boot = if bt.done[i] == 1.0 { 0.0 } else { 0.9 * q1[i].min(q2[i]) };
            assert!((y[i] - (bt.reward[i] + boot)).abs() < 1e-6);
        }
        // Smoothing noise keeps the target action in bounds.
        assert!(td3.next_a.iter().all(|v| (-1.0..=1.0).contains(v)));
    }

    #[test]
    fn policy_delay_and_checkpoint_resume_are_exact() {
        let cfg = Td3Config { hidden: vec![16, 16], batch_size: 8, ..Default::default() };
        let mut a = Td3::new(3, 1, cfg.clone(), 9);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let batches: Vec<Batch> = (0..6).map(|_| batch(&mut rng, 8, 3, 1)).collect();
        let s1 = a.update(&batches[0]);
        let s2 = a.update(&batches[1]);
        assert!(s1.actor_loss.is_none() && s2.actor_loss.is_some());
        let tmp = roam_tests::tempdir("td3");
        let dir = tmp.path();
        let path = dir.join("td3.safetensors");
        a.save(&path).unwrap();
        let mut b = Td3::new(3, 1, cfg, 123);
        b.load(&path).unwrap();
        b.rng = a.rng.clone();
        for bt in &batches[2..] {
            assert_eq!(a.update(bt), b.update(bt));
        }
        assert_eq!(a.actor.params(), b.actor.params());
    }

    #[test]
    fn layer_normalised_critics_resume_exactly_and_refuse_a_plain_checkpoint() {
        let cfg =
            Td3Config { hidden: vec![16, 16], batch_size: 8, critic_layer_norm: true, ..Default::default() };
        let mut a = Td3::new(3, 1, cfg.clone(), 9);
        let mut two = Td3::new(3, 1, Td3Config { threads: 2, ..cfg.clone() }, 9);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let batches: Vec<Batch> = (0..6).map(|_| batch(&mut rng, 8, 3, 1)).collect();
        for bt in &batches[..2] {
            let (s, t) = (a.update(bt), two.update(bt));
            assert!((s.critic_loss - t.critic_loss).abs() < 1e-4 * s.critic_loss.abs().max(1.0));
        }
        let tmp = roam_tests::tempdir("td3-ln");
        let path = tmp.path().join("td3.safetensors");
        a.save(&path).unwrap();
        let mut b = Td3::new(3, 1, cfg.clone(), 123);
        b.load(&path).unwrap();
        b.rng = a.rng.clone();
        for bt in &batches[2..] {
            assert_eq!(a.update(bt), b.update(bt));
        }
        let mut plain = Td3::new(3, 1, Td3Config { critic_layer_norm: false, ..cfg.clone() }, 0);
        let e = plain.load(&path).unwrap_err().to_string();
        assert!(e.contains("network `critic1` was saved with layer norm true, this agent has false"), "{e}");
        plain.save(&path).unwrap();
        let e = b.load(&path).unwrap_err().to_string();
        assert!(e.contains("set critic_layer_norm = false"), "{e}");
    }

    #[test]
    fn importance_weights_scale_rows_and_td_errors_agree_across_threads() {
        // Without target smoothing a duplicated row has one target, so weights
        // (0.5, 0.5) and (1, 0) on its two copies give the same update.
        let cfg = Td3Config { hidden: vec![16, 16], batch_size: 8, policy_noise: 0.0, ..Default::default() };
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut bt = batch(&mut rng, 8, 3, 2);
        for k in 0..4 {
            let (src, dst) = (2 * k, 2 * k + 1);
            bt.obs.copy_within(src * 3..src * 3 + 3, dst * 3);
            bt.next_obs.copy_within(src * 3..src * 3 + 3, dst * 3);
            bt.action.copy_within(src * 2..src * 2 + 2, dst * 2);
            (bt.reward[dst], bt.done[dst]) = (bt.reward[src], bt.done[src]);
        }
        let params = |t: &Td3| [&t.critic1, &t.critic2, &t.actor].map(|n| n.params().to_vec());
        let run = |threads: usize, weights: Option<[f32; 8]>| {
            let mut t = Td3::new(3, 2, Td3Config { threads, ..cfg.clone() }, 1);
            let mut b = bt.clone();
            if let Some(w) = weights {
                b.weight.copy_from_slice(&w);
                b.weighted = true;
            }
            for _ in 0..3 {
                t.update(&b);
            }
            (params(&t), t.td_errors().to_vec())
        };
        let (uniform, td1) = run(1, None);
        assert_eq!(run(1, Some([1.0; 8])).0, uniform, "weights of 1 are the uniform update");
        let halves = run(1, Some([0.5; 8])).0;
        let split = run(1, Some([1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0])).0;
        let other = run(1, Some([1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0])).0;
        let worst = |x: &[Vec<f32>; 3], y: &[Vec<f32>; 3]| {
            x.iter().flatten().zip(y.iter().flatten()).map(|(p, q)| (p - q).abs()).fold(0.0f32, f32::max)
        };
        assert!(worst(&halves, &split) < 1e-6, "{}", worst(&halves, &split));
        assert!(worst(&halves, &other) > 1e-4, "weights change the update");
        // |y − Q| per row, the same on two threads; a duplicated row has its copy's.
        let (_, td2) = run(2, None);
        for (i, (a, b)) in td1.iter().zip(&td2).enumerate() {
            assert!(*a >= 0.0 && (a - b).abs() < 1e-5, "row {i}: {a} vs {b}");
        }
        for k in 0..4 {
            assert!((td1[2 * k] - td1[2 * k + 1]).abs() < 1e-6);
        }
    }

    #[test]
    fn two_threads_compute_the_same_update() {
        // 128-wide layers: every network spans several of the parallel step's chunks.
        let cfg = Td3Config { hidden: vec![128, 128], batch_size: 16, ..Default::default() };
        let mut a = Td3::new(5, 2, cfg.clone(), 3);
        let mut b = Td3::new(5, 2, Td3Config { threads: 2, ..cfg }, 3);
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        for _ in 0..5 {
            let bt = batch(&mut rng, 16, 5, 2);
            let (sa, sb) = (a.update(&bt), b.update(&bt));
            assert!((sa.critic_loss - sb.critic_loss).abs() < 1e-4 * sa.critic_loss.abs().max(1.0));
            assert_eq!(sa.actor_loss.is_some(), sb.actor_loss.is_some());
        }
        let nets = |t: &Td3| {
            [&t.actor, &t.critic1, &t.critic2, &t.actor_target, &t.critic1_target, &t.critic2_target]
                .map(|n| n.params().to_vec())
        };
        let names = ["actor", "critic1", "critic2", "actor_target", "critic1_target", "critic2_target"];
        for ((x, y), name) in nets(&a).iter().zip(&nets(&b)).zip(names) {
            assert!(x.len() > 8192, "{name}: {} parameters, one chunk", x.len());
            let worst = x.iter().zip(y).map(|(p, q)| (p - q).abs()).fold(0.0f32, f32::max);
            assert!(worst < 1e-4, "{name}: serial and two-thread parameters differ by {worst}");
        }
    }
}
