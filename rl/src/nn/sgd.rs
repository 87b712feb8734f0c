//! Stochastic gradient descent with optional momentum, as PyTorch's
//! `torch.optim.SGD` (no dampening, no Nesterov): `b ← μ·b + g`, `θ ← θ − lr·b`.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SgdConfig {
    pub lr: f32,
    pub momentum: f32,
}

impl Default for SgdConfig {
    fn default() -> Self {
        Self { lr: 1e-2, momentum: 0.0 }
    }
}

#[derive(Debug, Clone)]
pub struct Sgd {
    pub cfg: SgdConfig,
    pub buf: Vec<f32>,
    started: bool,
}

impl Sgd {
    pub fn new(n: usize, cfg: SgdConfig) -> Self {
        Self { cfg, buf: vec![0.0; n], started: false }
    }

    pub fn step(&mut self, params: &mut [f32], grads: &[f32]) {
        assert!(params.len() == self.buf.len() && grads.len() == self.buf.len(), "Sgd: length mismatch");
        let SgdConfig { lr, momentum } = self.cfg;
        if momentum == 0.0 {
            for (p, g) in params.iter_mut().zip(grads) {
                *p -= lr * g;
            }
            return;
        }
        // PyTorch initialises the momentum buffer with the first gradient.
        let first = !self.started;
        self.started = true;
        for ((p, g), b) in params.iter_mut().zip(grads).zip(&mut self.buf) {
            *b = if first { *g } else { momentum * *b + g };
            *p -= lr * *b;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn momentum_follows_pytorch() {
        let mut s = Sgd::new(1, SgdConfig { lr: 0.1, momentum: 0.9 });
        let mut p = [1.0f32];
        s.step(&mut p, &[1.0]);
        assert!((p[0] - 0.9).abs() < 1e-6);
        s.step(&mut p, &[1.0]);
        assert!((p[0] - (0.9 - 0.19)).abs() < 1e-6);
        let mut plain = Sgd::new(1, SgdConfig { lr: 0.5, momentum: 0.0 });
        plain.step(&mut p, &[0.2]);
        assert!((p[0] - 0.61).abs() < 1e-6);
    }
}
