//! What an environment can legitimately produce, computed from its configuration
//! alone (no scene or map is loaded): the per-element observation range, the action
//! space and the range of one step's reward. The service checks every message that
//! arrives over a transport against these bounds (`roam_proto::validate`), so a
//! finite but absurd value (say `3e38` as a reward) is rejected at the door instead
//! of poisoning the replay and the networks.
//!
//! Every bound is a true bound of the dynamics (not a typical range), widened by
//! [`SLACK`] for the rounding of `f64` arithmetic to `f32`:
//!
//! * navigation: lidar ranges `L/max_range ∈ [min_range/max_range, 1]` (noise is
//!   clamped to the sensor's range); the goal distance `ρ` starts at most at
//!   `max_goal_distance` and grows by at most `max_linear_velocity · dt` per step
//!   (the speed is clamped), so `ρ ≤ max_goal_distance + max_steps · max_linear_velocity · dt`;
//!   the bearing in `[−π, π]`; the velocities within their limits. Reward (eq. 19):
//!   `R_s`, `R_f`, or a move `R_m·ρ + w·(ρ_prev − ρ)` with `|ρ_prev − ρ| ≤ max_linear_velocity · dt`.
//! * Pendulum: `[cos, sin] ∈ [−1, 1]`, `θ̇ ∈ [−max_speed, max_speed]`; reward
//!   `−(π² + 0.1·max_speed² + 0.001·max_torque²) ≤ r ≤ 0`.
//! * tracking: each observation entry is clamped to its bound (eq. 36); reward
//!   (eqs. 38–40) `|r| ≤ |λ| + 2 + |w|` (each `2e^{−k|e|} − 1` term in `(−1, 1]`,
//!   `r2 ∈ (−1, 1]`).

use crate::env::BoxSpace;
use crate::nav::NavConfig;
use crate::pendulum::PendulumConfig;
use crate::tracking::TrackingConfig;
use std::f64::consts::PI;

/// Relative widening of every bound (and the absolute one near 0), for the rounding
/// of `f64` results to `f32`: far above one ulp of `f32` (6e-8), far below any
/// physical meaning.
pub const SLACK: f64 = 1e-4;

/// The closed range of one step's reward.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewardRange {
    pub low: f32,
    pub high: f32,
}

impl RewardRange {
    pub fn contains(&self, r: f32) -> bool {
        r >= self.low && r <= self.high
    }

    /// `max(|low|, |high|)`: the largest reward magnitude one step can bring.
    pub fn abs_max(&self) -> f32 {
        self.low.abs().max(self.high.abs())
    }
}

/// What an environment can produce: observations (as the env writes them, before
/// any reduction), actions in the env's own units (its [`crate::Env::action_space`])
/// and one step's reward.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvBounds {
    pub obs: BoxSpace,
    pub action: BoxSpace,
    pub reward: RewardRange,
}

/// `x` moved away from the interval's inside by [`SLACK`] (relative, at least absolute).
fn widen(x: f64, up: bool) -> f32 {
    let d = SLACK * x.abs().max(1.0);
    (if up { x + d } else { x - d }) as f32
}

/// A box of `(low, high)` pairs, each widened by [`SLACK`].
fn widened_box(pairs: &[(f64, f64)]) -> BoxSpace {
    BoxSpace {
        low: pairs.iter().map(|p| widen(p.0, false)).collect(),
        high: pairs.iter().map(|p| widen(p.1, true)).collect(),
    }
}

/// The hull of `values`, widened by [`SLACK`].
fn widened_range(values: &[f64]) -> RewardRange {
    let lo = values.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = values.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    RewardRange { low: widen(lo, false), high: widen(hi, true) }
}

impl NavConfig {
    /// The largest goal distance an episode can reach (see the module doc).
    pub fn max_goal_distance_reached(&self) -> f64 {
        self.max_goal_distance + self.max_steps as f64 * self.max_linear_velocity * self.dt
    }

    /// What the navigation env of this configuration can produce (module doc).
    pub fn bounds(&self) -> EnvBounds {
        let (vm, wm) = (self.max_linear_velocity, self.max_angular_velocity);
        let rho = self.max_goal_distance_reached();
        let mut obs = vec![(self.min_range / self.max_range, 1.0); self.beams];
        obs.extend_from_slice(&[(0.0, rho), (-PI, PI), (-vm, vm), (-wm, wm)]);
        let step = vm * self.dt;
        let shaping = self.progress_weight.abs() * step;
        let moves = [self.reward_move * rho, 0.0];
        let move_lo = moves.iter().cloned().fold(f64::INFINITY, f64::min) - shaping;
        let move_hi = moves.iter().cloned().fold(f64::NEG_INFINITY, f64::max) + shaping;
        EnvBounds {
            obs: widened_box(&obs),
            action: widened_box(&[(-1.0, 1.0), (-1.0, 1.0)]),
            reward: widened_range(&[self.reward_success, self.reward_failure, move_lo, move_hi]),
        }
    }
}

