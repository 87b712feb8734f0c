//! A dense multilayer perceptron with explicit forward and backward passes.
//!
//! This is the engine roam chose over a framework (docs/architecture.md, docs/benchmarks.md): fixed
//! topology, `f32`, matrix products through the `gemm` crate, every buffer
//! preallocated (a forward or backward pass at a batch size seen before allocates
//! nothing).
//!
//! Layout, chosen for speed and for PyTorch compatibility:
//! - activations are row-major `batch × features`;
//! - each layer's weight is stored as PyTorch's `nn.Linear.weight`, `[out, in]`
//!   row-major, followed by its bias `[out]`, all layers in one flat parameter vector
//!   (and one flat gradient vector of the same layout). Optimisers, Polyak averaging
//!   and weight broadcasts therefore work on one slice, and safetensors export
//!   needs no transposes: `Y = X·Wᵀ` is expressed to `gemm` through strides.
//!
//! Layer `l` of the network is index `2·l` of the equivalent
//! `torch.nn.Sequential(Linear, act, Linear, act, …)`, so the tensor names are
//! `"{2l}.weight"` / `"{2l}.bias"` (see [`Mlp::tensor_layout`]).

use super::layer_norm;
use gemm::Parallelism;
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::ops::Range;

/// An element-wise activation applied after a layer's affine map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    Relu,
    Tanh,
    Identity,
}

impl Activation {
    pub fn as_str(self) -> &'static str {
        match self {
            Activation::Relu => "relu",
            Activation::Tanh => "tanh",
            Activation::Identity => "identity",
        }
    }
}

/// Errors of the MLP engine (bad shapes or values handed in from outside).
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum NnError {
    #[error("parameter vector has {got} entries, the network needs {expected}")]
    ParamLen { expected: usize, got: usize },
    #[error("value {index} is not finite ({value})")]
    NonFinite { index: usize, value: f32 },
    #[error("tensor `{name}` has shape {got:?}, the network needs {expected:?}")]
    Shape { name: String, expected: Vec<usize>, got: Vec<usize> },
    #[error("network needs at least one layer, got dims {0:?}")]
    NoLayers(Vec<usize>),
    #[error("input has {got} values, a batch of {batch} rows × {in_dim} inputs needs {expected}")]
    Input { batch: usize, in_dim: usize, expected: usize, got: usize },
}

/// The per-pass buffers of a network: layer outputs, backward deltas, input and
/// parameter gradients. [`Mlp`] owns one (used by `forward` / `backward`); more
/// can be made with [`Mlp::workspace`] so several threads run passes of the *same*
/// parameters on different rows at once (data-parallel learner updates).
#[derive(Debug, Clone, Default)]
pub struct Workspace {
    /// Rows of the last forward pass (what `backward` differentiates).
    batch: usize,
    /// Rows the buffers can hold.
    cap: usize,
    input: Vec<f32>,
    /// Post-activation output of each layer, `cap × dims[l+1]`.
    outs: Vec<Vec<f32>>,
    /// Layer-normalised pre-activations (`cap × dims[l+1]`) and each row's
    /// `1/σ` (`cap`) of the layers with layer norm; empty for the others.
    normed: Vec<Vec<f32>>,
    inv_std: Vec<Vec<f32>>,
    /// Two ping-pong buffers for the backward pass, `cap × max width`.
    delta_a: Vec<f32>,
    delta_b: Vec<f32>,
    input_grad: Vec<f32>,
    /// Parameter gradients of the last backward pass, the layout of `Mlp::params`.
    grads: Vec<f32>,
}

impl Workspace {
    /// Parameter gradients of the last backward pass in this workspace.
    pub fn grads(&self) -> &[f32] {
        &self.grads
    }

    pub fn grads_mut(&mut self) -> &mut [f32] {
        &mut self.grads
    }

    /// Output of the last forward pass in this workspace.
    pub fn output(&self) -> &[f32] {
        let o = self.outs.last().unwrap();
        &o[..self.batch * (o.len() / self.cap.max(1))]
    }
}

