//! The `[actor]` section: envs per actor process, exploration noise (TD3/DDPG; Double
//! DQN actors explore ε-greedily by `[algo.ddqn]`, see `exploration.rs`) and how many
//! transitions go into one push to the learner; its range checks.

use roam_config_core::check::{in_range, within};
use roam_config_core::{ConfigError, KeyPath, Validate};

/// Actor-role parameters with their defaults.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActorConfig {
    /// Environments per actor process, stepped as one `VecEnv` (1..=1024).
    pub envs: usize,
    /// Base Gaussian exploration noise σ (fraction of the action half-range, 0..=10).
    pub noise_sigma: f32,
    /// Ape-X spread: actor i of N explores with σ_i = σ · spread^(i/(N−1))
    /// (actor 0 gets σ, the last one σ·spread; 0..=1, 1 = every actor the same).
    pub noise_spread: f32,
    /// Transitions per `TransitionBatch` pushed to the learner (1..=65536).
    pub push_batch: usize,
    /// Inference requests kept in flight on the Act stream (gRPC; 1..=8, at most
    /// `envs`): the envs are split into this many groups, and each group's request is
    /// on its way while the others step. 1 = one blocking round trip per step of all envs.
    pub inflight_groups: usize,
}

impl Default for ActorConfig {
    fn default() -> Self {
        ActorConfig { envs: 4, noise_sigma: 0.2, noise_spread: 0.25, push_batch: 64, inflight_groups: 1 }
    }
}

impl Validate for ActorConfig {
    /// Range checks; the error names key, value and allowed range.
    fn validate(&self, at: &KeyPath) -> Result<(), ConfigError> {
        in_range(at, "envs", self.envs, 1, 1024)?;
        within(at, "noise_sigma", self.noise_sigma, 0.0, 10.0)?;
        within(at, "noise_spread", self.noise_spread, 0.0, 1.0)?;
        in_range(at, "push_batch", self.push_batch, 1, 65536)?;
        let most = roam_proto::transport::MAX_IN_FLIGHT.min(self.envs);
        in_range(at, "inflight_groups", self.inflight_groups, 1, most)
    }
}

impl ActorConfig {
    /// σ_i of actor `id` among `actors` (Ape-X style geometric spread).
    pub fn sigma_for(&self, id: usize, actors: usize) -> f32 {
        if actors <= 1 {
            return self.noise_sigma;
        }
        self.noise_sigma * self.noise_spread.powf(id as f32 / (actors - 1) as f32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sigma_spreads_geometrically_and_validation_names_the_key() {
        let c = ActorConfig { noise_sigma: 0.4, noise_spread: 0.25, ..Default::default() };
        assert_eq!(c.sigma_for(0, 1), 0.4);
        assert!((c.sigma_for(0, 3) - 0.4).abs() < 1e-6);
        assert!((c.sigma_for(1, 3) - 0.2).abs() < 1e-6);
        assert!((c.sigma_for(2, 3) - 0.1).abs() < 1e-6);
        let at = KeyPath::new("actor");
        let e = ActorConfig { envs: 0, ..Default::default() }.validate(&at).unwrap_err().to_string();
        assert_eq!(e, "`actor.envs` = 0; allowed: 1..=1024");
        let e =
            ActorConfig { noise_spread: 2.0, ..Default::default() }.validate(&at).unwrap_err().to_string();
        assert_eq!(e, "`actor.noise_spread` = 2; allowed: [0, 1]");
        let e = ActorConfig { envs: 4, inflight_groups: 5, ..Default::default() }
            .validate(&at)
            .unwrap_err()
            .to_string();
        assert_eq!(e, "`actor.inflight_groups` = 5; allowed: 1..=4");
        let e = ActorConfig { envs: 64, inflight_groups: 9, ..Default::default() }
            .validate(&at)
            .unwrap_err()
            .to_string();
        assert_eq!(e, "`actor.inflight_groups` = 9; allowed: 1..=8");
    }
}
