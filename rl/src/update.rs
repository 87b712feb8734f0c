//! The steps the three off-policy algorithms (TD3, DDPG, Double DQN) share, so each
//! lives once: the networks' layer widths, the bootstrapped TD target, a critic's
//! regression step, the deterministic policy gradient through a critic (eq. 20),
//! an Adam step over an [`Mlp`], the target networks' soft update and the
//! checkpoint state of a set of named networks and optimisers.
//!
//! Each algorithm's file still reads top to bottom with the paper's equation
//! numbers (docs/paper.md); it calls these for the steps that are the same. All of
//! them work in caller-owned buffers: no allocation per update (`tests/no_allocation.rs`).

use crate::agent::concat_rows;
use crate::checkpoint::{Checkpoint, CheckpointError, TensorRef, adam_tensors, mlp_tensors};
use crate::nn::{Adam, Mlp, loss, polyak_update};
use std::collections::BTreeMap;

/// The layer widths `[input, hidden…, output]` of a network.
pub(crate) fn layer_dims(input: usize, hidden: &[usize], output: usize) -> Vec<usize> {
    let mut d = vec![input];
    d.extend_from_slice(hidden);
    d.push(output);
    d
}

/// One Adam step on `net` with the gradients its last backward pass left.
pub(crate) fn adam_step(net: &mut Mlp, opt: &mut Adam) {
    let (p, g) = net.params_and_grads();
    opt.step(p, g);
}

/// The bootstrapped TD targets `y_i = r_i + γ^{m_i}·(1 − terminated_i)·q'_i` into
/// `y`, where `next_q` yields the algorithm's value of the next state (TD3: the min
/// of the twin targets, DDPG: the target critic, Double DQN: the target net at the
/// online argmax) and `m_i = steps[i]` is the env steps transition `i` spans (1, or
/// an n-step return's, `crate::nstep`). `done` is 1 only for true terminals: a
/// timeout still bootstraps.
pub(crate) fn td_targets(
    y: &mut [f32],
    reward: &[f32],
    done: &[f32],
    steps: &[f32],
    gamma: f32,
    next_q: impl IntoIterator<Item = f32>,
) {
    for ((((y, r), d), m), q) in y.iter_mut().zip(reward).zip(done).zip(steps).zip(next_q) {
        // γ itself for one step, so one-step targets are the same to the bit.
        let discount = if *m == 1.0 { gamma } else { gamma.powi(*m as i32) };
        *y = r + discount * (1.0 - d) * q;
    }
}

/// The rows of one regression step: the targets, the importance weights of a
/// prioritized batch (`None`: uniform) and where each row's `|y − Q|` goes.
pub(crate) struct RegressRows<'a> {
    pub y: &'a [f32],
    pub weight: Option<&'a [f32]>,
    /// Each row's `|y − Q|` is maxed into it (TD3's twins share one buffer; the
    /// caller zeroes it first).
    pub td_abs: &'a mut [f32],
}

/// One regression step of a critic on the targets `y` (DDPG's eq. 21, one term of
/// TD3's eq. 34): forward on `input` (`b` rows), MSE, backward, Adam. `dq` is the
/// loss-gradient buffer (`b` entries). Returns `(loss, mean Q)`; the loss is the
/// unweighted MSE.
pub(crate) fn regress(
    critic: &mut Mlp,
    opt: &mut Adam,
    input: &[f32],
    rows: RegressRows<'_>,
    dq: &mut [f32],
) -> (f32, f32) {
    let y = rows.y;
    let b = y.len();
    let q = critic.forward(input, b);
    let q_mean = q.iter().sum::<f32>() / b as f32;
    let l = loss::mse(q, y, dq);
    max_abs_errors(q, y, rows.td_abs);
    weigh_rows(rows.weight, dq);
    critic.backward(dq);
    adam_step(critic, opt);
    (l, q_mean)
}

/// `td_abs[i] = max(td_abs[i], |q_i − y_i|)`: the TD errors prioritized replay
/// takes back (`crate::priority`).
pub(crate) fn max_abs_errors(q: &[f32], y: &[f32], td_abs: &mut [f32]) {
    for ((t, q), y) in td_abs.iter_mut().zip(q).zip(y) {
        *t = t.max((q - y).abs());
    }
}

/// Scales each row's loss gradient by its importance weight (Schaul et al. 2016,
/// Algorithm 1: `Δ ← Δ + w_j·δ_j·∇Q`); nothing for a uniform batch, so uniform
/// updates stay bit for bit what they were.
pub(crate) fn weigh_rows(weight: Option<&[f32]>, dq: &mut [f32]) {
    if let Some(w) = weight {
        for (d, w) in dq.iter_mut().zip(w) {
            *d *= w;
        }
    }
}

/// Copies `∂Q/∂a` out of the critic's input gradient `∂Q/∂[s | a]` (rows of
/// `obs_dim + act_dim`) into `grad_a` (rows of `act_dim`).
pub(crate) fn action_grads(dsa: &[f32], obs_dim: usize, act_dim: usize, grad_a: &mut [f32]) {
    for (g, row) in grad_a.chunks_exact_mut(act_dim).zip(dsa.chunks_exact(obs_dim + act_dim)) {
        g.copy_from_slice(&row[obs_dim..]);
    }
}

