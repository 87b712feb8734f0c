//! The on-policy estimators of the paper's background (§2.2–2.3), as pure functions
//! over one rollout: Generalized Advantage Estimation (eq. 9), PPO's clipped
//! surrogate (eq. 10) and its dual-clip variant (eq. 11), and IMPALA's V-trace
//! targets (eqs. 12–13). roam's learners are off-policy (TD3, DDPG, Double DQN) and
//! do not call these; they are here so every equation of the paper has a tested
//! implementation, ready for an on-policy learner (PPO, IMPALA) on the same service.
//!
//! Conventions: a rollout of `T` steps from one environment, `values[t] = V(s_t)`,
//! `bootstrap = V(s_T)` (the state after the last step), `terminated[t]` when step `t`
//! ended the episode in a true terminal (no bootstrap across it; a timeout is not
//! terminal, as in the rest of roam).

/// Eq. 9: `A_t = δ_t + (γλ) δ_{t+1} + … + (γλ)^{T−t−1} δ_{T−1}` with
/// `δ_t = r_t + γ V(s_{t+1}) − V(s_t)`, computed backwards
/// (`A_t = δ_t + γλ A_{t+1}`); a terminal step cuts both the bootstrap and the sum.
/// Writes the advantages into `adv` and the value targets `A_t + V(s_t)` into
/// `returns` (both of length `T`).
#[allow(clippy::too_many_arguments)]
pub fn gae(
    rewards: &[f32],
    values: &[f32],
    bootstrap: f32,
    terminated: &[bool],
    gamma: f32,
    lambda: f32,
    adv: &mut [f32],
    returns: &mut [f32],
) {
    let t_len = rewards.len();
    assert!(
        values.len() == t_len && terminated.len() == t_len && adv.len() == t_len && returns.len() == t_len,
        "gae: rewards, values, terminated, adv and returns must have one entry per step"
    );
    let mut next_adv = 0.0f32;
    let mut next_value = bootstrap;
    for t in (0..t_len).rev() {
        let live = if terminated[t] { 0.0 } else { 1.0 };
        let delta = rewards[t] + gamma * next_value * live - values[t];
        next_adv = delta + gamma * lambda * live * next_adv;
        adv[t] = next_adv;
        returns[t] = next_adv + values[t];
        next_value = values[t];
    }
}

/// Eq. 10, PPO's surrogate for one sample: `min(r A, g(ε, A))` with the probability
/// ratio `r = π_θ(a|s) / π_θk(a|s)` and `g(ε, A) = (1+ε) A` for `A ≥ 0`, `(1−ε) A`
/// for `A < 0` — the same as `min(r A, clip(r, 1−ε, 1+ε) A)`. To be maximised.
pub fn ppo_clip_objective(ratio: f32, advantage: f32, eps: f32) -> f32 {
    let g = if advantage >= 0.0 { (1.0 + eps) * advantage } else { (1.0 - eps) * advantage };
    (ratio * advantage).min(g)
}

/// Eq. 11, dual-clip PPO for one sample: `max(min(r A, clip(r, 1−δ, 1+δ) A), c A)`
/// with `c > 1`. The paper writes the outer `max` for every `A`; as in dual-clip PPO
/// (Ye et al., 2020) it applies to `A < 0` only, where it bounds how far a very large
/// ratio can push the objective down (for `A ≥ 0` and `c > 1`, `c A` would replace
/// the clipped objective by a constant). To be maximised.
pub fn dual_clip_objective(ratio: f32, advantage: f32, delta: f32, c: f32) -> f32 {
    let clipped = (ratio * advantage).min(ratio.clamp(1.0 - delta, 1.0 + delta) * advantage);
    if advantage < 0.0 { clipped.max(c * advantage) } else { clipped }
}

