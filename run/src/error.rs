//! The one error type of the run directory: each variant names the file and what is
//! wrong with it.

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum RunDirError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("run directory {path} already exists (pick another --run-dir or name, or resume it)")]
    Exists { path: PathBuf },
    #[error("{path} is not a run directory (no checkpoints/ folder)")]
    NotARunDir { path: PathBuf },
    #[error("{what} {name:?} is not allowed: use letters, digits, '-', '_' and '.', not starting with '.'")]
    BadName { what: &'static str, name: String },
    #[error(
        "{path}: header is {found:?}, expected {expected:?} (a different run layout; use a new run directory)"
    )]
    HeaderMismatch { path: PathBuf, found: String, expected: String },
    #[error("{path}: {message}")]
    Csv { path: PathBuf, message: String },
    /// A TensorBoard event file that is not one (a checksum or record is wrong).
    #[error("{path}: TensorBoard event file: {message}")]
    Events { path: PathBuf, message: String },
    #[error("{path}: {message}")]
    BadLatest { path: PathBuf, message: String },
    /// A checkpoint, replay snapshot or config snapshot of a format this roam does
    /// not read.
    #[error("{path}: {what} format version {found}, this roam ({roam}) reads version {supported}{migrates}")]
    Format {
        path: PathBuf,
        what: &'static str,
        found: String,
        supported: u32,
        roam: &'static str,
        /// ", and migrates version 0" where it does.
        migrates: &'static str,
    },
    #[error("{path}: metadata {key}: {message}")]
    Meta { path: PathBuf, key: String, message: String },
    #[error("{path}: checkpoint written for {found}, but this run builds {expected}")]
    Mismatch { path: PathBuf, found: String, expected: String },
    #[error(
        "run directory {} is locked by process {holder} ({path}): another run is using it; stop that run \
         first (a lock whose process has exited does not block)",
        path.parent().map_or(path.display(), |p| p.display())
    )]
    Locked { path: PathBuf, holder: String },
    /// A state with a NaN or infinite value is never written as a checkpoint, so
    /// `latest` only ever names a finite one.
    #[error("{path}: not written: tensor `{tensor}` is not finite (a diverged state is never checkpointed)")]
    NonFinite { path: PathBuf, tensor: String },
    /// A missing, unreadable or mismatched NMF basis (`nmf_basis.safetensors`, a checkpoint's).
    #[error("{path}: {message}")]
    NmfBasis { path: PathBuf, message: String },
    #[error(transparent)]
    Checkpoint(#[from] roam_rl::checkpoint::CheckpointError),
}

pub(crate) fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> RunDirError + '_ {
    move |source| RunDirError::Io { path: path.to_owned(), source }
}
