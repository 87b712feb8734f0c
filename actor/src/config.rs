//! The `[actor]` section: envs per actor process, exploration noise (TD3/DDPG; Double
//! DQN actors explore ε-greedily by `[algo.ddqn]`, see `exploration.rs`) and how many
//! transitions go into one push to the learner.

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
}

impl Default for ActorConfig {
    fn default() -> Self {
        ActorConfig { envs: 4, noise_sigma: 0.2, noise_spread: 0.25, push_batch: 64 }
    }
}

impl ActorConfig {
    /// Range checks; the error names key, value and allowed range.
    pub fn validate(&self) -> Result<(), String> {
        if !(1..=1024).contains(&self.envs) {
            return Err(format!("actor.envs = {} is not in 1..=1024", self.envs));
        }
        if !(self.noise_sigma.is_finite() && (0.0..=10.0).contains(&self.noise_sigma)) {
            return Err(format!("actor.noise_sigma = {} is not in 0..=10", self.noise_sigma));
        }
        if !(self.noise_spread.is_finite() && (0.0..=1.0).contains(&self.noise_spread)) {
            return Err(format!("actor.noise_spread = {} is not in 0..=1", self.noise_spread));
        }
        if !(1..=65536).contains(&self.push_batch) {
            return Err(format!("actor.push_batch = {} is not in 1..=65536", self.push_batch));
        }
        Ok(())
    }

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
        let e = ActorConfig { envs: 0, ..Default::default() }.validate().unwrap_err();
        assert!(e.contains("actor.envs") && e.contains("1..=1024"), "{e}");
        let e = ActorConfig { noise_spread: 2.0, ..Default::default() }.validate().unwrap_err();
        assert!(e.contains("actor.noise_spread"), "{e}");
    }
}