/// A dense network `dims[0] → dims[1] → … → dims[L]`.
#[derive(Debug, Clone)]
pub struct Mlp {
    dims: Vec<usize>,
    acts: Vec<Activation>,
    /// Whether the hidden layers normalise their pre-activations
    /// (`crate::nn::layer_norm`); the output layer never does.
    layer_norm: bool,
    /// Start of layer `l`'s weight in `params`; its bias follows at `w_off + out·in`.
    w_off: Vec<usize>,
    params: Vec<f32>,
    ws: Workspace,
    par: Parallelism,
}

/// `dst[m×n] = A[m×k]·B[k×n]` (row-major `dst` with row stride `dst_rs`), `A` and
/// `B` given by row/column strides so transposes are free. `accumulate` adds to
/// `dst` instead of overwriting it (gemm's `read_dst`, so nothing is zeroed first).
#[allow(clippy::too_many_arguments)]
#[inline]
pub(crate) fn matmul(
    m: usize,
    n: usize,
    k: usize,
    dst: &mut [f32],
    dst_rs: usize,
    accumulate: bool,
    a: &[f32],
    a_rs: usize,
    a_cs: usize,
    b: &[f32],
    b_rs: usize,
    b_cs: usize,
    par: Parallelism,
) {
    if m == 0 || n == 0 {
        return;
    }
    // The safety argument of the raw-pointer call: every index gemm touches lies
    // inside the slices (checked, not assumed; the checks are a few integer ops).
    assert!((m - 1) * dst_rs + n <= dst.len(), "matmul: dst too small");
    if k > 0 {
        assert!((m - 1) * a_rs + (k - 1) * a_cs < a.len(), "matmul: lhs too small");
        assert!((k - 1) * b_rs + (n - 1) * b_cs < b.len(), "matmul: rhs too small");
    }
    // SAFETY: bounds checked above; `dst` does not alias `a` or `b` (distinct borrows).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            dst_rs as isize,
            accumulate,
            a.as_ptr(),
            a_cs as isize,
            a_rs as isize,
            b.as_ptr(),
            b_cs as isize,
            b_rs as isize,
            1.0f32,
            1.0f32,
            false,
            false,
            false,
            par,
        );
    }
}

pub(crate) fn parallelism(threads: usize) -> Parallelism {
    if threads <= 1 { Parallelism::None } else { Parallelism::Rayon(threads) }
}

/// Measures the f32 matrix-multiply throughput of this machine with the same
/// `gemm` call the engine uses: an `n×n×n` product repeated for at least
/// `min_seconds`, on `threads` threads. Returns GFLOP/s (2·n³ per product). The
/// learner benchmark reports its own throughput as a fraction of this.
pub fn matmul_gflops(n: usize, threads: usize, min_seconds: f64) -> f64 {
    let a: Vec<f32> = (0..n * n).map(|i| ((i % 17) as f32 - 8.0) * 0.01).collect();
    let b: Vec<f32> = (0..n * n).map(|i| ((i % 13) as f32 - 6.0) * 0.01).collect();
    let mut c = vec![0.0f32; n * n];
    let par = parallelism(threads);
    matmul(n, n, n, &mut c, n, false, &a, n, 1, &b, n, 1, par);
    let start = std::time::Instant::now();
    let mut reps = 0u64;
    while start.elapsed().as_secs_f64() < min_seconds {
        matmul(n, n, n, &mut c, n, false, &a, n, 1, &b, n, 1, par);
        reps += 1;
    }
    2.0 * (n as f64).powi(3) * reps as f64 / start.elapsed().as_secs_f64() / 1e9
}

