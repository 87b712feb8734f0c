//! Gymnasium's `Pendulum-v1`, ported exactly: it validates the learners.
//!
//! The state is integrated in `f64` exactly as Gymnasium does with numpy, and the
//! observation `[cos θ, sin θ, θ̇]` is rounded to `f32` as Gymnasium's `float32`
//! observation space does, so the same initial state and actions give the same
//! trajectory to float precision. The time limit (200 steps) is part of the env,
//! as `gymnasium.make("Pendulum-v1")` wraps it in `TimeLimit`.

use crate::env::{BoxSpace, Env, Outcome, Step, reseed};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

/// Pendulum-v1's constants (Gymnasium's defaults).
#[derive(Debug, Clone, PartialEq)]
pub struct PendulumConfig {
    pub max_speed: f64,
    pub max_torque: f64,
    pub dt: f64,
    pub g: f64,
    pub m: f64,
    pub l: f64,
    pub max_episode_steps: u32,
}

impl Default for PendulumConfig {
    fn default() -> Self {
        Self { max_speed: 8.0, max_torque: 2.0, dt: 0.05, g: 10.0, m: 1.0, l: 1.0, max_episode_steps: 200 }
    }
}

/// `Pendulum-v1`.
pub struct Pendulum {
    cfg: PendulumConfig,
    theta: f64,
    theta_dot: f64,
    steps: u32,
    rng: ChaCha8Rng,
    obs_space: BoxSpace,
    act_space: BoxSpace,
}

/// Gymnasium's `angle_normalize`: `((x + π) mod 2π) − π` with Python's modulo.
fn angle_normalize(x: f64) -> f64 {
    (x + PI).rem_euclid(2.0 * PI) - PI
}

impl Pendulum {
    pub fn new(cfg: PendulumConfig) -> Self {
        let obs_space = BoxSpace {
            low: vec![-1.0, -1.0, -cfg.max_speed as f32],
            high: vec![1.0, 1.0, cfg.max_speed as f32],
        };
        let act_space = BoxSpace::uniform(1, -cfg.max_torque as f32, cfg.max_torque as f32);
        Self {
            cfg,
            theta: 0.0,
            theta_dot: 0.0,
            steps: 0,
            rng: ChaCha8Rng::seed_from_u64(0),
            obs_space,
            act_space,
        }
    }

    /// Sets the physical state directly (for checks against recorded Gymnasium runs).
    pub fn set_state(&mut self, theta: f64, theta_dot: f64, obs: &mut [f32]) {
        self.theta = theta;
        self.theta_dot = theta_dot;
        self.steps = 0;
        self.write_obs(obs);
    }

    /// `(θ, θ̇)`.
    pub fn state(&self) -> (f64, f64) {
        (self.theta, self.theta_dot)
    }

    fn write_obs(&self, obs: &mut [f32]) {
        obs[0] = self.theta.cos() as f32;
        obs[1] = self.theta.sin() as f32;
        obs[2] = self.theta_dot as f32;
    }
}

impl Default for Pendulum {
    fn default() -> Self {
        Self::new(PendulumConfig::default())
    }
}

impl Env for Pendulum {
    fn observation_space(&self) -> &BoxSpace {
        &self.obs_space
    }

    fn action_space(&self) -> &BoxSpace {
        &self.act_space
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) {
        reseed(&mut self.rng, seed);
        self.theta = self.rng.random_range(-PI..PI);
        self.theta_dot = self.rng.random_range(-1.0..1.0);
        self.steps = 0;
        self.write_obs(obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Step {
        let c = &self.cfg;
        // The action arrives as a float32 array and `np.clip` keeps it float32. Under
        // NumPy ≥ 2 promotion (NEP 50) a Python float times a float32 scalar stays
        // float32, so the two terms that involve `u` are computed in float32 and only
        // then promoted to float64 when added to the float64 state terms:
        //   costs     = angle_normalize(th)**2 + 0.1*thdot**2 + 0.001*(u**2)
        //   newthdot  = thdot + (3g/(2l)*sin(th) + 3/(m l²)*u) * dt
        // Replaying recorded Gymnasium runs (tests/pendulum_gymnasium.rs) shows the
        // difference: with float64 `u` the state drifts by ~1e-10 within a few steps.
        let u = action[0].clamp(-c.max_torque as f32, c.max_torque as f32);
        // A NaN action would poison the state forever (Gymnasium propagates it); treat it as 0.
        let u = if u.is_nan() { 0.0 } else { u };
        let (th, thdot) = (self.theta, self.theta_dot);
        let control_cost = (0.001f64 as f32) * (u * u);
        let torque = ((3.0 / (c.m * c.l * c.l)) as f32) * u;
        let costs = angle_normalize(th).powi(2) + 0.1 * thdot.powi(2) + control_cost as f64;
        let mut new_thdot = thdot + (3.0 * c.g / (2.0 * c.l) * th.sin() + torque as f64) * c.dt;
        new_thdot = new_thdot.clamp(-c.max_speed, c.max_speed);
        self.theta = th + new_thdot * c.dt;
        self.theta_dot = new_thdot;
        self.steps += 1;
        self.write_obs(obs);
        let truncated = self.steps >= c.max_episode_steps;
        Step {
            reward: -costs as f32,
            terminated: false,
            truncated,
            outcome: if truncated { Outcome::Timeout } else { Outcome::Running },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angle_normalize_matches_python_modulo() {
        assert!((angle_normalize(3.0 * PI / 2.0) - (-PI / 2.0)).abs() < 1e-12);
        assert!((angle_normalize(-3.0 * PI / 2.0) - (PI / 2.0)).abs() < 1e-12);
        assert!((angle_normalize(0.5) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn same_seed_same_episode() {
        let mut a = Pendulum::default();
        let mut b = Pendulum::default();
        let (mut oa, mut ob) = ([0f32; 3], [0f32; 3]);
        a.reset(Some(7), &mut oa);
        b.reset(Some(7), &mut ob);
        for i in 0..200 {
            let act = [((i as f32) * 0.37).sin() * 2.0];
            let sa = a.step(&act, &mut oa);
            let sb = b.step(&act, &mut ob);
            assert_eq!(oa, ob);
            assert_eq!(sa, sb);
        }
    }

    #[test]
    fn truncates_at_200_steps() {
        let mut p = Pendulum::default();
        let mut o = [0f32; 3];
        p.reset(Some(1), &mut o);
        for i in 1..=200 {
            let s = p.step(&[0.0], &mut o);
            assert_eq!(s.truncated, i == 200);
            assert!(!s.terminated);
        }
    }
}
