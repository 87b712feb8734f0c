//! A minimal builder of ONNX graphs on the prost messages of `onnx.proto`:
//! float and int64 initializers, nodes with int / ints / float attributes,
//! float tensor inputs and outputs with a symbolic batch dimension, and the model
//! around them (IR version and opset fixed by [`OPSET`]).

use crate::proto::{
    AttributeProto, GraphProto, ModelProto, NodeProto, OperatorSetIdProto, StringStringEntryProto,
    TensorProto, TensorShapeProto, TypeProto, ValueInfoProto, attribute_proto, tensor_proto,
    tensor_shape_proto, type_proto,
};

/// The default-domain opset the graph's operators are written for (ReduceMin
/// still takes `axes` as an attribute there), and its IR version.
pub const OPSET: i64 = 17;
pub const IR_VERSION: i64 = 8;

/// The name of the batch dimension of every input and output.
pub const BATCH: &str = "batch";

/// A graph under construction.
#[derive(Debug, Default)]
pub struct Graph {
    nodes: Vec<NodeProto>,
    initializers: Vec<TensorProto>,
    inputs: Vec<ValueInfoProto>,
    outputs: Vec<ValueInfoProto>,
    counter: usize,
}

/// A node attribute.
#[derive(Debug, Clone)]
pub enum Attr {
    Int(i64),
    Ints(Vec<i64>),
    Float(f32),
}

impl Graph {
    /// A fresh value name with `stem` in it.
    pub fn fresh(&mut self, stem: &str) -> String {
        self.counter += 1;
        format!("{stem}_{}", self.counter)
    }

    /// A float constant of `dims` (row-major `data`); returns its name.
    pub fn float_init(&mut self, stem: &str, dims: &[usize], data: &[f32]) -> String {
        debug_assert_eq!(dims.iter().product::<usize>(), data.len());
        let name = self.fresh(stem);
        let raw: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.initializers.push(TensorProto {
            name: Some(name.clone()),
            dims: dims.iter().map(|d| *d as i64).collect(),
            data_type: Some(tensor_proto::DataType::Float as i32),
            raw_data: Some(raw),
            ..Default::default()
        });
        name
    }

    /// An int64 constant of `dims`; returns its name.
    pub fn int_init(&mut self, stem: &str, dims: &[usize], data: &[i64]) -> String {
        debug_assert_eq!(dims.iter().product::<usize>(), data.len());
        let name = self.fresh(stem);
        self.initializers.push(TensorProto {
            name: Some(name.clone()),
            dims: dims.iter().map(|d| *d as i64).collect(),
            data_type: Some(tensor_proto::DataType::Int64 as i32),
            int64_data: data.to_vec(),
            ..Default::default()
        });
        name
    }

    /// Adds node `op` on `inputs`; returns the name of its one output.
    pub fn node(&mut self, op: &str, inputs: &[&str], attrs: &[(&str, Attr)]) -> String {
        let out = self.fresh(&op.to_lowercase());
        self.node_into(op, inputs, attrs, &out);
        out
    }

    /// Adds node `op` writing the value named `out` (a graph output).
    pub fn node_into(&mut self, op: &str, inputs: &[&str], attrs: &[(&str, Attr)], out: &str) {
        let attribute = attrs.iter().map(|(n, a)| attribute(n, a)).collect();
        self.nodes.push(NodeProto {
            name: Some(format!("{op}_{}", self.nodes.len())),
            op_type: Some(op.into()),
            input: inputs.iter().map(|s| s.to_string()).collect(),
            output: vec![out.into()],
            attribute,
            ..Default::default()
        });
    }

    /// A float input `[batch, width]`.
    pub fn input(&mut self, name: &str, width: usize, doc: &str) {
        self.inputs.push(value_info(name, width, doc));
    }

    /// A float output `[batch, width]`.
    pub fn output(&mut self, name: &str, width: usize, doc: &str) {
        self.outputs.push(value_info(name, width, doc));
    }

    /// The model: this graph, the opset, `doc` and `metadata` (key, value) pairs.
    pub fn into_model(self, name: &str, doc: &str, metadata: &[(String, String)]) -> ModelProto {
        ModelProto {
            ir_version: Some(IR_VERSION),
            opset_import: vec![OperatorSetIdProto { domain: Some(String::new()), version: Some(OPSET) }],
            producer_name: Some("roam".into()),
            producer_version: Some(env!("CARGO_PKG_VERSION").into()),
            doc_string: Some(doc.into()),
            metadata_props: metadata
                .iter()
                .map(|(k, v)| StringStringEntryProto { key: Some(k.clone()), value: Some(v.clone()) })
                .collect(),
            graph: Some(GraphProto {
                name: Some(name.into()),
                node: self.nodes,
                initializer: self.initializers,
                input: self.inputs,
                output: self.outputs,
                ..Default::default()
            }),
            ..Default::default()
        }
    }
}

fn attribute(name: &str, a: &Attr) -> AttributeProto {
    use attribute_proto::AttributeType;
    let mut p = AttributeProto { name: Some(name.into()), ..Default::default() };
    match a {
        Attr::Int(v) => (p.i, p.r#type) = (Some(*v), Some(AttributeType::Int as i32)),
        Attr::Ints(v) => (p.ints, p.r#type) = (v.clone(), Some(AttributeType::Ints as i32)),
        Attr::Float(v) => (p.f, p.r#type) = (Some(*v), Some(AttributeType::Float as i32)),
    }
    p
}

fn value_info(name: &str, width: usize, doc: &str) -> ValueInfoProto {
    use tensor_shape_proto::{Dimension, dimension::Value};
    let dim = |v: Value| Dimension { value: Some(v), ..Default::default() };
    let tensor = type_proto::Tensor {
        elem_type: Some(tensor_proto::DataType::Float as i32),
        shape: Some(TensorShapeProto {
            dim: vec![dim(Value::DimParam(BATCH.into())), dim(Value::DimValue(width as i64))],
        }),
    };
    ValueInfoProto {
        name: Some(name.into()),
        r#type: Some(TypeProto { value: Some(type_proto::Value::TensorType(tensor)), ..Default::default() }),
        doc_string: Some(doc.into()),
        ..Default::default()
    }
}
