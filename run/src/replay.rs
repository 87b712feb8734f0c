//! `checkpoints/replay.safetensors`: the replay snapshot beside the checkpoints,
//! tagged with the version of the checkpoint it goes with ([`ReplayMeta`]), and the
//! rule for which snapshot a resumed checkpoint may use ([`ReplayMatch`]).

use crate::atomic::atomic_write;
use crate::error::{RunDirError, io_err};
use crate::layout::RunDir;
use crate::meta::ReplayMeta;
use roam_rl::checkpoint::{Checkpoint, CheckpointError};
use roam_rl::replay::Replay;
use std::path::{Path, PathBuf};

/// The snapshot's file name in `checkpoints/`.
const REPLAY_FILE: &str = "replay.safetensors";

/// The replay as safetensors bytes, tagged with checkpoint `version` (serialised
/// here, written by [`RunDir::write_replay`], possibly on another thread).
pub fn replay_snapshot_bytes(replay: &Replay, version: u64, path: &Path) -> Result<Vec<u8>, RunDirError> {
    let (tensors, mut meta) = replay.state();
    ReplayMeta::new(version).insert_into(&mut meta);
    let bytes = roam_rl::checkpoint::to_safetensors(&tensors, &meta)
        .map_err(|msg| CheckpointError::Format { path: path.to_path_buf(), msg })?;
    Ok(bytes)
}

/// Which replay snapshot goes with a checkpoint being resumed.
#[derive(Debug)]
pub enum ReplayMatch {
    /// No snapshot.
    Missing { path: PathBuf },
    /// The snapshot of a later checkpoint (resuming an older one): not usable.
    Newer { path: PathBuf, saved: u64 },
    /// The snapshot of this checkpoint (`saved` = its version) or of an earlier one
    /// (a periodic save: the transitions since are missing).
    Usable { snapshot: Box<Checkpoint>, saved: u64 },
}

impl RunDir {
    pub fn replay_path(&self) -> PathBuf {
        self.checkpoints_dir().join(REPLAY_FILE)
    }

    /// Writes snapshot bytes (atomically, replacing the previous snapshot).
    pub fn write_replay(&self, bytes: &[u8]) -> Result<PathBuf, RunDirError> {
        let path = self.replay_path();
        atomic_write(&path, bytes).map_err(io_err(&path))?;
        Ok(path)
    }

    /// The snapshot for resuming the checkpoint of `version`; a corrupt snapshot or
    /// one of an unknown format is an error that names it.
    pub fn replay_for(&self, version: u64) -> Result<ReplayMatch, RunDirError> {
        let path = self.replay_path();
        if !path.is_file() {
            return Ok(ReplayMatch::Missing { path });
        }
        let snapshot = Checkpoint::load(&path)?;
        let saved = ReplayMeta::from_snapshot(&snapshot)?.checkpoint_version;
        if saved > version {
            return Ok(ReplayMatch::Newer { path, saved });
        }
        Ok(ReplayMatch::Usable { snapshot: Box::new(snapshot), saved })
    }
}
