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

/// Lanes of the partial sums: eight independent accumulators let the compiler
/// keep the reductions in SIMD registers (a single running `f32` sum is one long
/// dependency chain, which made these passes cost a third of a TD3 update).
const LANES: usize = 8;

/// `Σ f(a_i, b_i)` over two equally long slices, in [`LANES`] partial sums.
#[inline]
fn sum_pairs(a: &[f32], b: &[f32], f: impl Fn(f32, f32) -> f32) -> f32 {
    let mut acc = [0.0f32; LANES];
    let (ac, bc) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
    let tail: f32 = ac.remainder().iter().zip(bc.remainder()).map(|(&x, &y)| f(x, y)).sum();
    for (x, y) in ac.zip(bc) {
        for k in 0..LANES {
            acc[k] += f(x[k], y[k]);
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// Adds `bias` to each `width`-long row of `z`, normalises the row to zero mean
/// and unit (biased) variance, `ẑ = (z − μ) / √(σ² + EPS)`, keeps `ẑ` in `normed`
/// and `1 / √(σ² + EPS)` in `inv_std` (what [`backward_rows`] needs), and leaves
/// `act(ẑ)` in `z`: three passes over each row.
pub fn forward_rows(
    z: &mut [f32],
    bias: &[f32],
    width: usize,
    inv_std: &mut [f32],
    normed: &mut [f32],
    act: impl Fn(f32) -> f32,
) {
    let n = width as f32;
    for ((row, inv), hat) in
        z.chunks_exact_mut(width).zip(inv_std.iter_mut()).zip(normed.chunks_exact_mut(width))
    {
        for (v, b) in row.iter_mut().zip(bias) {
            *v += b;
        }
        let mean = sum_pairs(row, row, |v, _| v) / n;
        let var = sum_pairs(row, row, |v, _| (v - mean) * (v - mean)) / n;
        *inv = 1.0 / (var + EPS).sqrt();
        for (v, h) in row.iter_mut().zip(hat.iter_mut()) {
            *h = (*v - mean) * *inv;
            *v = act(*h);
        }
    }
}

/// Turns `d = ∂loss/∂ẑ` into `∂loss/∂z` in place, row by row, given the rows'
/// normalised values `hat` and their `inv_std` from [`forward_rows`]:
/// `∂z = inv_std · (∂ẑ − mean(∂ẑ) − ẑ · mean(∂ẑ ⊙ ẑ))`.
pub fn backward_rows(d: &mut [f32], hat: &[f32], width: usize, inv_std: &[f32]) {
    let n = width as f32;
    for ((drow, hrow), &inv) in d.chunks_exact_mut(width).zip(hat.chunks_exact(width)).zip(inv_std) {
        let mean_d = sum_pairs(drow, drow, |d, _| d) / n;
        let mean_dh = sum_pairs(drow, hrow, |d, h| d * h) / n;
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
        // Two rows of 12 (a full lane chunk and a tail), shifted by the bias.
        let mut z: Vec<f32> = (0..24).map(|i| ((i * 7 % 11) as f32) - 3.0).collect();
        let bias: Vec<f32> = (0..12).map(|j| j as f32 * 0.5).collect();
        let (mut inv, mut hat) = (vec![0.0; 2], vec![0.0; 24]);
        let want: Vec<f32> = z.iter().enumerate().map(|(i, v)| v + bias[i % 12]).collect();
        forward_rows(&mut z, &bias, 12, &mut inv, &mut hat, |v| v.max(0.0));
        for (r, row) in hat.chunks_exact(12).enumerate() {
            let mean = row.iter().sum::<f32>() / 12.0;
            let var = row.iter().map(|v| v * v).sum::<f32>() / 12.0;
            assert!(mean.abs() < 1e-6 && (var - 1.0).abs() < 1e-4, "{row:?}");
            let w = &want[r * 12..(r + 1) * 12];
            let m = w.iter().sum::<f32>() / 12.0;
            let v = w.iter().map(|x| (x - m) * (x - m)).sum::<f32>() / 12.0;
            assert!((inv[r] - 1.0 / (v + EPS).sqrt()).abs() < 1e-5);
        }
        // The activation applies to the normalised values.
        assert!(z.iter().zip(&hat).all(|(y, h)| *y == h.max(0.0)));
    }
}
