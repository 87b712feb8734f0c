//! The ONNX graph of one roam policy, from its description ([`PolicySpec`]):
//!
//! ```text
//! scan [batch, beams] (m) ─ Clip(min_range, max_range) ─ Mul(1/max_range) ─ Gather+ReduceMin (sectors) ─┐
//!                                                                          or NMF features (crate::nmf) ─┤
//! state [batch, k] (ρ, θ, v, ω) ───────────────────────────────────────────────────────────── Concat ◄──┘
//!   └─ Gemm ─ act ─ … ─ Gemm ─ act ─┬─ (actor)  Clip(−1, 1) ──────────────────────────┐
//!                                   └─ (Q-net)  ArgMax ─ Gather(grid) ─ q_values out   │
//!                                        action = (a + 1) · 0.5 · (high − low) + low ◄─┘
//! ```
//!
//! Without a scan the model takes the whole observation as `obs`. Every step is
//! the operation roam's own forward does, in the same order, so the outputs agree
//! with `CheckpointPolicy::act` to float rounding. Min-pooling sectors of unequal
//! size are padded by repeating their last beam (the minimum does not change),
//! so pooling is one Gather and one ReduceMin; the NMF encoder is unrolled sweep
//! by sweep ([`crate::nmf`]).

use crate::graph::{Attr, Graph};
pub use crate::nmf::NmfEncoder;
use prost::Message;

/// A layer's activation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activation {
    Relu,
    Tanh,
    Identity,
}

/// One dense layer: `y = act(W x + b)`, `weight` row-major `[out, in]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Dense {
    pub in_dim: usize,
    pub out_dim: usize,
    pub weight: Vec<f32>,
    pub bias: Vec<f32>,
    pub activation: Activation,
}

/// The lidar part of the input: ranges in metres, normalised as the simulator
/// does, then reduced.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanInput {
    pub beams: usize,
    pub min_range: f32,
    pub max_range: f32,
    pub reduction: ScanReduction,
}

/// What the normalised scan becomes before the network.
#[derive(Debug, Clone, PartialEq)]
pub enum ScanReduction {
    /// The beams as they are.
    None,
    /// Sector `j` is the minimum of beams `bounds[j] .. bounds[j + 1]`.
    MinPool(Vec<usize>),
    /// The NMF features of the scan ([`NmfEncoder`]).
    Nmf(NmfEncoder),
}

/// How the network's output becomes the action.
#[derive(Debug, Clone, PartialEq)]
pub enum Head {
    /// The output is the normalised action (tanh, in `[-1, 1]`).
    Continuous,
    /// The output is one Q-value per grid action; `table` row `k` (`act_dim`
    /// wide) is grid action `k`, normalised.
    Grid { table: Vec<f32> },
}

/// Everything the graph is built from.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicySpec {
    pub layers: Vec<Dense>,
    pub scan: Option<ScanInput>,
    /// The observation entries after the scan (the whole observation without one).
    pub state_dim: usize,
    pub head: Head,
    pub action_low: Vec<f32>,
    pub action_high: Vec<f32>,
    pub doc: String,
    /// Key/value pairs stored in the model (roam's checkpoint metadata).
    pub metadata: Vec<(String, String)>,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SpecError {
    #[error("layer {layer}: {what}")]
    Layer { layer: usize, what: String },
    #[error("{0}")]
    Shape(String),
}

/// The serialised ONNX model of `spec`.
pub fn model_bytes(spec: &PolicySpec) -> Result<Vec<u8>, SpecError> {
    check(spec)?;
    let mut g = Graph::default();
    let x = input_features(&mut g, spec);
    let mut h = x;
    for l in &spec.layers {
        let w = g.float_init("weight", &[l.out_dim, l.in_dim], &l.weight);
        let b = g.float_init("bias", &[l.out_dim], &l.bias);
        h = g.node("Gemm", &[&h, &w, &b], &[("transB", Attr::Int(1))]);
        h = match l.activation {
            Activation::Relu => g.node("Relu", &[&h], &[]),
            Activation::Tanh => g.node("Tanh", &[&h], &[]),
            Activation::Identity => h,
        };
    }
    let act_dim = spec.action_low.len();
    let normalised = match &spec.head {
        Head::Continuous => h,
        Head::Grid { table } => {
            g.node_into("Identity", &[&h], &[], "q_values");
            g.output("q_values", table.len() / act_dim, "Q-value of every grid action");
            let k = g.node("ArgMax", &["q_values"], &[("axis", Attr::Int(1)), ("keepdims", Attr::Int(0))]);
            let t = g.float_init("grid", &[table.len() / act_dim, act_dim], table);
            g.node("Gather", &[&t, &k], &[("axis", Attr::Int(0))])
        }
    };
    scale_to_bounds(&mut g, spec, &normalised);
    g.output("action", act_dim, "the env's action, within its bounds");
    let model = g.into_model("roam_policy", &spec.doc, &spec.metadata);
    Ok(model.encode_to_vec())
}

