//! Losses with their gradients: each returns the loss and writes `∂loss/∂pred`
//! into a caller buffer (no allocation), ready for [`crate::nn::Mlp::backward`].

/// Mean squared error `mean((p − y)²)` (PyTorch `F.mse_loss`, reduction "mean").
pub fn mse(pred: &[f32], target: &[f32], grad: &mut [f32]) -> f32 {
    assert!(pred.len() == target.len() && grad.len() == pred.len(), "mse: length mismatch");
    let n = pred.len() as f32;
    let mut sum = 0.0f64;
    for ((g, p), y) in grad.iter_mut().zip(pred).zip(target) {
        let e = p - y;
        sum += (e * e) as f64;
        *g = 2.0 * e / n;
    }
    (sum / n as f64) as f32
}

/// Huber / smooth-L1 loss with threshold `delta` (PyTorch `F.smooth_l1_loss` with
/// `beta = delta`, reduction "mean"), the usual choice for DQN.
pub fn huber(pred: &[f32], target: &[f32], delta: f32, grad: &mut [f32]) -> f32 {
    assert!(pred.len() == target.len() && grad.len() == pred.len(), "huber: length mismatch");
    let n = pred.len() as f32;
    let mut sum = 0.0f64;
    for ((g, p), y) in grad.iter_mut().zip(pred).zip(target) {
        let e = p - y;
        if e.abs() < delta {
            sum += (0.5 * e * e / delta) as f64;
            *g = e / delta / n;
        } else {
            sum += (e.abs() - 0.5 * delta) as f64;
            *g = e.signum() / n;
        }
    }
    (sum / n as f64) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(f: &dyn Fn(&[f32], &mut [f32]) -> f32) {
        let p = [0.3f32, -1.2, 2.5, 0.05];
        let mut g = [0.0; 4];
        f(&p, &mut g);
        let mut scratch = [0.0; 4];
        for i in 0..4 {
            let eps = 1e-3;
            let mut q = p;
            q[i] += eps;
            let lp = f(&q, &mut scratch) as f64;
            q[i] -= 2.0 * eps;
            let lm = f(&q, &mut scratch) as f64;
            let num = (lp - lm) / (2.0 * eps as f64);
            assert!((num - g[i] as f64).abs() < 1e-3, "{i}: {num} vs {}", g[i]);
        }
    }

    #[test]
    fn gradients_match_finite_differences() {
        let y = [0.0f32, 0.5, -1.0, 0.1];
        check(&|p, g| mse(p, &y, g));
        check(&|p, g| huber(p, &y, 1.0, g));
        let mut g = [0.0; 2];
        assert!((mse(&[1.0, 3.0], &[0.0, 1.0], &mut g) - 2.5).abs() < 1e-6);
        assert!((huber(&[3.0], &[0.0], 1.0, &mut g[..1]) - 2.5).abs() < 1e-6);
    }
}
