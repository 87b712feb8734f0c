//! Checkpoints as safetensors files with PyTorch `state_dict` names.
//!
//! A network saved under prefix `actor` appears as `actor.0.weight [h1, in]`,
//! `actor.0.bias [h1]`, `actor.2.weight`, … — the indices of the equivalent
//! `torch.nn.Sequential(Linear, ReLU, Linear, ReLU, Linear, Tanh)`, so
//! `load_state_dict` on such a module works after stripping the prefix (see
//! `docs/checkpoints.md`). Optimiser state is stored beside it
//! (`actor_optim.exp_avg`, `actor_optim.exp_avg_sq`, flat, in the parameter
//! order of the network) and counters go into the header's string metadata, so a run
//! resumes bit-for-bit.
//!
//! The only file I/O of the crate: [`save`] (a plain write, for files outside a run
//! directory) and [`Checkpoint::load`]. A run's checkpoints and replay snapshots are
//! written by `roam_run`'s one atomic writer from the bytes of [`to_safetensors`];
//! this crate knows nothing of run directories.

use crate::nn::{Adam, Mlp, NnError};
use safetensors::tensor::{Dtype, TensorView};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: not a valid safetensors file: {msg}")]
    Format { path: PathBuf, msg: String },
    #[error("{path}: tensor `{name}` is missing")]
    Missing { path: PathBuf, name: String },
    #[error("{path}: tensor `{name}` has dtype {dtype}, expected F32")]
    Dtype { path: PathBuf, name: String, dtype: String },
    #[error("{path}: tensor `{name}` has shape {got:?}, expected {expected:?}")]
    Shape { path: PathBuf, name: String, expected: Vec<usize>, got: Vec<usize> },
    #[error("{path}: metadata key `{key}` is missing or not {what}")]
    Meta { path: PathBuf, key: String, what: &'static str },
    #[error(
        "{path}: network `{network}` was saved with layer norm {saved}, this agent has {wanted} \
         (set critic_layer_norm = {saved} in the agent's [algo.td3] or [algo.ddpg] to load it)"
    )]
    LayerNorm { path: PathBuf, network: String, saved: bool, wanted: bool },
    #[error("{path}: {source}")]
    Nn { path: PathBuf, source: NnError },
}

/// One tensor to save.
#[derive(Debug, Clone)]
pub struct TensorRef<'a> {
    pub name: String,
    pub shape: Vec<usize>,
    pub data: &'a [f32],
}

/// The network's tensors under `prefix` (`prefix.0.weight`, …).
pub fn mlp_tensors<'a>(prefix: &str, net: &'a Mlp) -> Vec<TensorRef<'a>> {
    net.tensor_layout()
        .into_iter()
        .map(|(n, shape, r)| TensorRef { name: format!("{prefix}.{n}"), shape, data: &net.params()[r] })
        .collect()
}

/// Adam's moments under `prefix` (`prefix.exp_avg`, `prefix.exp_avg_sq`), and its
/// step count as metadata `prefix.step`.
pub fn adam_tensors<'a>(
    prefix: &str,
    opt: &'a Adam,
    meta: &mut BTreeMap<String, String>,
) -> Vec<TensorRef<'a>> {
    meta.insert(format!("{prefix}.step"), opt.step.to_string());
    vec![
        TensorRef { name: format!("{prefix}.exp_avg"), shape: vec![opt.m.len()], data: &opt.m },
        TensorRef { name: format!("{prefix}.exp_avg_sq"), shape: vec![opt.v.len()], data: &opt.v },
    ]
}

