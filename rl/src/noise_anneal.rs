//! `[algo.noise_anneal]`: a per-episode schedule that scales TD3's and DDPG's
//! exploration noise down once the policy has something to exploit.
//!
//! The scale of episode n (0-based, per env) is 1 up to `from_episode`, falls
//! linearly to `final_scale` at `to_episode` and stays there (CleanRL's
//! `linear_schedule`, counted in episodes like the paper's ε of Fig. 2). It
//! multiplies TD3's Gaussian σ (`algo.td3.exploration_noise` in the trainer, the
//! actor's σ_i in `up`) and DDPG's Ornstein–Uhlenbeck output. Why a schedule and not
//! a lower fixed σ: on the eq. 19 baseline a fixed σ 0.07 kept the success rate up
//! once learnt but left one seed without a first success to learn from. Measured,
//! the schedules tried kept it up on one seed of two and did not bring `up` to 90 %
//! in fewer episodes (docs/results.md, "Annealed exploration noise" and "Speed of
//! the default run"), so no shipped configuration anneals: the default
//! (`final_scale = 1`) is constant noise.

use serde::{Deserialize, Serialize};

/// `[algo.noise_anneal]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseAnneal {
    /// The last episode at full noise.
    pub from_episode: u64,
    /// The first episode at `final_scale`; `>= from_episode`.
    pub to_episode: u64,
    /// The noise scale from `to_episode` on, in `(0, 1]`; 1 keeps the noise constant.
    pub final_scale: f32,
}

impl Default for NoiseAnneal {
    fn default() -> Self {
        Self { from_episode: 0, to_episode: 0, final_scale: 1.0 }
    }
}

impl NoiseAnneal {
    /// The noise scale during episode `n` (0-based) of one env.
    pub fn scale_at(&self, n: u64) -> f32 {
        if n <= self.from_episode {
            1.0
        } else if n >= self.to_episode {
            self.final_scale
        } else {
            let t = (n - self.from_episode) as f64 / (self.to_episode - self.from_episode) as f64;
            (1.0 + (self.final_scale as f64 - 1.0) * t) as f32
        }
    }

    /// Whether the noise changes at all.
    pub fn is_constant(&self) -> bool {
        self.final_scale == 1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scale_holds_then_falls_linearly_then_stays() {
        let s = NoiseAnneal { from_episode: 400, to_episode: 600, final_scale: 0.5 };
        assert_eq!(s.scale_at(0), 1.0);
        assert_eq!(s.scale_at(400), 1.0);
        assert!((s.scale_at(500) - 0.75).abs() < 1e-6);
        assert_eq!(s.scale_at(600), 0.5);
        assert_eq!(s.scale_at(u64::MAX), 0.5);
        let step = NoiseAnneal { from_episode: 10, to_episode: 10, final_scale: 0.2 };
        assert_eq!((step.scale_at(10), step.scale_at(11)), (1.0, 0.2));
        let constant = NoiseAnneal::default();
        assert!(constant.is_constant() && (0..1000).all(|n| constant.scale_at(n) == 1.0));
    }
}
