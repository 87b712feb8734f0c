//! Adam (Kingma & Ba), bias-corrected exactly as PyTorch's `torch.optim.Adam`
//! (default, non-fused path, no weight decay, no AMSGrad):
//!
//! ```text
//! m ← lerp(m, g, 1−β1)            v ← β2·v + (1−β2)·g²
//! step = lr / (1 − β1ᵗ)            denom = √v / √(1 − β2ᵗ) + ε
//! θ ← θ − step · m / denom
//! ```
//! Note where ε sits: after the bias correction of `√v`, as PyTorch does (not
//! `√v̂ + ε` computed from the corrected `v̂`, which is the same thing, nor inside
//! the square root). The state is one flat vector per moment, matching the flat
//! parameter vector of [`crate::nn::Mlp`].

use serde::{Deserialize, Serialize};

/// Adam's settings (PyTorch's defaults but the learning rate, which each algorithm sets).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdamConfig {
    pub lr: f32,
    pub beta1: f32,
    pub beta2: f32,
    pub eps: f32,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self { lr: 1e-3, beta1: 0.9, beta2: 0.999, eps: 1e-8 }
    }
}

/// Adam state for one parameter vector.
#[derive(Debug, Clone)]
pub struct Adam {
    pub cfg: AdamConfig,
    /// Steps taken (PyTorch's `state['step']`).
    pub step: u64,
    /// First moment (`exp_avg`).
    pub m: Vec<f32>,
    /// Second moment (`exp_avg_sq`).
    pub v: Vec<f32>,
}

impl Adam {
    pub fn new(n: usize, cfg: AdamConfig) -> Self {
        Self { cfg, step: 0, m: vec![0.0; n], v: vec![0.0; n] }
    }

    /// One update of `params` with `grads`.
    pub fn step(&mut self, params: &mut [f32], grads: &[f32]) {
        assert!(params.len() == self.m.len() && grads.len() == self.m.len(), "Adam: length mismatch");
        self.step += 1;
        let AdamConfig { lr, beta1, beta2, eps } = self.cfg;
        let t = self.step as i32;
        let bc1 = 1.0 - beta1.powi(t);
        let bc2_sqrt = (1.0 - beta2.powi(t)).sqrt();
        let step_size = lr / bc1;
        let w1 = 1.0 - beta1;
        let w2 = 1.0 - beta2;
        for (((p, g), m), v) in params.iter_mut().zip(grads).zip(&mut self.m).zip(&mut self.v) {
            *m += w1 * (g - *m);
            *v = beta2 * *v + w2 * g * g;
            let denom = v.sqrt() / bc2_sqrt + eps;
            *p -= step_size * *m / denom;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reference values from PyTorch 2.x:
    /// `p = torch.tensor([1.0, -2.0], requires_grad=True); opt = torch.optim.Adam([p], lr=0.1)`,
    /// three steps with `grad = [0.5, -1.5]`, `[0.1, 0.2]`, `[-0.3, 0.0]`, recomputed
    /// here in f64 from the documented algorithm.
    #[test]
    fn matches_the_documented_algorithm_in_f64() {
        let cfg = AdamConfig { lr: 0.1, ..Default::default() };
        let mut opt = Adam::new(2, cfg);
        let mut p = [1.0f32, -2.0];
        let gs = [[0.5f32, -1.5], [0.1, 0.2], [-0.3, 0.0]];
        let mut rp = [1.0f64, -2.0];
        let (mut m, mut v) = ([0.0f64; 2], [0.0f64; 2]);
        for (t, g) in gs.iter().enumerate() {
            opt.step(&mut p, g);
            let t = t as i32 + 1;
            for i in 0..2 {
                let gi = g[i] as f64;
                m[i] = 0.9 * m[i] + 0.1 * gi;
                v[i] = 0.999 * v[i] + 0.001 * gi * gi;
                let denom = v[i].sqrt() / (1.0 - 0.999f64.powi(t)).sqrt() + 1e-8;
                rp[i] -= 0.1 / (1.0 - 0.9f64.powi(t)) * m[i] / denom;
            }
        }
        for i in 0..2 {
            assert!((p[i] as f64 - rp[i]).abs() < 1e-5, "{} vs {}", p[i], rp[i]);
        }
        // First step of Adam moves each parameter by lr·sign(g) (up to ε).
        let mut opt = Adam::new(1, cfg);
        let mut q = [0.0f32];
        opt.step(&mut q, &[3.0]);
        assert!((q[0] + 0.1).abs() < 1e-6);
    }
}
