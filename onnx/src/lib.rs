//! ONNX export of roam policies. [`proto`] is ONNX's own schema (`proto/onnx.proto`,
//! vendored with its license) compiled by prost; [`graph`] is a small builder of
//! ONNX graphs on it; [`policy`] turns a policy's description ([`PolicySpec`]: the
//! laser reduction, the MLP, the action mapping) into a model file; [`nmf`] is
//! the NMF encoder's nodes. Pure: no roam crate and no I/O;
//! `roam_experiments::export` fills the spec from a checkpoint and the command
//! writes the bytes.

pub mod graph;
pub mod nmf;
pub mod policy;

/// The messages of `onnx.proto` (package `onnx`).
#[allow(clippy::all, missing_docs)]
pub mod proto {
    include!(concat!(env!("OUT_DIR"), "/onnx.rs"));
}

pub use policy::{
    Activation, Dense, Head, NmfEncoder, PolicySpec, ScanInput, ScanReduction, SpecError, model_bytes,
};
