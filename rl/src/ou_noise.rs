//! Ornstein–Uhlenbeck exploration noise for DDPG (eqs. 23–24):
//! `dx = θ(μ − x)dt + σ dW` (23), discretised as
//! `x_{t+Δt} = x_t + θ(μ − x_t)Δt + σ·ΔW` with `ΔW ~ N(0, Δt)` (24; the paper's
//! `x_{t−1}` on the right is a typo for the current value `x_t`).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// OU parameters; defaults are the DDPG paper's (θ = 0.15, σ = 0.2, Δt = 1e-2 as in
/// the common implementations, μ = 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OuConfig {
    pub theta: f32,
    pub mu: f32,
    pub sigma: f32,
    pub dt: f32,
}

impl Default for OuConfig {
    fn default() -> Self {
        Self { theta: 0.15, mu: 0.0, sigma: 0.2, dt: 1e-2 }
    }
}

#[derive(Debug, Clone)]
pub struct OuNoise {
    pub cfg: OuConfig,
    x: Vec<f32>,
    rng: ChaCha8Rng,
}

impl OuNoise {
    pub fn new(dim: usize, cfg: OuConfig, seed: u64) -> Self {
        Self { cfg, x: vec![cfg.mu; dim], rng: ChaCha8Rng::seed_from_u64(seed) }
    }

    /// Back to `x = μ` (at the start of each episode).
    pub fn reset(&mut self) {
        let mu = self.cfg.mu;
        self.x.iter_mut().for_each(|v| *v = mu);
    }

    /// Advances the process one step (eq. 24) and returns the new state.
    pub fn sample(&mut self) -> &[f32] {
        let OuConfig { theta, mu, sigma, dt } = self.cfg;
        let sqrt_dt = dt.sqrt();
        for x in &mut self.x {
            let n: f32 = StandardNormal.sample(&mut self.rng);
            *x += theta * (mu - *x) * dt + sigma * sqrt_dt * n;
        }
        &self.x
    }

    /// Adds the next noise value to `action` and clips to `[-1, 1]`.
    pub fn perturb(&mut self, action: &mut [f32]) {
        self.sample();
        for (a, n) in action.iter_mut().zip(&self.x) {
            *a = (*a + n).clamp(-1.0, 1.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stationary_variance_and_correlation() {
        // Stationary sd of the discretised OU: σ√(Δt / (1 − (1 − θΔt)²)).
        let cfg = OuConfig { theta: 0.5, mu: 0.0, sigma: 0.3, dt: 0.1 };
        let mut ou = OuNoise::new(1, cfg, 9);
        let (mut s2, mut lag, mut prev) = (0.0f64, 0.0f64, 0.0f64);
        let n = 200_000;
        for _ in 0..n {
            let x = ou.sample()[0] as f64;
            s2 += x * x;
            lag += x * prev;
            prev = x;
        }
        let a = 1.0 - 0.5 * 0.1;
        let expected = 0.3 * (0.1f64 / (1.0 - a * a)).sqrt();
        let sd = (s2 / n as f64).sqrt();
        assert!((sd - expected).abs() < 0.05 * expected, "{sd} vs {expected}");
        let rho = lag / s2;
        assert!((rho - a).abs() < 0.02, "lag-1 correlation {rho} vs {a}");
        ou.reset();
        assert_eq!(ou.x, vec![0.0]);
    }
}
