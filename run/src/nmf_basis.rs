//! `nmf_basis.safetensors`: the NMF basis of a run with `env.reduction = "nmf"`
//! (tensor `reduction.nmf.basis`, `[beams, rank]`, `roam_rl::nmf::basis`), written
//! once when the run starts, before any checkpoint, and carried by every checkpoint
//! too (`RunDir::write_checkpoint`, once [`RunDir::attach_nmf_basis`] is called).
//! A resumed run uses the saved basis; a run that has checkpoints but no basis
//! file, or a file of the wrong shape or with a bad entry, is an error naming the
//! file.

use crate::atomic::atomic_write;
use crate::error::{RunDirError, io_err};
use crate::layout::RunDir;
use roam_rl::checkpoint::Checkpoint;
use roam_rl::nmf::NmfBasis;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

/// The basis file's name in the run directory.
pub const NMF_BASIS_FILE: &str = "nmf_basis.safetensors";

impl RunDir {
    pub fn nmf_basis_path(&self) -> PathBuf {
        self.path().join(NMF_BASIS_FILE)
    }

    /// Every checkpoint written from now on carries `basis`.
    pub fn attach_nmf_basis(&mut self, basis: Arc<NmfBasis>) {
        self.nmf_basis = Some(basis);
    }

    pub fn attached_nmf_basis(&self) -> Option<&Arc<NmfBasis>> {
        self.nmf_basis.as_ref()
    }

    /// Writes `basis` as `nmf_basis.safetensors` (atomically).
    pub fn write_nmf_basis(&self, basis: &NmfBasis) -> Result<PathBuf, RunDirError> {
        let path = self.nmf_basis_path();
        let bytes = roam_rl::checkpoint::to_safetensors(&[basis.tensor()], &BTreeMap::new())
            .map_err(|message| RunDirError::NmfBasis { path: path.clone(), message })?;
        atomic_write(&path, &bytes).map_err(io_err(&path))?;
        Ok(path)
    }

    /// The saved basis, `None` when the file does not exist.
    pub fn read_nmf_basis(&self) -> Result<Option<NmfBasis>, RunDirError> {
        let path = self.nmf_basis_path();
        if !path.exists() {
            return Ok(None);
        }
        let bad = |message: String| RunDirError::NmfBasis { path: path.clone(), message };
        let ck = Checkpoint::load(&path).map_err(|e| bad(e.to_string()))?;
        match NmfBasis::from_checkpoint(&ck) {
            Ok(Some(b)) => Ok(Some(b)),
            Ok(None) => Err(bad(format!("no tensor `{}`", roam_rl::nmf::BASIS_TENSOR))),
            Err(e) => {
                Err(RunDirError::NmfBasis { path: path.clone(), message: strip(&e.to_string(), &path) })
            }
        }
    }

    /// The basis this run uses, attached for its checkpoints: the saved one when the
    /// file exists (checked against `fitted`'s beams × rank, the configuration's),
    /// else `fitted`, saved now. A run with a checkpoint but no basis file is refused.
    pub fn settle_nmf_basis(&mut self, fitted: NmfBasis) -> Result<Arc<NmfBasis>, RunDirError> {
        let path = self.nmf_basis_path();
        let basis = match self.read_nmf_basis()? {
            Some(saved) => {
                saved.check_shape(fitted.beams(), fitted.rank()).map_err(|e| RunDirError::NmfBasis {
                    path: path.clone(),
                    message: format!("{e} (env.laser_beams / env.nav.beams, env.laser_bins)"),
                })?;
                saved
            }
            None if self.latest_checkpoint()?.is_some() => {
                return Err(RunDirError::NmfBasis {
                    path,
                    message: "missing: this run has checkpoints but no NMF basis (env.reduction = \"nmf\" \
                              needs the basis it was trained with; was it trained with min-pooling?)"
                        .into(),
                });
            }
            None => {
                self.write_nmf_basis(&fitted)?;
                fitted
            }
        };
        let basis = Arc::new(basis);
        self.attach_nmf_basis(basis.clone());
        Ok(basis)
    }
}

/// `e`'s message without a leading `<path>: ` (the variant names the file itself).
fn strip(msg: &str, path: &std::path::Path) -> String {
    msg.strip_prefix(&format!("{}: ", path.display())).unwrap_or(msg).to_string()
}
