//! Divergence of learning: the bound on |Q| beyond which an update counts as
//! diverged, derived from the environment's reward range.
//!
//! With every reward in `[−R_max, R_max]` a true action value obeys
//! `|Q| ≤ R_max / (1 − γ)` (the discounted sum of the largest reward forever). The
//! estimates of a healthy critic overshoot that early in training, so the bound
//! allows [`Q_BOUND_FACTOR`] times as much; an estimate beyond it is no longer
//! learning the task.

/// `k` of `|Q| ≤ k · R_max / (1 − γ)`: ten times the largest true value leaves room
/// for the critic's overestimation early in training and catches a blow-up long
/// before `f32` overflows.
pub const Q_BOUND_FACTOR: f32 = 10.0;

/// `k · R_max / (1 − γ)` with `k` = [`Q_BOUND_FACTOR`]; infinite for `γ ≥ 1` or an
/// unbounded reward (then only finiteness is checked).
pub fn q_bound(reward_abs_max: f32, gamma: f32) -> f32 {
    if !(gamma < 1.0) || !reward_abs_max.is_finite() {
        return f32::INFINITY;
    }
    // At least one reward unit, so a task whose rewards are all 0 still has a bound.
    Q_BOUND_FACTOR * reward_abs_max.max(1.0) / (1.0 - gamma.max(0.0))
}