fn to_bytes(x: &[f32]) -> Vec<u8> {
    x.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// Serialises tensors and metadata to safetensors bytes.
pub fn to_safetensors(tensors: &[TensorRef<'_>], meta: &BTreeMap<String, String>) -> Result<Vec<u8>, String> {
    let bytes: Vec<Vec<u8>> = tensors.iter().map(|t| to_bytes(t.data)).collect();
    let views = tensors
        .iter()
        .zip(&bytes)
        .map(|(t, b)| TensorView::new(Dtype::F32, t.shape.clone(), b).map(|v| (t.name.clone(), v)))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| e.to_string())?;
    let meta: HashMap<String, String> = meta.clone().into_iter().collect();
    safetensors::serialize(views, Some(meta)).map_err(|e| e.to_string())
}

/// Saves tensors and metadata to `path` with a plain write (not atomic: a run's
/// files go through `roam_run`, which writes them atomically).
pub fn save(
    path: &Path,
    tensors: &[TensorRef<'_>],
    meta: &BTreeMap<String, String>,
) -> Result<(), CheckpointError> {
    let bytes = to_safetensors(tensors, meta)
        .map_err(|msg| CheckpointError::Format { path: path.to_path_buf(), msg })?;
    std::fs::write(path, &bytes).map_err(|source| CheckpointError::Io { path: path.to_path_buf(), source })
}

/// A loaded checkpoint: every tensor as `f32`, and the metadata.
#[derive(Debug, Clone)]
pub struct Checkpoint {
    pub path: PathBuf,
    pub tensors: HashMap<String, (Vec<usize>, Vec<f32>)>,
    pub meta: HashMap<String, String>,
}

impl Checkpoint {
    pub fn load(path: &Path) -> Result<Self, CheckpointError> {
        let bytes =
            std::fs::read(path).map_err(|source| CheckpointError::Io { path: path.to_path_buf(), source })?;
        Self::from_bytes(&bytes, path)
    }

    /// Parses safetensors bytes (`path` only names the source in errors).
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Self, CheckpointError> {
        let path = path.to_path_buf();
        let st = safetensors::SafeTensors::deserialize(bytes)
            .map_err(|e| CheckpointError::Format { path: path.clone(), msg: e.to_string() })?;
        let (_, header) = safetensors::SafeTensors::read_metadata(bytes)
            .map_err(|e| CheckpointError::Format { path: path.clone(), msg: e.to_string() })?;
        let meta = header.metadata().clone().unwrap_or_default();
        let mut tensors = HashMap::new();
        for (name, view) in st.tensors() {
            if view.dtype() != Dtype::F32 {
                return Err(CheckpointError::Dtype { path, name, dtype: format!("{:?}", view.dtype()) });
            }
            let data =
                view.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
            tensors.insert(name, (view.shape().to_vec(), data));
        }
        Ok(Self { path, tensors, meta })
    }

    /// The tensor `name`, which must have `shape`.
    pub fn tensor(&self, name: &str, shape: &[usize]) -> Result<&[f32], CheckpointError> {
        let (s, d) = self
            .tensors
            .get(name)
            .ok_or_else(|| CheckpointError::Missing { path: self.path.clone(), name: name.to_string() })?;
        if s != shape {
            return Err(CheckpointError::Shape {
                path: self.path.clone(),
                name: name.to_string(),
                expected: shape.to_vec(),
                got: s.clone(),
            });
        }
        Ok(d)
    }

    pub fn meta_u64(&self, key: &str) -> Result<u64, CheckpointError> {
        self.meta.get(key).and_then(|v| v.parse().ok()).ok_or_else(|| CheckpointError::Meta {
            path: self.path.clone(),
            key: key.to_string(),
            what: "an unsigned integer",
        })
    }

    pub fn meta_str(&self, key: &str) -> Result<&str, CheckpointError> {
        self.meta.get(key).map(|s| s.as_str()).ok_or_else(|| CheckpointError::Meta {
            path: self.path.clone(),
            key: key.to_string(),
            what: "present",
        })
    }

    /// Loads network parameters saved under `prefix` into `net` (shapes checked; on
    /// error `net` is unchanged).
    pub fn load_mlp(&self, prefix: &str, net: &mut Mlp) -> Result<(), CheckpointError> {
        let mut flat = vec![0.0; net.params_len()];
        for (n, shape, r) in net.tensor_layout() {
            flat[r].copy_from_slice(self.tensor(&format!("{prefix}.{n}"), &shape)?);
        }
        net.load_params(&flat).map_err(|source| CheckpointError::Nn { path: self.path.clone(), source })
    }

    /// Loads Adam state saved under `prefix`.
    pub fn load_adam(&self, prefix: &str, opt: &mut Adam) -> Result<(), CheckpointError> {
        let n = opt.m.len();
        let m = self.tensor(&format!("{prefix}.exp_avg"), &[n])?.to_vec();
        let v = self.tensor(&format!("{prefix}.exp_avg_sq"), &[n])?.to_vec();
        opt.step = self.meta_u64(&format!("{prefix}.step"))?;
        opt.m = m;
        opt.v = v;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{Activation, AdamConfig};
    use rand::SeedableRng;

    #[test]
    fn roundtrip_with_pytorch_names_and_clear_errors() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let net = Mlp::new(&[4, 8, 8, 2], Activation::Relu, Activation::Tanh, &mut rng);
        let mut opt = Adam::new(net.params_len(), AdamConfig::default());
        opt.step = 17;
        opt.m[3] = 0.5;
        let mut meta = BTreeMap::new();
        meta.insert("updates".to_string(), "42".to_string());
        let mut ts = mlp_tensors("actor", &net);
        ts.extend(adam_tensors("actor_optim", &opt, &mut meta));
        let names: Vec<&str> = ts.iter().map(|t| t.name.as_str()).collect();
        assert_eq!(
            &names[..6],
            [
                "actor.0.weight",
                "actor.0.bias",
                "actor.2.weight",
                "actor.2.bias",
                "actor.4.weight",
                "actor.4.bias"
            ]
        );
        assert_eq!(ts[0].shape, vec![8, 4]);
        let tmp = roam_tests::tempdir("ckpt");
        let dir = tmp.path();
        let path = dir.join("a.safetensors");
        save(&path, &ts, &meta).unwrap();
        let ck = Checkpoint::load(&path).unwrap();
        let mut net2 = Mlp::new(&[4, 8, 8, 2], Activation::Relu, Activation::Tanh, &mut rng);
        ck.load_mlp("actor", &mut net2).unwrap();
        assert_eq!(net.params(), net2.params());
        let mut opt2 = Adam::new(net.params_len(), AdamConfig::default());
        ck.load_adam("actor_optim", &mut opt2).unwrap();
        assert_eq!((opt2.step, opt2.m[3]), (17, 0.5));
        assert_eq!(ck.meta_u64("updates").unwrap(), 42);
        let mut wrong = Mlp::new(&[4, 9, 8, 2], Activation::Relu, Activation::Tanh, &mut rng);
        let e = ck.load_mlp("actor", &mut wrong).unwrap_err().to_string();
        assert!(e.contains("actor.0.weight") && e.contains("[9, 4]"), "{e}");
        assert!(ck.load_mlp("critic", &mut net2).unwrap_err().to_string().contains("critic.0.weight"));
        std::fs::write(dir.join("bad"), b"not a checkpoint").unwrap();
        assert!(matches!(Checkpoint::load(&dir.join("bad")), Err(CheckpointError::Format { .. })));
        assert!(matches!(Checkpoint::load(&dir.join("missing")), Err(CheckpointError::Io { .. })));
        // Only the two files written.
        let left: Vec<_> = std::fs::read_dir(dir).unwrap().filter_map(|e| e.ok()).collect();
        assert_eq!(left.len(), 2);
    }
}
