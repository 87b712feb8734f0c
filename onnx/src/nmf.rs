//! The NMF encoder of roam (`roam_rl::nmf::encode`, defined step by step in
//! docs/nmf.md) as ONNX nodes: the normalised scan `v` `[batch, beams]` becomes its
//! `rank` features `h ≥ 0` for the fixed basis `W`, step by step as roam computes
//! them, so the same f32 scan gives the same bits:
//!
//! ```text
//! v⁺ = Relu(v);  b = Σ_i v⁺_i W_i            (products, CumSum over i, last)
//! h = Expand(Σ_a b_a / Σ_ac G_ac)            (CumSum over a, last; Σ G folded in f32)
//! sweep k = 1 … iters (unrolled):
//!   d = Σ_c h_c G_c                          (products, CumSum over c, last)
//!   new = Where(d > 0, h · (b / d), h)
//!   done = Σ_a |new − h| ≤ tol · Σ_a new     (tol > 0 only; CumSum over a, last)
//!   h = Where(stopped, h, new);  stopped = stopped ∨ done
//! ```
//!
//! Every sum is a CumSum along its index and its last entry: CumSum adds in index
//! order, which is roam's order (a MatMul or ReduceSum may add in any order, and
//! the per-observation early stop compares two sums, so an ulp there can change
//! how many sweeps a row runs). `G = WᵀW` comes from roam (`NmfBasis::gram`), not
//! recomputed. The graph has about 18 nodes per sweep; opset 17 (`graph::OPSET`)
//! takes Unsqueeze's axes and Slice's bounds as inputs.

use crate::graph::{Attr, Graph};

/// The encoder's basis and settings, as a checkpoint stores them.
#[derive(Debug, Clone, PartialEq)]
pub struct NmfEncoder {
    pub rank: usize,
    /// `W` row-major `[beams, rank]` (`W_ia` at `i · rank + a`), entries ≥ 0.
    pub basis: Vec<f32>,
    /// `G = WᵀW` row-major `[rank, rank]`, as roam computes it.
    pub gram: Vec<f32>,
    /// Most sweeps per scan.
    pub iters: usize,
    /// Relative L1 change at which a row stops (0: every row runs `iters`).
    pub tol: f64,
}

/// The most sweeps the graph unrolls (`env.nmf.encode_iters`' upper bound).
pub const MAX_ITERS: usize = 10_000;

impl NmfEncoder {
    /// The features it contributes for a scan of `beams`, or what is wrong.
    pub(crate) fn check(&self, beams: usize) -> Result<usize, String> {
        let r = self.rank;
        if r == 0 || r > beams {
            return Err(format!("NMF rank {r} for {beams} beams: need 1 <= rank <= beams"));
        }
        if self.basis.len() != beams * r || self.gram.len() != r * r {
            return Err(format!(
                "NMF basis of {} and Gram matrix of {} values for {beams} beams × rank {r}",
                self.basis.len(),
                self.gram.len()
            ));
        }
        if let Some(i) = self.basis.iter().position(|x| !(x.is_finite() && *x >= 0.0)) {
            return Err(format!(
                "NMF basis entry W[{}][{}] = {}: must be finite and >= 0",
                i / r,
                i % r,
                self.basis[i]
            ));
        }
        if self.iters > MAX_ITERS || !(self.tol.is_finite() && self.tol >= 0.0) {
            return Err(format!(
                "NMF encoder iters {} (at most {MAX_ITERS}), tol {} (finite, >= 0)",
                self.iters, self.tol
            ));
        }
        Ok(r)
    }
}

/// Shared constants of the encoder's nodes.
struct Consts {
    axis1: String,
    unsqueeze2: String,
    last_rank: String,
    zero: String,
    /// Slice of the last feature: start, end, axes.
    last_slice: [String; 3],
}

