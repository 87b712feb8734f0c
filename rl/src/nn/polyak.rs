//! Polyak (soft) target update `θ' ← τ·θ + (1−τ)·θ'` — the standard form; the
//! paper's eq. 22 prints τ on the wrong side (docs/paper.md §12).

use super::Mlp;

/// Moves `target` a fraction `tau` of the way towards `source` (same shapes).
pub fn polyak_update(target: &mut Mlp, source: &Mlp, tau: f32) {
    assert_eq!(target.dims(), source.dims(), "polyak_update: shapes differ");
    soft_update(target.params_mut(), source.params(), tau);
}

/// The same average over flat slices (also run chunk by chunk by
/// [`crate::nn::Adam::step_summed_parallel`]).
pub(crate) fn soft_update(target: &mut [f32], source: &[f32], tau: f32) {
    for (t, s) in target.iter_mut().zip(source) {
        *t = tau * s + (1.0 - tau) * *t;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::Activation;
    use rand::SeedableRng;

    #[test]
    fn soft_update_formula() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let src = Mlp::new(&[2, 3, 1], Activation::Relu, Activation::Identity, &mut rng);
        let mut tgt = Mlp::new(&[2, 3, 1], Activation::Relu, Activation::Identity, &mut rng);
        let before = tgt.params().to_vec();
        polyak_update(&mut tgt, &src, 0.25);
        for ((t, b), s) in tgt.params().iter().zip(&before).zip(src.params()) {
            assert!((t - (0.25 * s + 0.75 * b)).abs() < 1e-6);
        }
        polyak_update(&mut tgt, &src, 1.0);
        assert_eq!(tgt.params(), src.params());
    }
}
