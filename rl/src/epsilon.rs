//! The paper's ε-greedy exploration (§5, Fig. 2: ε starts at 1 and is multiplied by
//! 0.96 after every episode) for the continuous agents (TD3, DDPG), selectable beside
//! their own noise by `algo.exploration = "epsilon"` with the schedule in
//! `[algo.epsilon]`.
//!
//! For a continuous action "greedy" is the policy's action: with probability ε the
//! step takes a uniformly random action in `[-1, 1]^d` instead, else the policy's
//! action with the algorithm's own noise (`algo.td3.exploration_noise`, DDPG's OU;
//! set it to 0 for the paper's plain ε-greedy). ε is kept per env and decays at the
//! end of each of that env's episodes, so every env follows the schedule the paper
//! plots. The single-process trainer (`crate::trainer`) has one env.

use rand::Rng;
use serde::{Deserialize, Serialize};

/// `algo.exploration`: how TD3 / DDPG explore around the policy's action.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ExplorationKind {
    /// The algorithm's own noise only (TD3: Gaussian, DDPG: Ornstein–Uhlenbeck).
    #[default]
    Noise,
    /// The paper's ε-greedy on top of that noise.
    Epsilon,
}

impl ExplorationKind {
    pub fn as_str(self) -> &'static str {
        match self {
            ExplorationKind::Noise => "noise",
            ExplorationKind::Epsilon => "epsilon",
        }
    }
}

/// `[algo.epsilon]`: ε of episode n is `max(start · decay^n, min)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpsilonConfig {
    pub start: f32,
    pub decay: f32,
    pub min: f32,
}

impl Default for EpsilonConfig {
    fn default() -> Self {
        // The paper's schedule; no floor (0.96^100 ≈ 0.017 already).
        Self { start: 1.0, decay: 0.96, min: 0.0 }
    }
}

impl EpsilonConfig {
    /// ε during episode `n` (0-based) of one env.
    pub fn epsilon_at(&self, n: u64) -> f64 {
        let e = self.start as f64 * (self.decay as f64).powf(n as f64);
        e.max(self.min as f64)
    }
}

/// ε-greedy state of `envs` envs.
#[derive(Debug, Clone)]
pub struct ContinuousEpsilon {
    cfg: EpsilonConfig,
    epsilon: Vec<f32>,
}

impl ContinuousEpsilon {
    pub fn new(cfg: EpsilonConfig, envs: usize) -> Self {
        Self { cfg, epsilon: vec![cfg.start; envs] }
    }

    /// The number of envs.
    pub fn envs(&self) -> usize {
        self.epsilon.len()
    }

    /// ε of env `i` now.
    pub fn epsilon(&self, i: usize) -> f32 {
        self.epsilon[i]
    }

    /// With probability ε of env `i`, replaces `action` by a uniform random action
    /// in `[-1, 1]`; returns whether it did. Draws one number when it does not.
    pub fn apply(&self, i: usize, rng: &mut impl Rng, action: &mut [f32]) -> bool {
        if rng.random::<f32>() < self.epsilon[i] {
            action.iter_mut().for_each(|a| *a = rng.random_range(-1.0..=1.0));
            true
        } else {
            false
        }
    }

    /// Env `i` finished an episode: ε ← max(ε · decay, min).
    pub fn end_episode(&mut self, i: usize) {
        self.epsilon[i] = (self.epsilon[i] * self.cfg.decay).max(self.cfg.min);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn schedule_decays_per_env_and_random_share_follows_epsilon() {
        let cfg = EpsilonConfig { start: 1.0, decay: 0.5, min: 0.1 };
        let mut e = ContinuousEpsilon::new(cfg, 2);
        e.end_episode(1);
        e.end_episode(1);
        assert_eq!((e.epsilon(0), e.epsilon(1)), (1.0, 0.25));
        e.end_episode(1);
        e.end_episode(1);
        assert_eq!(e.epsilon(1), 0.1);
        assert!((cfg.epsilon_at(2) - 0.25).abs() < 1e-12 && cfg.epsilon_at(10) == 0.1f32 as f64);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut n = 0;
        for _ in 0..10_000 {
            let mut a = [0.5f32, 0.5];
            if e.apply(1, &mut rng, &mut a) {
                n += 1;
                assert!(a.iter().all(|v| (-1.0..=1.0).contains(v)) && a != [0.5, 0.5]);
            } else {
                assert_eq!(a, [0.5, 0.5]);
            }
        }
        assert!((800..1200).contains(&n), "{n} random of 10000 at ε = 0.1");
        let mut a = [0.5f32];
        assert!(e.apply(0, &mut rng, &mut a), "ε = 1 always explores");
    }
}