/// The network's input: the pooled, normalised scan and the state, or `obs`.
fn input_features(g: &mut Graph, spec: &PolicySpec) -> String {
    let Some(scan) = &spec.scan else {
        g.input("obs", spec.state_dim, "the observation, as the env produces it");
        return "obs".into();
    };
    g.input("scan", scan.beams, "lidar ranges (m), beam 0 first");
    g.input("state", spec.state_dim, "the observation after the scan, e.g. rho, theta, v, omega");
    let (lo, hi) = (
        g.float_init("min_range", &[], &[scan.min_range]),
        g.float_init("max_range", &[], &[scan.max_range]),
    );
    let clipped = g.node("Clip", &["scan", &lo, &hi], &[]);
    // 1 / max_range in f64, as the simulator computes it, then rounded once.
    let inv = g.float_init("inv_max_range", &[], &[(1.0 / scan.max_range as f64) as f32]);
    let s = g.node("Mul", &[&clipped, &inv], &[]);
    let reduced = match &scan.reduction {
        ScanReduction::None => s,
        ScanReduction::MinPool(bounds) => min_pool(g, bounds, &s),
        ScanReduction::Nmf(enc) => crate::nmf::features(g, enc, scan.beams, &s),
    };
    g.node("Concat", &[&reduced, "state"], &[("axis", Attr::Int(1))])
}

/// Sector minima of the normalised scan `s`: sectors of unequal size are padded
/// by repeating their last beam (the minimum does not change), so pooling is one
/// Gather and one ReduceMin.
fn min_pool(g: &mut Graph, bounds: &[usize], s: &str) -> String {
    let widest = bounds.windows(2).map(|w| w[1] - w[0]).max().unwrap_or(1);
    let idx: Vec<i64> =
        bounds.windows(2).flat_map(|w| (0..widest).map(move |i| (w[0] + i).min(w[1] - 1) as i64)).collect();
    let idx = g.int_init("sectors", &[bounds.len() - 1, widest], &idx);
    let gathered = g.node("Gather", &[s, &idx], &[("axis", Attr::Int(1))]);
    g.node("ReduceMin", &[&gathered], &[("axes", Attr::Ints(vec![2])), ("keepdims", Attr::Int(0))])
}

/// `low + (clip(a, −1, 1) + 1) · 0.5 · (high − low)`, in `rl::agent::scale_action`'s order.
fn scale_to_bounds(g: &mut Graph, spec: &PolicySpec, a: &str) {
    let n = spec.action_low.len();
    let span: Vec<f32> = spec.action_high.iter().zip(&spec.action_low).map(|(h, l)| h - l).collect();
    let (m1, p1, half) = (
        g.float_init("minus_one", &[], &[-1.0]),
        g.float_init("one", &[], &[1.0]),
        g.float_init("half", &[], &[0.5]),
    );
    let clipped = g.node("Clip", &[a, &m1, &p1], &[]);
    let shifted = g.node("Add", &[&clipped, &p1], &[]);
    let halved = g.node("Mul", &[&shifted, &half], &[]);
    let span = g.float_init("span", &[n], &span);
    let scaled = g.node("Mul", &[&halved, &span], &[]);
    let low = g.float_init("low", &[n], &spec.action_low);
    g.node_into("Add", &[&low, &scaled], &[], "action");
}

fn check(spec: &PolicySpec) -> Result<(), SpecError> {
    let shape = |m: String| Err(SpecError::Shape(m));
    check_layers(&spec.layers)?;
    let features = match &spec.scan {
        Some(s) => scan_features(s)? + spec.state_dim,
        None => spec.state_dim,
    };
    if features != spec.layers[0].in_dim {
        return shape(format!(
            "the input has {features} features but the network takes {}",
            spec.layers[0].in_dim
        ));
    }
    let n = spec.action_low.len();
    let out = spec.layers[spec.layers.len() - 1].out_dim;
    let expected = match &spec.head {
        Head::Continuous => n,
        Head::Grid { table } if n > 0 && table.len() % n == 0 => table.len() / n,
        Head::Grid { table } => {
            return shape(format!("grid table of {} values for {n} action dimensions", table.len()));
        }
    };
    if n == 0 || spec.action_high.len() != n || out != expected {
        return shape(format!("network output {out}, {n} action dimensions, {expected} expected outputs"));
    }
    Ok(())
}