/// Adds the bias `b` to every `out`-wide row of `y` and applies `act`, in one pass.
fn bias_then(y: &mut [f32], b: &[f32], out: usize, act: Activation) {
    match act {
        Activation::Relu => {
            for row in y.chunks_exact_mut(out) {
                for (v, bj) in row.iter_mut().zip(b) {
                    *v = (*v + bj).max(0.0);
                }
            }
        }
        Activation::Tanh => {
            for row in y.chunks_exact_mut(out) {
                for (v, bj) in row.iter_mut().zip(b) {
                    *v = (*v + bj).tanh();
                }
            }
        }
        Activation::Identity => {
            for row in y.chunks_exact_mut(out) {
                for (v, bj) in row.iter_mut().zip(b) {
                    *v += bj;
                }
            }
        }
    }
}

impl Mlp {
    /// A network with `hidden` activations on every layer but the last, which gets
    /// `output`; parameters initialised as PyTorch's `nn.Linear` does by default
    /// (kaiming-uniform with a = √5, i.e. `U(−1/√fan_in, 1/√fan_in)` for the weight,
    /// and the same bound for the bias).
    pub fn new(dims: &[usize], hidden: Activation, output: Activation, rng: &mut impl Rng) -> Self {
        let layers = dims.len().saturating_sub(1);
        let mut acts = vec![hidden; layers];
        if let Some(last) = acts.last_mut() {
            *last = output;
        }
        Self::with_activations(dims, &acts, rng).expect("dims has at least two entries")
    }

    /// A network with one activation per layer.
    pub fn with_activations(
        dims: &[usize],
        acts: &[Activation],
        rng: &mut impl Rng,
    ) -> Result<Self, NnError> {
        if dims.len() < 2 || acts.len() != dims.len() - 1 || dims.contains(&0) {
            return Err(NnError::NoLayers(dims.to_vec()));
        }
        let mut w_off = Vec::with_capacity(acts.len());
        let mut n = 0;
        for l in 0..acts.len() {
            w_off.push(n);
            n += dims[l + 1] * dims[l] + dims[l + 1];
        }
        let mut params = vec![0.0; n];
        for l in 0..acts.len() {
            let (inn, out) = (dims[l], dims[l + 1]);
            let bound = 1.0 / (inn as f32).sqrt();
            for p in &mut params[w_off[l]..w_off[l] + out * inn + out] {
                *p = rng.random_range(-bound..bound);
            }
        }
        let mut mlp = Self {
            dims: dims.to_vec(),
            acts: acts.to_vec(),
            layer_norm: false,
            w_off,
            params,
            ws: Workspace::default(),
            par: Parallelism::None,
        };
        mlp.ws = mlp.workspace(1);
        Ok(mlp)
    }

    /// The same network with layer normalisation (no gain or shift,
    /// `crate::nn::layer_norm`) between every hidden layer's affine map and its
    /// activation; the output layer stays plain. The parameters are unchanged, so
    /// this is `Sequential(Linear, LayerNorm(elementwise_affine=False), act, …,
    /// Linear)` with the same tensors.
    pub fn with_layer_norm(mut self) -> Self {
        self.layer_norm = self.acts.len() > 1;
        self.ws = self.workspace(self.ws.cap.max(1));
        self
    }

    /// Whether the hidden layers are layer-normalised ([`Mlp::with_layer_norm`]).
    pub fn layer_norm(&self) -> bool {
        self.layer_norm
    }

    /// Whether layer `l` normalises its pre-activation: a hidden layer of a
    /// layer-normalised network.
    fn normalises(&self, l: usize) -> bool {
        self.layer_norm && l + 1 < self.acts.len()
    }

    /// A fresh workspace for this network with room for `batch` rows.
    pub fn workspace(&self, batch: usize) -> Workspace {
        let layers = self.acts.len();
        let mut ws = Workspace {
            outs: vec![Vec::new(); layers],
            normed: vec![Vec::new(); layers],
            inv_std: vec![Vec::new(); layers],
            grads: vec![0.0; self.params.len()],
            ..Workspace::default()
        };
        self.reserve_in(&mut ws, batch);
        ws
    }