impl PendulumConfig {
    /// What Pendulum of this configuration can produce (module doc).
    pub fn bounds(&self) -> EnvBounds {
        let (s, t) = (self.max_speed, self.max_torque);
        let worst = PI * PI + 0.1 * s * s + 0.001 * t * t;
        EnvBounds {
            obs: widened_box(&[(-1.0, 1.0), (-1.0, 1.0), (-s, s)]),
            action: widened_box(&[(-t, t)]),
            reward: widened_range(&[-worst, 0.0]),
        }
    }
}

impl TrackingConfig {
    /// What the tracking env of this configuration can produce (module doc).
    pub fn bounds(&self) -> EnvBounds {
        let obs: Vec<(f64, f64)> =
            crate::tracking::tracking_env::OBS_BOUND.iter().map(|&b| (-b as f64, b as f64)).collect();
        let r = self.reward.lambda.abs() + 2.0 + self.reward.w.abs();
        EnvBounds {
            obs: widened_box(&obs),
            action: widened_box(&[(-1.0, 1.0); crate::tracking::tracking_env::ACT_DIM]),
            reward: widened_range(&[-r, r]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::Env;
    use crate::nav::NavEnv;
    use crate::pendulum::Pendulum;
    use crate::tracking::tracking_env::TrackingEnv;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Steps `env` with uniform random actions (some beyond the action space, which
    /// the env clips) and checks every observation and reward against `b`.
    fn random_rollout(env: &mut dyn Env, b: &EnvBounds, steps: usize, seed: u64) {
        let (od, ad) = (env.observation_space().dim(), env.action_space().dim());
        assert_eq!((b.obs.dim(), b.action.dim()), (od, ad));
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (mut obs, mut act) = (vec![0f32; od], vec![0f32; ad]);
        env.reset(Some(seed), &mut obs);
        assert!(b.obs.contains(&obs), "reset obs {obs:?} outside {:?}", b.obs);
        for i in 0..steps {
            let (lo, hi) = (env.action_space().low.clone(), env.action_space().high.clone());
            for (a, (l, h)) in act.iter_mut().zip(lo.iter().zip(&hi)) {
                *a = rng.random_range(l * 1.5..=h * 1.5);
            }
            let s = env.step(&act, &mut obs);
            assert!(b.obs.contains(&obs), "step {i}: obs {obs:?} outside {:?}", b.obs);
            assert!(b.reward.contains(s.reward), "step {i}: reward {} outside {:?}", s.reward, b.reward);
            if s.done() {
                env.reset(None, &mut obs);
            }
        }
        assert!(b.action.contains(&env.action_space().low) && b.action.contains(&env.action_space().high));
    }

    #[test]
    fn random_navigation_rollouts_stay_inside() {
        for (scene, pw) in [(1, 0.0), (2, 5.0), (3, -2.0)] {
            let cfg = NavConfig { scene, progress_weight: pw, range_noise_std: 0.05, ..NavConfig::default() };
            let b = cfg.bounds();
            random_rollout(&mut NavEnv::new(cfg).unwrap(), &b, 3000, scene as u64);
        }
    }

    #[test]
    fn navigation_bounds_follow_the_configuration() {
        let b = NavConfig::default().bounds();
        assert_eq!(b.obs.dim(), 64);
        // ρ ≤ 6 + 300 · 0.5 · 0.1 = 21 m; rewards from −100 (collision) to +100 (success).
        assert!((b.obs.high[60] - 21.0).abs() < 0.01, "{}", b.obs.high[60]);
        assert!(b.reward.low <= -100.0 && b.reward.low > -100.1 && b.reward.high < 100.1);
        let big = NavConfig { reward_success: 1000.0, reward_move: -2.0, ..NavConfig::default() }.bounds();
        assert!(big.reward.high >= 1000.0 && big.reward.low <= -42.0);
        assert!(!b.reward.contains(3.0e38) && !b.obs.contains(&[f32::MAX; 64]));
    }

    #[test]
    fn random_pendulum_and_tracking_rollouts_stay_inside() {
        let cfg = PendulumConfig::default();
        let b = cfg.bounds();
        random_rollout(&mut Pendulum::new(cfg), &b, 2000, 7);
        let cfg = TrackingConfig::default();
        let b = cfg.bounds();
        random_rollout(&mut TrackingEnv::new(cfg).unwrap(), &b, 2000, 9);
    }
}
