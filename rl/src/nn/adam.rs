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
        let coeffs = self.begin_step();
        coeffs.apply(params, grads, &mut self.m, &mut self.v);
    }

    /// One update whose gradient is `first` plus the gradients of every shard in
    /// `rest` (`grads_of` picks a shard's; each as long as the parameters), summed
    /// and applied in chunks on the current rayon pool — the data-parallel
    /// learner's step, so no thread sits idle while one sums and steps, and nothing
    /// is allocated. With `polyak = Some((target, τ))` each chunk is then averaged
    /// into the target network, `θ' ← τθ + (1−τ)θ'`, while it is in cache. The sum
    /// lands in `first`; the result equals [`Adam::step`] with the summed gradient
    /// (followed by [`crate::nn::polyak_update`]).
    pub fn step_summed_parallel<S: Sync>(
        &mut self,
        params: &mut [f32],
        first: &mut [f32],
        rest: &[S],
        grads_of: impl Fn(&S) -> &[f32] + Sync,
        polyak: Option<(&mut [f32], f32)>,
    ) {
        use rayon::prelude::*;
        let n = self.m.len();
        assert!(
            params.len() == n && first.len() == n && rest.iter().all(|s| grads_of(s).len() == n),
            "Adam: length mismatch"
        );
        let coeffs = self.begin_step();
        let (target, tau) = match polyak {
            Some((t, tau)) => {
                assert_eq!(t.len(), n, "Adam: Polyak target length mismatch");
                (t, tau)
            }
            None => (&mut [][..], 0.0),
        };
        let chunk = |j: usize, p: &mut [f32], g: &mut [f32], m: &mut [f32], v: &mut [f32], t: &mut [f32]| {
            let at = j * PAR_CHUNK;
            for shard in rest {
                for (a, b) in g.iter_mut().zip(&grads_of(shard)[at..at + p.len()]) {
                    *a += b;
                }
            }
            coeffs.apply(p, g, m, v);
            super::polyak::soft_update(t, p, tau);
        };
        let chunks = params
            .par_chunks_mut(PAR_CHUNK)
            .zip(first.par_chunks_mut(PAR_CHUNK))
            .zip(self.m.par_chunks_mut(PAR_CHUNK))
            .zip(self.v.par_chunks_mut(PAR_CHUNK))
            .enumerate();
        if target.is_empty() {
            chunks.for_each(|(j, (((p, g), m), v))| chunk(j, p, g, m, v, &mut []));
        } else {
            chunks
                .zip(target.par_chunks_mut(PAR_CHUNK))
                .for_each(|((j, (((p, g), m), v)), t)| chunk(j, p, g, m, v, t));
        }
    }

    /// Advances the step count and returns this step's bias-corrected coefficients.
    fn begin_step(&mut self) -> StepCoeffs {
        self.step += 1;
        let AdamConfig { lr, beta1, beta2, eps } = self.cfg;
        let t = self.step as i32;
        let bc1 = 1.0 - beta1.powi(t);
        StepCoeffs {
            step_size: lr / bc1,
            bc2_sqrt: (1.0 - beta2.powi(t)).sqrt(),
            beta2,
            w1: 1.0 - beta1,
            w2: 1.0 - beta2,
            eps,
        }
    }
}

/// Parameters per parallel chunk: large enough that a chunk outweighs a task's
/// scheduling cost, small enough to balance two to a few threads.
const PAR_CHUNK: usize = 8192;

/// The scalars of one Adam step, shared by every chunk of it.
#[derive(Clone, Copy)]
struct StepCoeffs {
    step_size: f32,
    bc2_sqrt: f32,
    beta2: f32,
    w1: f32,
    w2: f32,
    eps: f32,
}

impl StepCoeffs {
    fn apply(self, params: &mut [f32], grads: &[f32], m: &mut [f32], v: &mut [f32]) {
        let StepCoeffs { step_size, bc2_sqrt, beta2, w1, w2, eps } = self;
        for (((p, g), m), v) in params.iter_mut().zip(grads).zip(m).zip(v) {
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

    /// The data-parallel step equals the serial step on the summed gradient, bit
    /// for bit (each element is summed in the same shard order), across chunk
    /// boundaries and on a two-thread pool.
    #[test]
    fn summed_parallel_step_equals_the_serial_step() {
        let n = 3 * PAR_CHUNK + 17;
        let wave = |k: f32| (0..n).map(|i| ((i as f32) * k).sin()).collect::<Vec<f32>>();
        let (g0, g1, g2) = (wave(0.37), wave(1.91), wave(0.05));
        let cfg = AdamConfig { lr: 3e-4, ..Default::default() };
        let (mut serial, mut parallel) = (Adam::new(n, cfg), Adam::new(n, cfg));
        let (mut p_serial, mut p_parallel) = (wave(0.11), wave(0.11));
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        for _ in 0..3 {
            let sum: Vec<f32> = (0..n).map(|i| g0[i] + g1[i] + g2[i]).collect();
            serial.step(&mut p_serial, &sum);
            let mut a = g0.clone();
            pool.install(|| {
                parallel.step_summed_parallel(&mut p_parallel, &mut a, &[&g1, &g2], |g| &g[..], None)
            });
            assert_eq!(a, sum, "the sum lands in the first shard");
        }
        assert_eq!(p_serial, p_parallel);
        assert_eq!((&serial.m, &serial.v, serial.step), (&parallel.m, &parallel.v, parallel.step));
        // Fused with the Polyak averaging of a target.
        let (mut t_serial, mut t_parallel) = (wave(0.7), wave(0.7));
        let sum: Vec<f32> = (0..n).map(|i| g0[i] + g1[i] + g2[i]).collect();
        serial.step(&mut p_serial, &sum);
        for (t, p) in t_serial.iter_mut().zip(&p_serial) {
            *t = 0.005 * p + (1.0 - 0.005) * *t;
        }
        let mut a = g0.clone();
        pool.install(|| {
            let target = Some((&mut t_parallel[..], 0.005));
            parallel.step_summed_parallel(&mut p_parallel, &mut a, &[&g1, &g2], |g| &g[..], target)
        });
        assert_eq!((p_serial, t_serial), (p_parallel, t_parallel));
    }
}