    /// Grows `ws` to hold `batch` rows (no-op when it already does).
    pub fn reserve_in(&self, ws: &mut Workspace, batch: usize) {
        if batch <= ws.cap {
            return;
        }
        let width = *self.dims.iter().max().unwrap();
        ws.cap = batch;
        ws.input.resize(batch * self.dims[0], 0.0);
        for (l, o) in ws.outs.iter_mut().enumerate() {
            o.resize(batch * self.dims[l + 1], 0.0);
            if self.normalises(l) {
                ws.normed[l].resize(batch * self.dims[l + 1], 0.0);
                ws.inv_std[l].resize(batch, 0.0);
            }
        }
        ws.delta_a.resize(batch * width, 0.0);
        ws.delta_b.resize(batch * width, 0.0);
        ws.input_grad.resize(batch * self.dims[0], 0.0);
    }

    /// Grows the buffers to hold `batch` rows (no-op when they already do). Call it
    /// once with the largest batch to keep every later pass free of roam's own
    /// allocations (the `gemm` crate still allocates a little scratch per product;
    /// `rl/tests/no_allocation.rs`).
    pub fn reserve(&mut self, batch: usize) {
        let mut ws = std::mem::take(&mut self.ws);
        self.reserve_in(&mut ws, batch);
        self.ws = ws;
    }

    /// Threads the matrix products may use (1 = the calling thread only).
    pub fn set_threads(&mut self, threads: usize) {
        self.par = parallelism(threads);
    }

    pub fn in_dim(&self) -> usize {
        self.dims[0]
    }

    pub fn out_dim(&self) -> usize {
        *self.dims.last().unwrap()
    }

    pub fn dims(&self) -> &[usize] {
        &self.dims
    }

    pub fn activations(&self) -> &[Activation] {
        &self.acts
    }

    pub fn num_layers(&self) -> usize {
        self.acts.len()
    }

    /// Multiply–adds of one forward pass per row (for FLOP accounting).
    pub fn macs_per_row(&self) -> usize {
        self.dims.windows(2).map(|w| w[0] * w[1]).sum()
    }

    pub fn params_len(&self) -> usize {
        self.params.len()
    }

    pub fn params(&self) -> &[f32] {
        &self.params
    }

    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    /// Gradients of the last [`Mlp::backward`], same layout as [`Mlp::params`].
    pub fn grads(&self) -> &[f32] {
        &self.ws.grads
    }

    /// Parameters and gradients together, for an optimiser step.
    pub fn params_and_grads(&mut self) -> (&mut [f32], &[f32]) {
        (&mut self.params, &self.ws.grads)
    }

    /// Copies the flat parameter vector (the broadcast format) into `out`.
    pub fn copy_params_into(&self, out: &mut [f32]) {
        out.copy_from_slice(&self.params);
    }