/// Eqs. 12–13, V-trace targets for one rollout of a behaviour policy `μ`, judged for
/// the target policy `π`: `v_s = V(x_s) + Σ_{t≥s} γ^{t−s} (Π_{i=s}^{t−1} c_i) δ_t V` with
/// `δ_t V = ρ_t (r_t + γ V(x_{t+1}) − V(x_t))`, `ρ_t = min(ρ̄, π/μ)`,
/// `c_i = min(c̄, π/μ)` (`ratios[t] = π(a_t|x_t) / μ(a_t|x_t)`), computed backwards as
/// `v_s − V(x_s) = δ_s V + γ c_s (v_{s+1} − V(x_{s+1}))`; a terminal step cuts the sum.
/// Writes `v_s` into `vs` and the policy-gradient advantages
/// `ρ_s (r_s + γ v_{s+1} − V(x_s))` into `pg_adv`.
#[allow(clippy::too_many_arguments)]
pub fn vtrace(
    rewards: &[f32],
    values: &[f32],
    bootstrap: f32,
    terminated: &[bool],
    ratios: &[f32],
    gamma: f32,
    rho_bar: f32,
    c_bar: f32,
    vs: &mut [f32],
    pg_adv: &mut [f32],
) {
    let t_len = rewards.len();
    assert!(
        values.len() == t_len
            && terminated.len() == t_len
            && ratios.len() == t_len
            && vs.len() == t_len
            && pg_adv.len() == t_len,
        "vtrace: rewards, values, terminated, ratios, vs and pg_adv must have one entry per step"
    );
    let mut next_value = bootstrap; // V(x_{s+1})
    let mut next_vs = bootstrap; // v_{s+1}
    let mut acc = 0.0f32; // v_{s+1} − V(x_{s+1})
    for s in (0..t_len).rev() {
        let live = if terminated[s] { 0.0 } else { 1.0 };
        let rho = ratios[s].min(rho_bar);
        let c = ratios[s].min(c_bar);
        let delta = rho * (rewards[s] + gamma * live * next_value - values[s]);
        acc = delta + gamma * live * c * acc;
        vs[s] = values[s] + acc;
        pg_adv[s] = rho * (rewards[s] + gamma * live * next_vs - values[s]);
        next_value = values[s];
        next_vs = vs[s];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f32, b: f32, what: &str) {
        assert!((a - b).abs() <= 1e-4 * (1.0 + a.abs().max(b.abs())), "{what}: {a} vs {b}");
    }

    const R: [f32; 6] = [1.0, -0.5, 0.25, 2.0, 0.0, -1.0];
    const V: [f32; 6] = [0.3, 0.1, -0.2, 0.8, 0.5, 0.05];
    const BOOT: f32 = 0.7;

    /// Eq. 9 summed as printed (no terminal in the rollout).
    fn gae_direct(gamma: f32, lambda: f32) -> Vec<f32> {
        let next = |t: usize| if t + 1 < V.len() { V[t + 1] } else { BOOT };
        let delta: Vec<f32> = (0..R.len()).map(|t| R[t] + gamma * next(t) - V[t]).collect();
        (0..R.len())
            .map(|t| (t..R.len()).map(|k| (gamma * lambda).powi((k - t) as i32) * delta[k]).sum())
            .collect()
    }

    #[test]
    fn gae_is_eq9_and_spans_td_to_monte_carlo() {
        let (mut adv, mut ret) = ([0.0; 6], [0.0; 6]);
        let none = [false; 6];
        for (gamma, lambda) in [(0.99, 0.95), (0.9, 0.5), (0.99, 0.0), (0.99, 1.0)] {
            gae(&R, &V, BOOT, &none, gamma, lambda, &mut adv, &mut ret);
            for (t, want) in gae_direct(gamma, lambda).into_iter().enumerate() {
                close(adv[t], want, &format!("A_{t} at γ {gamma}, λ {lambda}"));
                close(ret[t], want + V[t], "return");
            }
        }
        // λ = 0: the one-step TD error; λ = 1: the discounted return (bootstrapped) minus V.
        gae(&R, &V, BOOT, &none, 0.9, 0.0, &mut adv, &mut ret);
        close(adv[2], R[2] + 0.9 * V[3] - V[2], "λ = 0");
        gae(&R, &V, BOOT, &none, 0.9, 1.0, &mut adv, &mut ret);
        let mc: f32 = (2..6).map(|k| 0.9f32.powi(k as i32 - 2) * R[k]).sum::<f32>() + 0.9f32.powi(4) * BOOT;
        close(ret[2], mc, "λ = 1");
    }

    #[test]
    fn a_terminal_cuts_the_bootstrap_and_the_sum() {
        let (mut adv, mut ret) = ([0.0; 6], [0.0; 6]);
        let mut term = [false; 6];
        term[2] = true;
        gae(&R, &V, BOOT, &term, 0.99, 0.95, &mut adv, &mut ret);
        close(adv[2], R[2] - V[2], "terminal step: no bootstrap");
        close(adv[1], (R[1] + 0.99 * V[2] - V[1]) + 0.99 * 0.95 * adv[2], "before the terminal");
        // The steps after the terminal do not reach back across it.
        let (mut adv2, mut ret2) = ([0.0; 6], [0.0; 6]);
        let mut r2 = R;
        r2[4] += 100.0;
        gae(&r2, &V, BOOT, &term, 0.99, 0.95, &mut adv2, &mut ret2);
        assert_eq!(adv[..3], adv2[..3]);
    }

    #[test]
    fn ppo_objectives_are_eqs_10_and_11() {
        for &a in &[-2.0f32, -0.3, 0.0, 0.4, 1.5] {
            for &r in &[0.1f32, 0.7, 0.95, 1.0, 1.1, 1.6, 4.0] {
                let eps = 0.2;
                let standard = (r * a).min(r.clamp(1.0 - eps, 1.0 + eps) * a);
                close(ppo_clip_objective(r, a, eps), standard, &format!("eq. 10 at r {r}, A {a}"));
                let d = dual_clip_objective(r, a, eps, 3.0);
                if a >= 0.0 {
                    close(d, standard, "dual clip = PPO for A >= 0");
                } else {
                    close(d, standard.max(3.0 * a), "dual clip bounds A < 0");
                    assert!(d >= 3.0 * a);
                }
            }
        }
        // The point of the dual clip: a huge ratio with a negative advantage.
        assert_eq!(ppo_clip_objective(50.0, -1.0, 0.2), -50.0);
        assert_eq!(dual_clip_objective(50.0, -1.0, 0.2, 3.0), -3.0);
        // PPO caps the gain of a positive advantage at (1+ε) A.
        close(ppo_clip_objective(5.0, 2.0, 0.2), 2.4, "cap");
    }

    #[test]
    fn vtrace_is_eq12_and_on_policy_gives_the_n_step_return() {
        let none = [false; 6];
        let (mut vs, mut pg) = ([0.0; 6], [0.0; 6]);
        // On-policy (π = μ), no clipping: v_s is the bootstrapped discounted return.
        vtrace(&R, &V, BOOT, &none, &[1.0; 6], 0.9, 1.0, 1.0, &mut vs, &mut pg);
        let (mut adv, mut ret) = ([0.0; 6], [0.0; 6]);
        gae(&R, &V, BOOT, &none, 0.9, 1.0, &mut adv, &mut ret);
        for t in 0..6 {
            close(vs[t], ret[t], &format!("v_{t} on-policy"));
        }
        // Off-policy ratios with clipping: the recursion equals eq. 12 summed as printed.
        let ratios = [0.5f32, 1.7, 1.0, 0.2, 3.0, 0.9];
        let (gamma, rho_bar, c_bar) = (0.95f32, 1.0f32, 0.8f32);
        vtrace(&R, &V, BOOT, &none, &ratios, gamma, rho_bar, c_bar, &mut vs, &mut pg);
        let next = |t: usize| if t + 1 < 6 { V[t + 1] } else { BOOT };
        let delta = |t: usize| ratios[t].min(rho_bar) * (R[t] + gamma * next(t) - V[t]);
        for s in 0..6 {
            let sum: f32 = (s..6)
                .map(|t| {
                    gamma.powi((t - s) as i32)
                        * (s..t).map(|i| ratios[i].min(c_bar)).product::<f32>()
                        * delta(t)
                })
                .sum();
            close(vs[s], V[s] + sum, &format!("eq. 12 at s = {s}"));
            let next_vs = if s + 1 < 6 { vs[s + 1] } else { BOOT };
            close(
                pg[s],
                ratios[s].min(rho_bar) * (R[s] + gamma * next_vs - V[s]),
                "policy-gradient advantage",
            );
        }
        // ρ̄ caps the weight of an unlikely-under-μ action.
        let (mut vs_capped, mut pg_capped) = ([0.0; 6], [0.0; 6]);
        vtrace(&R, &V, BOOT, &none, &[10.0; 6], gamma, 1.0, 1.0, &mut vs_capped, &mut pg_capped);
        let (mut vs_one, mut pg_one) = ([0.0; 6], [0.0; 6]);
        vtrace(&R, &V, BOOT, &none, &[1.0; 6], gamma, 1.0, 1.0, &mut vs_one, &mut pg_one);
        assert_eq!(vs_capped, vs_one);
    }
}