/// The buffers of [`policy_step`]: `sa` holds `b` critic inputs, `dq` `b` output
/// gradients, `grad_a` `b` action gradients.
pub(crate) struct PolicyBuffers<'a> {
    pub sa: &'a mut [f32],
    pub dq: &'a mut [f32],
    pub grad_a: &'a mut [f32],
}

/// The deterministic policy gradient step (eq. 20): the actor loss
/// `−mean Q(s, π(s))`, its gradient `∂Q/∂a` backpropagated through `critic` (whose
/// own weights are left untouched) into `actor`, and one Adam step on the actor.
/// Returns the loss.
pub(crate) fn policy_step(
    actor: &mut Mlp,
    opt: &mut Adam,
    critic: &mut Mlp,
    obs: &[f32],
    buf: PolicyBuffers<'_>,
) -> f32 {
    let b = buf.dq.len();
    let a = buf.grad_a.len() / b;
    let o = obs.len() / b;
    let pi = actor.forward(obs, b);
    concat_rows(obs, pi, o, a, buf.sa);
    let q = critic.forward(buf.sa, b);
    let actor_loss = -q.iter().sum::<f32>() / b as f32;
    buf.dq.fill(-1.0 / b as f32);
    let dsa = critic.input_grad(buf.dq);
    action_grads(dsa, o, a, buf.grad_a);
    actor.backward(buf.grad_a);
    adam_step(actor, opt);
    actor_loss
}

/// The soft update of every target network `θ' ← τθ + (1−τ)θ'` (Polyak averaging;
/// DDPG's eq. 22 in its standard form).
pub(crate) fn soft_update<const N: usize>(pairs: [(&mut Mlp, &Mlp); N], tau: f32) {
    for (target, source) in pairs {
        polyak_update(target, source, tau);
    }
}

/// An agent's checkpoint state: every named network's tensors, then every named
/// optimiser's moments, with the update count (and the optimisers' step counts)
/// as metadata, and `<name>.layer_norm = true` for each layer-normalised network
/// (the tensors alone do not tell it apart from a plain one).
pub(crate) fn save_state<'a>(
    nets: &[(&str, &'a Mlp)],
    opts: &[(&str, &'a Adam)],
    updates: u64,
) -> (Vec<TensorRef<'a>>, BTreeMap<String, String>) {
    let mut m = BTreeMap::new();
    m.insert("updates".into(), updates.to_string());
    for (name, _) in nets.iter().filter(|(_, net)| net.layer_norm()) {
        m.insert(format!("{name}.layer_norm"), "true".into());
    }
    let mut t: Vec<TensorRef<'a>> = nets.iter().flat_map(|(name, net)| mlp_tensors(name, net)).collect();
    for (name, opt) in opts {
        t.extend(adam_tensors(name, opt, &mut m));
    }
    (t, m)
}

/// Restores what [`save_state`] wrote into the same named networks and optimisers;
/// returns the update count. A network whose layer norm differs from the saved
/// one's is an error that names the key (nothing is loaded then).
pub(crate) fn load_state(
    ck: &Checkpoint,
    nets: &mut [(&str, &mut Mlp)],
    opts: &mut [(&str, &mut Adam)],
) -> Result<u64, CheckpointError> {
    for (name, net) in nets.iter() {
        let saved = ck.meta.get(&format!("{name}.layer_norm")).is_some_and(|v| v == "true");
        if saved != net.layer_norm() {
            let (path, network) = (ck.path.clone(), name.to_string());
            return Err(CheckpointError::LayerNorm { path, network, saved, wanted: net.layer_norm() });
        }
    }
    for (name, net) in nets.iter_mut() {
        ck.load_mlp(name, net)?;
    }
    for (name, opt) in opts.iter_mut() {
        ck.load_adam(name, opt)?;
    }
    ck.meta_u64("updates")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn targets_cut_at_terminals_only() {
        let mut y = [0.0; 3];
        td_targets(&mut y, &[1.0, 2.0, 3.0], &[0.0, 1.0, 0.0], &[1.0; 3], 0.5, [10.0, 10.0, -4.0]);
        assert_eq!(y, [6.0, 2.0, 1.0]);
    }

    #[test]
    fn an_n_step_target_bootstraps_with_gamma_to_the_steps() {
        let mut y = [0.0; 3];
        td_targets(&mut y, &[1.0, 2.0, 3.0], &[0.0, 1.0, 0.0], &[3.0, 2.0, 2.0], 0.5, [16.0, 10.0, -4.0]);
        assert_eq!(y, [1.0 + 0.125 * 16.0, 2.0, 3.0 - 0.25 * 4.0]);
    }

    #[test]
    fn action_gradients_are_the_trailing_columns() {
        let dsa = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let mut ga = [0.0; 2];
        action_grads(&dsa, 2, 1, &mut ga);
        assert_eq!(ga, [3.0, 6.0]);
        assert_eq!(layer_dims(3, &[8, 4], 1), vec![3, 8, 4, 1]);
    }
}
