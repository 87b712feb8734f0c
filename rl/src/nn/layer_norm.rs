//! Layer normalisation without a learned gain or shift (PyTorch's
//! `nn.LayerNorm(width, elementwise_affine=False)`), the row-wise pieces that
//! [`crate::nn::Mlp`] applies between a hidden layer's affine map and its activation
//! when the network is built with [`crate::nn::Mlp::with_layer_norm`].
//!
//! Why it is here: normalising the critics' hidden pre-activations keeps their
//! scale bounded while the value targets move, the regulariser that measured most
//! effective for off-policy actor-critics (Nauman et al., 2024, "Overestimation,
//! overfitting and plasticity in actor-critic"; docs/results.md has roam's runs).
//! No gain or shift: the next layer's affine map already has both, and the
//! parameter vector keeps exactly the layout of a plain network (broadcasts,
//! checkpoints and optimisers are unchanged).

/// PyTorch's default `eps` of `nn.LayerNorm`.
pub const EPS: f32 = 1e-5;

/// Normalises each `width`-long row of `z` in place to zero mean and unit
/// (biased) variance: `ẑ = (z − μ) / √(σ² + EPS)`. Stores `1 / √(σ² + EPS)` of each
/// row in `inv_std` for [`backward_rows`].
pub fn forward_rows(z: &mut [f32], width: usize, inv_std: &mut [f32]) {
    for (row, inv) in z.chunks_exact_mut(width).zip(inv_std.iter_mut()) {
        let n = width as f32;
        let mean = row.iter().sum::<f32>() / n;
        let var = row.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / n;
        *inv = 1.0 / (var + EPS).sqrt();
        for v in row.iter_mut() {
            *v = (*v - mean) * *inv;
        }
    }
}

/// Turns `d = ∂loss/∂ẑ` into `∂loss/∂z` in place, row by row, given the rows'
/// normalised values `hat` and their `inv_std` from [`forward_rows`]:
/// `∂z = inv_std · (∂ẑ − mean(∂ẑ) − ẑ · mean(∂ẑ ⊙ ẑ))`.
pub fn backward_rows(d: &mut [f32], hat: &[f32], width: usize, inv_std: &[f32]) {
    let n = width as f32;
    for ((drow, hrow), &inv) in d.chunks_exact_mut(width).zip(hat.chunks_exact(width)).zip(inv_std) {
        let mean_d = drow.iter().sum::<f32>() / n;
        let mean_dh = drow.iter().zip(hrow).map(|(a, b)| a * b).sum::<f32>() / n;
        for (g, &h) in drow.iter_mut().zip(hrow) {
            *g = inv * (*g - mean_d - h * mean_dh);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_have_zero_mean_and_unit_variance() {
        let mut z = vec![1.0f32, 2.0, 3.0, 6.0, -4.0, 0.0, 4.0, 8.0];
        let mut inv = vec![0.0; 2];
        forward_rows(&mut z, 4, &mut inv);
        for row in z.chunks_exact(4) {
            let mean = row.iter().sum::<f32>() / 4.0;
            let var = row.iter().map(|v| v * v).sum::<f32>() / 4.0;
            assert!(mean.abs() < 1e-6 && (var - 1.0).abs() < 1e-4, "{row:?}");
        }
        // Row 0: mean 3, biased variance 3.5.
        assert!((inv[0] - 1.0 / (3.5f32 + EPS).sqrt()).abs() < 1e-6);
    }
}