/// At least one layer; each layer's arrays match its sizes and its input the
/// previous layer's output.
fn check_layers(layers: &[Dense]) -> Result<(), SpecError> {
    if layers.is_empty() {
        return Err(SpecError::Shape("no layers".into()));
    }
    for (i, l) in layers.iter().enumerate() {
        if l.weight.len() != l.in_dim * l.out_dim || l.bias.len() != l.out_dim {
            let what = format!(
                "weight {} / bias {} values for {}→{}",
                l.weight.len(),
                l.bias.len(),
                l.in_dim,
                l.out_dim
            );
            return Err(SpecError::Layer { layer: i, what });
        }
        if i > 0 && layers[i - 1].out_dim != l.in_dim {
            return Err(SpecError::Layer {
                layer: i,
                what: format!("input {} after output {}", l.in_dim, layers[i - 1].out_dim),
            });
        }
    }
    Ok(())
}

/// Features the scan contributes (its sectors when pooled, its NMF features, else
/// its beams), after checking the reduction and the range.
fn scan_features(s: &ScanInput) -> Result<usize, SpecError> {
    let shape = |m: String| Err(SpecError::Shape(m));
    let pooled = match &s.reduction {
        ScanReduction::MinPool(b)
            if b.len() < 2
                || b[0] != 0
                || b[b.len() - 1] != s.beams
                || b.windows(2).any(|w| w[1] <= w[0]) =>
        {
            return shape(format!("pool bounds {b:?} do not split {} beams into sectors", s.beams));
        }
        ScanReduction::MinPool(b) => b.len() - 1,
        ScanReduction::Nmf(enc) => enc.check(s.beams).map_err(SpecError::Shape)?,
        ScanReduction::None => s.beams,
    };
    if !(s.max_range > 0.0 && s.min_range >= 0.0 && s.min_range < s.max_range) {
        return shape(format!("ranges {}..{} m", s.min_range, s.max_range));
    }
    Ok(pooled)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::proto::ModelProto;

    fn spec() -> PolicySpec {
        PolicySpec {
            layers: vec![
                Dense {
                    in_dim: 5,
                    out_dim: 3,
                    weight: vec![0.1; 15],
                    bias: vec![0.0; 3],
                    activation: Activation::Relu,
                },
                Dense {
                    in_dim: 3,
                    out_dim: 2,
                    weight: vec![0.2; 6],
                    bias: vec![0.1; 2],
                    activation: Activation::Tanh,
                },
            ],
            scan: Some(ScanInput {
                beams: 7,
                min_range: 0.1,
                max_range: 3.5,
                reduction: ScanReduction::MinPool(vec![0, 2, 4, 7]),
            }),
            state_dim: 2,
            head: Head::Continuous,
            action_low: vec![-1.0, -2.0],
            action_high: vec![1.0, 2.0],
            doc: "test".into(),
            metadata: vec![("k".into(), "v".into())],
        }
    }

    #[test]
    fn model_decodes_with_inputs_outputs_and_padded_sectors() {
        let bytes = model_bytes(&spec()).unwrap();
        let m = ModelProto::decode(bytes.as_slice()).unwrap();
        let g = m.graph.unwrap();
        let names =
            |v: &[crate::proto::ValueInfoProto]| v.iter().map(|i| i.name().to_owned()).collect::<Vec<_>>();
        assert_eq!(names(&g.input), ["scan", "state"]);
        assert_eq!(names(&g.output), ["action"]);
        let ops: Vec<&str> = g.node.iter().map(|n| n.op_type()).collect();
        assert_eq!(&ops[..5], ["Clip", "Mul", "Gather", "ReduceMin", "Concat"]);
        assert_eq!(ops.iter().filter(|o| **o == "Gemm").count(), 2);
        let sectors = g.initializer.iter().find(|t| t.name().starts_with("sectors")).unwrap();
        assert_eq!(sectors.dims, [3, 3]);
        assert_eq!(sectors.int64_data, [0, 1, 1, 2, 3, 3, 4, 5, 6]);
        assert_eq!(m.metadata_props[0].value(), "v");
        assert_eq!(m.opset_import[0].version(), crate::graph::OPSET);
    }

    #[test]
    fn grid_head_outputs_q_values_and_bad_shapes_are_named() {
        let mut s = spec();
        s.layers[1].out_dim = 4;
        s.layers[1].weight = vec![0.0; 12];
        s.layers[1].bias = vec![0.0; 4];
        s.head = Head::Grid { table: vec![-1.0, -1.0, 1.0, -1.0, -1.0, 1.0, 1.0, 1.0] };
        let m = ModelProto::decode(model_bytes(&s).unwrap().as_slice()).unwrap();
        let outs: Vec<String> = m.graph.unwrap().output.iter().map(|o| o.name().to_owned()).collect();
        assert_eq!(outs, ["q_values", "action"]);
        s.state_dim = 3;
        assert_eq!(
            model_bytes(&s).unwrap_err(),
            SpecError::Shape("the input has 6 features but the network takes 5".into())
        );
        let mut s = spec();
        s.scan.as_mut().unwrap().reduction = ScanReduction::MinPool(vec![0, 4, 4, 7]);
        assert!(model_bytes(&s).unwrap_err().to_string().contains("pool bounds [0, 4, 4, 7]"));
    }
}