/// The features `[batch, rank]` of the normalised scan `v` `[batch, beams]`.
pub(crate) fn features(g: &mut Graph, enc: &NmfEncoder, beams: usize, v: &str) -> String {
    let r = enc.rank;
    let c = Consts {
        axis1: g.int_init("axis1", &[], &[1]),
        unsqueeze2: g.int_init("axes2", &[1], &[2]),
        last_rank: g.int_init("last_feature", &[], &[r as i64 - 1]),
        zero: g.float_init("zero", &[], &[0.0]),
        last_slice: [
            g.int_init("last_start", &[1], &[r as i64 - 1]),
            g.int_init("last_end", &[1], &[r as i64]),
            g.int_init("slice_axes", &[1], &[1]),
        ],
    };
    // Step 1: b_a = Σ_i v⁺_i W_ia, i in order.
    let vplus = g.node("Relu", &[v], &[]);
    let w = g.float_init("nmf_basis", &[beams, r], &enc.basis);
    let last_beam = g.int_init("last_beam", &[], &[beams as i64 - 1]);
    let b = weighted_rows(g, &c, &vplus, &w, &last_beam);
    // Step 2: h⁰ = α everywhere, α = Σ_a b_a / Σ_ac G_ac (0 when that is not > 0).
    let num = row_sum(g, &c, &b);
    let den = enc.gram.iter().fold(0.0f32, |s, x| s + x);
    let alpha = if den > 0.0 {
        let den = g.float_init("gram_sum", &[], &[den]);
        g.node("Div", &[&num, &den], &[])
    } else {
        g.node("Mul", &[&num, &c.zero], &[])
    };
    let shape = g.int_init("feature_shape", &[2], &[1, r as i64]);
    let mut h = g.node("Expand", &[&alpha, &shape], &[]);
    // Step 3.
    let gram = g.float_init("nmf_gram", &[r, r], &enc.gram);
    let tol = g.float_init("nmf_tol", &[], &[enc.tol as f32]);
    let stops = (enc.tol as f32) > 0.0;
    let mut stopped: Option<String> = None;
    for k in 1..=enc.iters {
        let d = weighted_rows(g, &c, &h, &gram, &c.last_rank);
        let pos = g.node("Greater", &[&d, &c.zero], &[]);
        let ratio = g.node("Div", &[&b, &d], &[]);
        let scaled = g.node("Mul", &[&h, &ratio], &[]);
        let new = g.node("Where", &[&pos, &scaled, &h], &[]);
        // After the last sweep nothing reads the stopping test.
        let done = (stops && k < enc.iters).then(|| converged(g, &c, &h, &new, &tol));
        h = match &stopped {
            None => new,
            Some(s) => g.node("Where", &[s, &h, &new], &[]),
        };
        stopped = match (stopped, done) {
            (None, d) => d,
            (Some(s), Some(d)) => Some(g.node("Or", &[&s, &d], &[])),
            (s, None) => s,
        };
    }
    h
}

/// `y_n = Σ_j x_nj M_j` (`x` `[batch, m]`, `M` `[m, r]`) summed over `j` in order:
/// the products `[batch, m, r]`, their CumSum over `j`, entry `last` (= m − 1).
fn weighted_rows(g: &mut Graph, c: &Consts, x: &str, m: &str, last: &str) -> String {
    let col = g.node("Unsqueeze", &[x, &c.unsqueeze2], &[]);
    let products = g.node("Mul", &[&col, m], &[]);
    let running = g.node("CumSum", &[&products, &c.axis1], &[]);
    g.node("Gather", &[&running, last], &[("axis", Attr::Int(1))])
}

/// `Σ_a x_na` `[batch, 1]` of `x` `[batch, rank]`, over `a` in order.
fn row_sum(g: &mut Graph, c: &Consts, x: &str) -> String {
    let running = g.node("CumSum", &[x, &c.axis1], &[]);
    let [start, end, axes] = &c.last_slice;
    g.node("Slice", &[&running, start, end, axes], &[])
}

/// Per row, `Σ_a |new_a − h_a| ≤ tol · Σ_a new_a` `[batch, 1]` (roam's test; an
/// entry that was not updated adds |h − h| = 0).
fn converged(g: &mut Graph, c: &Consts, h: &str, new: &str, tol: &str) -> String {
    let diff = g.node("Sub", &[new, h], &[]);
    let abs = g.node("Abs", &[&diff], &[]);
    let change = row_sum(g, c, &abs);
    let size = row_sum(g, c, new);
    let bound = g.node("Mul", &[tol, &size], &[]);
    g.node("LessOrEqual", &[&change, &bound], &[])
}

#[cfg(test)]
mod tests {
    use crate::policy::{Activation, Dense, Head, PolicySpec, ScanInput, ScanReduction, model_bytes};
    use crate::proto::{ModelProto, TensorProto};
    use prost::Message;

    fn encoder(iters: usize, tol: f64) -> super::NmfEncoder {
        // 4 beams, rank 2; G = WᵀW.
        let basis = vec![1.0, 0.0, 0.5, 0.5, 0.0, 1.0, 0.25, 0.0];
        let gram = vec![1.3125, 0.25, 0.25, 1.25];
        super::NmfEncoder { rank: 2, basis, gram, iters, tol }
    }

