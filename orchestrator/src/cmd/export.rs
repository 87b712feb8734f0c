//! `orchestrator export --onnx`: the checkpoint's policy as an ONNX model
//! (`roam_experiments::export`), written to the named file.

use crate::cli::ExportArgs;
use anyhow::{Context, Result};
use roam_experiments::export::onnx_spec;
use roam_experiments::policy::{CheckpointPolicy, resolve};

pub fn run(args: ExportArgs) -> Result<()> {
    let path = resolve(&args.checkpoint)?;
    let policy = CheckpointPolicy::load(&path)?;
    let spec = onnx_spec(&policy)?;
    let bytes = roam_onnx::model_bytes(&spec).with_context(|| format!("{}: ONNX graph", path.display()))?;
    std::fs::write(&args.onnx, &bytes).with_context(|| format!("--onnx {}", args.onnx.display()))?;
    let inputs = if spec.scan.is_some() { "scan, state" } else { "obs" };
    eprintln!(
        "wrote {} ({} bytes): {} {:?}, inputs {inputs}, output action",
        args.onnx.display(),
        bytes.len(),
        policy.meta.algorithm,
        policy.meta.network.layers
    );
    Ok(())
}
