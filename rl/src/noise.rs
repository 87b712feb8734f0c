//! Gaussian exploration noise (TD3, §4.2): `a ← clip(π(s) + N(0, σ²), −1, 1)` in the
//! normalised action space, independent per dimension and step.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

#[derive(Debug, Clone)]
pub struct GaussianNoise {
    pub sigma: f32,
    rng: ChaCha8Rng,
}

impl GaussianNoise {
    pub fn new(sigma: f32, seed: u64) -> Self {
        Self { sigma, rng: ChaCha8Rng::seed_from_u64(seed) }
    }

    /// Adds noise to `action` in place and clips to `[-1, 1]`.
    pub fn perturb(&mut self, action: &mut [f32]) {
        for a in action {
            let n: f32 = StandardNormal.sample(&mut self.rng);
            *a = (*a + self.sigma * n).clamp(-1.0, 1.0);
        }
    }
}

/// Draws `N(0, σ²)` clipped to `[-c, c]` into `out` (TD3's target policy smoothing, eq. 35).
pub fn clipped_normal(rng: &mut ChaCha8Rng, sigma: f32, clip: f32, out: &mut [f32]) {
    for v in out {
        let n: f32 = StandardNormal.sample(rng);
        *v = (sigma * n).clamp(-clip, clip);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perturbation_has_the_right_spread_and_stays_in_bounds() {
        let mut g = GaussianNoise::new(0.1, 3);
        let mut sum2 = 0.0;
        for _ in 0..20000 {
            let mut a = [0.0f32];
            g.perturb(&mut a);
            sum2 += (a[0] * a[0]) as f64;
        }
        let sd = (sum2 / 20000.0).sqrt();
        assert!((sd - 0.1).abs() < 0.005, "{sd}");
        let mut a = [0.99f32; 8];
        GaussianNoise::new(5.0, 1).perturb(&mut a);
        assert!(a.iter().all(|v| (-1.0..=1.0).contains(v)));
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut d = [0.0f32; 1000];
        clipped_normal(&mut rng, 0.2, 0.5, &mut d);
        assert!(d.iter().all(|v| v.abs() <= 0.5) && d.iter().any(|v| v.abs() == 0.5));
    }
}