    fn spec(enc: super::NmfEncoder) -> PolicySpec {
        PolicySpec {
            layers: vec![Dense {
                in_dim: 2 + 3,
                out_dim: 1,
                weight: vec![0.1; 5],
                bias: vec![0.0],
                activation: Activation::Tanh,
            }],
            scan: Some(ScanInput {
                beams: 4,
                min_range: 0.1,
                max_range: 3.5,
                reduction: ScanReduction::Nmf(enc),
            }),
            state_dim: 3,
            head: Head::Continuous,
            action_low: vec![-1.0],
            action_high: vec![1.0],
            doc: "nmf".into(),
            metadata: vec![],
        }
    }

    fn graph(enc: super::NmfEncoder) -> crate::proto::GraphProto {
        ModelProto::decode(model_bytes(&spec(enc)).unwrap().as_slice()).unwrap().graph.unwrap()
    }

    fn count(g: &crate::proto::GraphProto, op: &str) -> usize {
        g.node.iter().filter(|n| n.op_type() == op).count()
    }

    fn floats(t: &TensorProto) -> Vec<f32> {
        t.raw_data().chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect()
    }

    #[test]
    fn every_sweep_is_unrolled_with_a_per_row_stop() {
        let g = graph(encoder(5, 1e-3));
        let ops: Vec<&str> = g.node.iter().map(|n| n.op_type()).collect();
        assert_eq!(&ops[..6], ["Clip", "Mul", "Relu", "Unsqueeze", "Mul", "CumSum"]);
        // b, Σb, and per sweep d (5) plus change and size (the 4 sweeps that test).
        assert_eq!(count(&g, "CumSum"), 2 + 5 + 2 * 4);
        assert_eq!(count(&g, "Greater"), 5);
        assert_eq!(count(&g, "LessOrEqual"), 4);
        // Sweep 1 takes every row's update; sweeps 2..5 keep the rows that stopped.
        assert_eq!(count(&g, "Where"), 5 + 4);
        assert_eq!(count(&g, "Or"), 3);
        // No sum whose order onnxruntime chooses.
        assert_eq!(count(&g, "MatMul") + count(&g, "ReduceSum"), 0);
        let init = |stem: &str| g.initializer.iter().find(|t| t.name().starts_with(stem)).unwrap();
        assert_eq!(init("nmf_basis").dims, [4, 2]);
        assert_eq!(floats(init("nmf_basis")), encoder(5, 1e-3).basis);
        assert_eq!(floats(init("nmf_gram")), encoder(5, 1e-3).gram);
        // Σ_ac G_ac in index order, in f32.
        assert_eq!(floats(init("gram_sum")), [((1.3125f32 + 0.25) + 0.25) + 1.25]);
        assert_eq!(floats(init("nmf_tol")), [1e-3f32]);
        let concat = g.node.iter().find(|n| n.op_type() == "Concat").unwrap();
        assert_eq!(concat.input[1], "state");
    }

    #[test]
    fn without_a_tolerance_every_row_runs_every_sweep_and_bad_encoders_are_named() {
        let g = graph(encoder(3, 0.0));
        assert_eq!((count(&g, "LessOrEqual"), count(&g, "Where"), count(&g, "Or")), (0, 3, 0));
        assert_eq!(count(&g, "CumSum"), 2 + 3);
        // No sweep: the start α.
        let g = graph(encoder(0, 1e-3));
        assert_eq!((count(&g, "CumSum"), count(&g, "Expand"), count(&g, "Where")), (2, 1, 0));
        let err = |enc| model_bytes(&spec(enc)).unwrap_err().to_string();
        let mut e = encoder(3, 1e-3);
        e.basis[5] = -1.0;
        assert!(err(e).contains("W[2][1] = -1"), "negative entry");
        let mut e = encoder(3, 1e-3);
        e.gram.pop();
        assert!(err(e).contains("Gram matrix of 3 values"));
        let mut e = encoder(3, 1e-3);
        e.rank = 3;
        assert!(err(e).contains("NMF basis of 8"));
        assert!(err(encoder(super::MAX_ITERS + 1, 1e-3)).contains("at most 10000"));
        assert!(err(encoder(3, f64::NAN)).contains("tol NaN"));
    }
}