    /// Replaces every parameter from a flat vector (as [`Mlp::copy_params_into`]
    /// writes it); rejects a wrong length or a non-finite value and then leaves the
    /// network unchanged.
    pub fn load_params(&mut self, flat: &[f32]) -> Result<(), NnError> {
        if flat.len() != self.params.len() {
            return Err(NnError::ParamLen { expected: self.params.len(), got: flat.len() });
        }
        if let Some((index, &value)) = flat.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(NnError::NonFinite { index, value });
        }
        self.params.copy_from_slice(flat);
        Ok(())
    }

    /// Copies the parameters of a network of the same shape (target-network init).
    pub fn copy_params_from(&mut self, other: &Mlp) {
        assert_eq!(self.dims, other.dims, "copy_params_from: shapes differ");
        self.params.copy_from_slice(&other.params);
    }

    /// PyTorch `state_dict` names (relative to the module), shapes and ranges in the
    /// flat parameter vector: `0.weight [h1, in]`, `0.bias [h1]`, `2.weight`, …
    pub fn tensor_layout(&self) -> Vec<(String, Vec<usize>, Range<usize>)> {
        let mut v = Vec::with_capacity(2 * self.acts.len());
        for l in 0..self.acts.len() {
            let (inn, out) = (self.dims[l], self.dims[l + 1]);
            let w = self.w_off[l];
            v.push((format!("{}.weight", 2 * l), vec![out, inn], w..w + out * inn));
            v.push((format!("{}.bias", 2 * l), vec![out], w + out * inn..w + out * inn + out));
        }
        v
    }

    /// Output of the last forward pass, `batch × out_dim`.
    pub fn output(&self) -> &[f32] {
        &self.ws.outs[self.acts.len() - 1][..self.ws.batch * self.out_dim()]
    }

    /// Runs the network on `batch` rows of `x` (row-major, `batch × in_dim`) and
    /// returns the `batch × out_dim` output; keeps what `backward` needs.
    ///
    /// Panics if `x.len() != batch · in_dim` (a caller bug: roles validate
    /// messages before they reach the network).
    pub fn forward(&mut self, x: &[f32], batch: usize) -> &[f32] {
        let mut ws = std::mem::take(&mut self.ws);
        self.forward_in(&mut ws, x, batch);
        self.ws = ws;
        self.output()
    }

    /// [`Mlp::forward`] for inputs from outside (e.g. an inference request): a
    /// wrong length or a non-finite value is an error instead of a panic.
    pub fn try_forward(&mut self, x: &[f32], batch: usize) -> Result<&[f32], NnError> {
        let expected = batch * self.dims[0];
        if x.len() != expected {
            return Err(NnError::Input { batch, in_dim: self.dims[0], expected, got: x.len() });
        }
        if let Some((index, &value)) = x.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(NnError::NonFinite { index, value });
        }
        Ok(self.forward(x, batch))
    }

    /// [`Mlp::forward`] with the buffers of `ws` (the parameters are only read, so
    /// several workspaces can run passes concurrently).
    pub fn forward_in<'w>(&self, ws: &'w mut Workspace, x: &[f32], batch: usize) -> &'w [f32] {
        assert_eq!(x.len(), batch * self.dims[0], "Mlp::forward: input length != batch × in_dim");
        self.reserve_in(ws, batch);
        ws.batch = batch;
        ws.input[..x.len()].copy_from_slice(x);
        for l in 0..self.acts.len() {
            let (inn, out) = (self.dims[l], self.dims[l + 1]);
            let (prev, cur) = ws.outs.split_at_mut(l);
            let xin: &[f32] = if l == 0 { &ws.input[..batch * inn] } else { &prev[l - 1][..batch * inn] };
            let y = &mut cur[0][..batch * out];
            let w = &self.params[self.w_off[l]..self.w_off[l] + out * inn];
            let b = &self.params[self.w_off[l] + out * inn..self.w_off[l] + out * inn + out];
            // Y = X·Wᵀ: W is [out, in] row-major, so Wᵀ has row stride 1, column stride in.
            matmul(batch, out, inn, y, out, false, xin, inn, 1, w, 1, inn, self.par);
            if self.normalises(l) {
                let (inv, normed) = (&mut ws.inv_std[l][..batch], &mut ws.normed[l][..batch * out]);
                match self.acts[l] {
                    Activation::Relu => layer_norm::forward_rows(y, b, out, inv, normed, |v| v.max(0.0)),
                    Activation::Tanh => layer_norm::forward_rows(y, b, out, inv, normed, f32::tanh),
                    Activation::Identity => layer_norm::forward_rows(y, b, out, inv, normed, |v| v),
                }
            } else {
                bias_then(y, b, out, self.acts[l]);
            }
        }
        &ws.outs[self.acts.len() - 1][..batch * self.out_dim()]
    }

    /// Backpropagates `d_out = ∂loss/∂output` (`batch × out_dim`) of the last forward
    /// pass into the parameter gradients (overwritten, not accumulated).
    pub fn backward(&mut self, d_out: &[f32]) {
        let mut ws = std::mem::take(&mut self.ws);
        self.backprop(&mut ws, d_out, true, false);
        self.ws = ws;
    }

    /// [`Mlp::backward`] in `ws` (gradients land in `ws.grads()`).
    pub fn backward_in(&self, ws: &mut Workspace, d_out: &[f32]) {
        self.backprop(ws, d_out, true, false);
    }

    /// [`Mlp::input_grad`] in `ws`.
    pub fn input_grad_in<'w>(&self, ws: &'w mut Workspace, d_out: &[f32]) -> &'w [f32] {
        self.backprop(ws, d_out, false, true);
        &ws.input_grad[..ws.batch * self.dims[0]]
    }

    /// As [`Mlp::backward`], and also returns `∂loss/∂input` (`batch × in_dim`).
    pub fn backward_with_input_grad(&mut self, d_out: &[f32]) -> &[f32] {
        let mut ws = std::mem::take(&mut self.ws);
        self.backprop(&mut ws, d_out, true, true);
        self.ws = ws;
        &self.ws.input_grad[..self.ws.batch * self.dims[0]]
    }

    /// Only `∂loss/∂input`, parameter gradients untouched: the critic's part of the
    /// actor update (dQ/da), where the critic's own weights do not learn.
    pub fn input_grad(&mut self, d_out: &[f32]) -> &[f32] {
        let mut ws = std::mem::take(&mut self.ws);
        self.backprop(&mut ws, d_out, false, true);
        self.ws = ws;
        &self.ws.input_grad[..self.ws.batch * self.dims[0]]
    }

    fn backprop(&self, ws: &mut Workspace, d_out: &[f32], param_grads: bool, input_grad: bool) {
        let batch = ws.batch;
        let layers = self.acts.len();
        assert_eq!(d_out.len(), batch * self.out_dim(), "Mlp::backward: d_out length != batch × out_dim");
        ws.delta_a[..d_out.len()].copy_from_slice(d_out);
        for l in (0..layers).rev() {
            let (inn, out) = (self.dims[l], self.dims[l + 1]);
            let y = &ws.outs[l][..batch * out];
            let dz = &mut ws.delta_a[..batch * out];
            // ∂/∂pre-activation from ∂/∂output, using the stored post-activation output.
            match self.acts[l] {
                Activation::Relu => {
                    for (d, &v) in dz.iter_mut().zip(y) {
                        *d = if v > 0.0 { *d } else { 0.0 };
                    }
                }
                Activation::Tanh => {
                    for (d, &v) in dz.iter_mut().zip(y) {
                        *d *= 1.0 - v * v;
                    }
                }
                Activation::Identity => {}
            }
            if self.normalises(l) {
                layer_norm::backward_rows(dz, &ws.normed[l][..batch * out], out, &ws.inv_std[l][..batch]);
            }
            let dz = &ws.delta_a[..batch * out];
            let xin: &[f32] = if l == 0 { &ws.input[..batch * inn] } else { &ws.outs[l - 1][..batch * inn] };
            let w_off = self.w_off[l];
            if param_grads {
                let (gw, gb) = ws.grads[w_off..w_off + out * inn + out].split_at_mut(out * inn);
                // dW[out×in] = dZᵀ·X: dZᵀ has row stride 1 and column stride out.
                matmul(out, inn, batch, gw, inn, false, dz, 1, out, xin, inn, 1, self.par);
                gb.fill(0.0);
                for row in dz.chunks_exact(out) {
                    for (g, d) in gb.iter_mut().zip(row) {
                        *g += d;
                    }
                }
            }
            if l > 0 || input_grad {
                let w = &self.params[w_off..w_off + out * inn];
                let dst =
                    if l > 0 { &mut ws.delta_b[..batch * inn] } else { &mut ws.input_grad[..batch * inn] };
                // dX[B×in] = dZ·W.
                matmul(batch, inn, out, dst, inn, false, dz, out, 1, w, inn, 1, self.par);
                if l > 0 {
                    std::mem::swap(&mut ws.delta_a, &mut ws.delta_b);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// Loss = Σ c ⊙ output (a fixed random projection), evaluated in f64.
    fn loss(net: &mut Mlp, x: &[f32], batch: usize, c: &[f32]) -> f64 {
        net.forward(x, batch).iter().zip(c).map(|(o, c)| *o as f64 * *c as f64).sum()
    }

    fn close(a: f64, b: f64, what: &str) {
        let tol = 2e-2 * a.abs().max(b.abs()) + 2e-3;
        assert!((a - b).abs() <= tol, "{what}: analytic {a} vs numeric {b}");
    }

    fn check(acts: &[Activation], seed: u64) {
        check_net(acts, seed, false)
    }

    fn check_net(acts: &[Activation], seed: u64, layer_norm: bool) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let dims = [5, 7, 6, 3];
        let mut net = Mlp::with_activations(&dims[..acts.len() + 1], acts, &mut rng).unwrap();
        if layer_norm {
            net = net.with_layer_norm();
            assert_eq!(net.layer_norm(), acts.len() > 1);
        }
        let batch = 4;
        let x: Vec<f32> = (0..batch * 5).map(|_| rng.random_range(-1.0..1.0)).collect();
        let out = net.out_dim();
        let c: Vec<f32> = (0..batch * out).map(|_| rng.random_range(-1.0..1.0)).collect();
        loss(&mut net, &x, batch, &c);
        let dx = net.backward_with_input_grad(&c).to_vec();
        let grads = net.grads().to_vec();
        let eps = 1e-3f32;
        for (i, &grad) in grads.iter().enumerate() {
            let p0 = net.params()[i];
            net.params_mut()[i] = p0 + eps;
            let lp = loss(&mut net, &x, batch, &c);
            net.params_mut()[i] = p0 - eps;
            let lm = loss(&mut net, &x, batch, &c);
            net.params_mut()[i] = p0;
            close(grad as f64, (lp - lm) / (2.0 * eps as f64), &format!("{acts:?} param {i}"));
        }
        let mut xp = x.clone();
        for i in 0..x.len() {
            xp[i] = x[i] + eps;
            let lp = loss(&mut net, &xp, batch, &c);
            xp[i] = x[i] - eps;
            let lm = loss(&mut net, &xp, batch, &c);
            xp[i] = x[i];
            close(dx[i] as f64, (lp - lm) / (2.0 * eps as f64), &format!("{acts:?} input {i}"));
        }
        // Input-only gradient equals the full pass's input gradient.
        loss(&mut net, &x, batch, &c);
        let dx2 = net.input_grad(&c).to_vec();
        assert_eq!(dx, dx2);
    }

    #[test]
    fn gradients_match_finite_differences_for_every_activation() {
        use Activation::*;
        for (s, acts) in [
            vec![Relu, Relu, Identity],
            vec![Tanh, Tanh, Tanh],
            vec![Relu, Relu, Tanh],
            vec![Identity],
            vec![Tanh],
            vec![Relu, Identity],
        ]
        .iter()
        .enumerate()
        {
            check(acts, 10 + s as u64);
        }
    }

    #[test]
    fn layer_norm_gradients_match_finite_differences() {
        use Activation::*;
        for (s, acts) in
            [vec![Relu, Relu, Identity], vec![Tanh, Tanh, Tanh], vec![Identity, Identity]].iter().enumerate()
        {
            check_net(acts, 20 + s as u64, true);
        }
    }

    #[test]
    fn layer_norm_forward_matches_naive() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut net =
            Mlp::new(&[3, 4, 1], Activation::Relu, Activation::Identity, &mut rng).with_layer_norm();
        let x = [0.3f32, -0.2, 0.9];
        let y = net.forward(&x, 1)[0];
        let p = net.params().to_vec();
        let z: Vec<f32> =
            (0..4).map(|j| (0..3).map(|k| p[j * 3 + k] * x[k]).sum::<f32>() + p[12 + j]).collect();
        let mean = z.iter().sum::<f32>() / 4.0;
        let var = z.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / 4.0;
        let h: Vec<f32> = z.iter().map(|v| ((v - mean) / (var + 1e-5).sqrt()).max(0.0)).collect();
        let want = (0..4).map(|j| p[16 + j] * h[j]).sum::<f32>() + p[20];
        assert!((want - y).abs() < 1e-5, "{want} vs {y}");
        // The plain network of the same parameters differs: the norm is really applied.
        let mut plain = Mlp::new(&[3, 4, 1], Activation::Relu, Activation::Identity, &mut rng);
        plain.load_params(&p).unwrap();
        assert!((plain.forward(&x, 1)[0] - y).abs() > 1e-4);
    }

    #[test]
    fn pytorch_default_init_bounds() {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let net = Mlp::new(&[16, 64, 1], Activation::Relu, Activation::Identity, &mut rng);
        for (name, _, r) in net.tensor_layout() {
            let fan_in = if name.starts_with("0.") { 16.0f32 } else { 64.0 };
            let bound = 1.0 / fan_in.sqrt();
            let s = &net.params()[r];
            assert!(s.iter().all(|v| v.abs() <= bound), "{name}");
            // Uniform over the interval: the extremes are actually used.
            assert!(s.iter().cloned().fold(0.0f32, f32::max) > 0.8 * bound, "{name}");
        }
    }

    #[test]
    fn forward_matches_naive_and_batch_rows_are_independent() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut net = Mlp::new(&[3, 4, 2], Activation::Tanh, Activation::Identity, &mut rng);
        let x = [0.1f32, -0.4, 0.7, 1.0, 0.0, -1.0];
        let y = net.forward(&x, 2).to_vec();
        let p = net.params().to_vec();
        for r in 0..2 {
            let h: Vec<f32> = (0..4)
                .map(|j| ((0..3).map(|k| p[j * 3 + k] * x[r * 3 + k]).sum::<f32>() + p[12 + j]).tanh())
                .collect();
            for o in 0..2 {
                let v = (0..4).map(|j| p[16 + o * 4 + j] * h[j]).sum::<f32>() + p[24 + o];
                assert!((v - y[r * 2 + o]).abs() < 1e-5);
            }
        }
        let y1 = net.forward(&x[3..], 1).to_vec();
        assert!((y1[0] - y[2]).abs() < 1e-6 && (y1[1] - y[3]).abs() < 1e-6);
    }

    #[test]
    fn load_params_rejects_bad_vectors() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut net = Mlp::new(&[3, 4, 2], Activation::Relu, Activation::Identity, &mut rng);
        let n = net.params_len();
        assert_eq!(net.load_params(&vec![0.0; n - 1]), Err(NnError::ParamLen { expected: n, got: n - 1 }));
        let mut bad = vec![0.5; n];
        bad[7] = f32::NAN;
        assert!(matches!(net.load_params(&bad), Err(NnError::NonFinite { index: 7, .. })));
        assert!(matches!(net.try_forward(&[0.0; 5], 2), Err(NnError::Input { expected: 6, got: 5, .. })));
        assert!(matches!(
            net.try_forward(&[0.0, f32::INFINITY, 0.0], 1),
            Err(NnError::NonFinite { index: 1, .. })
        ));
        assert_eq!(net.try_forward(&[0.0; 6], 2).unwrap().len(), 4);
        let mut flat = vec![0.0; n];
        net.copy_params_into(&mut flat);
        flat[0] = 0.25;
        net.load_params(&flat).unwrap();
        assert_eq!(net.params()[0], 0.25);
    }

    #[test]
    fn multithreaded_products_agree() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut a = Mlp::new(&[24, 256, 256, 2], Activation::Relu, Activation::Tanh, &mut rng);
        let mut b = a.clone();
        b.set_threads(2);
        let x: Vec<f32> = (0..64 * 24).map(|_| rng.random_range(-1.0..1.0)).collect();
        let ya = a.forward(&x, 64).to_vec();
        let yb = b.forward(&x, 64).to_vec();
        for (u, v) in ya.iter().zip(&yb) {
            assert!((u - v).abs() < 1e-5);
        }
    }
}
