//! `checkpoints/`: the versioned checkpoint files, the `latest` pointer, pruning
//! and the resume point (the newest checkpoint with its metadata). Every file is
//! written by the atomic writer; a temp file a crash left behind is never read
//! and is removed by [`RunDir::remove_temp_files`] when the learner starts.
//!
//! Only finite states are written ([`RunDir::write_checkpoint`] refuses any other),
//! so `latest` always names a finite checkpoint and pruning, which never removes the
//! one `latest` names, keeps the last good one. A run directory written before that
//! rule may hold non-finite files: [`RunDir::resume_checkpoint`] skips them in
//! favour of the newest finite one.

use crate::atomic::{atomic_write, is_temp_file};
use crate::error::{RunDirError, io_err};
use crate::layout::RunDir;
use crate::meta::CheckpointMeta;
use roam_rl::agent::Agent;
use roam_rl::checkpoint::{Checkpoint, CheckpointError};
use std::path::PathBuf;

impl RunDir {
    /// Where the checkpoint of `version` goes.
    pub fn checkpoint_path(&self, version: u64) -> PathBuf {
        self.checkpoints_dir().join(format!("{version}.safetensors"))
    }

    /// Writes `agent`'s state with `meta` as `checkpoints/<version>.safetensors`
    /// (atomically), then points `latest` at it; returns the file. A state with a
    /// non-finite value is refused ([`RunDirError::NonFinite`]) and nothing changes.
    pub fn write_checkpoint(
        &self,
        version: u64,
        agent: &dyn Agent,
        meta: &CheckpointMeta,
    ) -> Result<PathBuf, RunDirError> {
        let path = self.checkpoint_path(version);
        let (mut tensors, mut keys) = agent.state();
        if let Some(b) = &self.nmf_basis {
            tensors.push(b.tensor());
        }
        if let Some(t) = tensors.iter().find(|t| !t.data.iter().fold(true, |ok, x| ok & x.is_finite())) {
            return Err(RunDirError::NonFinite { path, tensor: t.name.clone() });
        }
        // `Agent::load` checks this key; the schema repeats it as `algorithm`.
        keys.insert("algo".into(), agent.name().into());
        meta.insert_into(&mut keys);
        let bytes = roam_rl::checkpoint::to_safetensors(&tensors, &keys)
            .map_err(|msg| CheckpointError::Format { path: path.clone(), msg })?;
        atomic_write(&path, &bytes).map_err(io_err(&path))?;
        self.set_latest(version)?;
        Ok(path)
    }

    /// Loads the checkpoint at `path` into `agent` after checking its format and
    /// that it was written for this algorithm and network; returns its metadata.
    pub fn load_checkpoint(
        &self,
        path: &std::path::Path,
        agent: &mut dyn Agent,
    ) -> Result<CheckpointMeta, RunDirError> {
        let ck = Checkpoint::load(path)?;
        let meta = CheckpointMeta::from_checkpoint(&ck, &*agent)?;
        meta.check_matches(&*agent, path)?;
        agent.load_state(&ck)?;
        Ok(meta)
    }

    /// Points `checkpoints/latest` at `version`'s file (atomically).
    pub fn set_latest(&self, version: u64) -> Result<(), RunDirError> {
        let path = self.checkpoints_dir().join("latest");
        atomic_write(&path, format!("{version}.safetensors\n").as_bytes()).map_err(io_err(&path))
    }

    /// The version and file `checkpoints/latest` points at; `None` before the first
    /// checkpoint. A pointer to a missing or oddly named file is an error.
    pub fn latest_checkpoint(&self) -> Result<Option<(u64, PathBuf)>, RunDirError> {
        let path = self.checkpoints_dir().join("latest");
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(io_err(&path)(e)),
        };
        let file = text.trim();
        let bad = |message: String| RunDirError::BadLatest { path: path.clone(), message };
        let version = file
            .strip_suffix(".safetensors")
            .and_then(|v| v.parse::<u64>().ok())
            .ok_or_else(|| bad(format!("names {file:?}, expected <version>.safetensors")))?;
        let target = self.checkpoint_path(version);
        if !target.is_file() {
            return Err(bad(format!("names {file:?}, which does not exist")));
        }
        Ok(Some((version, target)))
    }

    /// The checkpoint a resume continues from: the one `latest` names when all its
    /// tensors are finite, else (a run directory from before non-finite states were
    /// refused) the newest older finite one, with a warning for each one skipped;
    /// `None` before the first checkpoint or when none is finite.
    pub fn resume_checkpoint(&self) -> Result<Option<(u64, PathBuf)>, RunDirError> {
        self.resume_checkpoint_where(|_| true)
    }

    /// As [`RunDir::resume_checkpoint`], among the versions `accept` takes.
    pub fn resume_checkpoint_where(
        &self,
        accept: impl Fn(u64) -> bool,
    ) -> Result<Option<(u64, PathBuf)>, RunDirError> {
        let Some((latest, _)) = self.latest_checkpoint()? else { return Ok(None) };
        let mut versions: Vec<u64> =
            self.checkpoint_versions()?.into_iter().filter(|v| *v <= latest && accept(*v)).collect();
        versions.sort_unstable_by(|a, b| b.cmp(a));
        for v in versions {
            let path = self.checkpoint_path(v);
            match Checkpoint::load(&path) {
                Ok(ck) => match ck.tensors.iter().find(|(_, t)| !t.1.iter().all(|x| x.is_finite())) {
                    None => return Ok(Some((v, path))),
                    Some((name, _)) => {
                        tracing::warn!(path = %path.display(), tensor = %name, "checkpoint not finite: skipped")
                    }
                },
                Err(e) => tracing::warn!(path = %path.display(), "checkpoint unreadable, skipped: {e}"),
            }
        }
        Ok(None)
    }

    /// The versions of every `<version>.safetensors` in `checkpoints/`.
    fn checkpoint_versions(&self) -> Result<Vec<u64>, RunDirError> {
        let dir = self.checkpoints_dir();
        Ok(std::fs::read_dir(&dir)
            .map_err(io_err(&dir))?
            .filter_map(|e| e.ok())
            .filter_map(|e| e.file_name().to_str()?.strip_suffix(".safetensors")?.parse().ok())
            .collect())
    }

    /// Deletes all but the newest `keep` checkpoints (never the one `latest` names);
    /// returns how many were deleted.
    pub fn prune_checkpoints(&self, keep: usize) -> Result<usize, RunDirError> {
        let latest = self.latest_checkpoint()?.map(|(v, _)| v);
        let mut versions = self.checkpoint_versions()?;
        versions.sort_unstable_by(|a, b| b.cmp(a));
        let mut deleted = 0;
        for v in versions.into_iter().skip(keep).filter(|v| Some(*v) != latest) {
            let p = self.checkpoint_path(v);
            match std::fs::remove_file(&p) {
                Ok(()) => deleted += 1,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => return Err(io_err(&p)(e)),
            }
        }
        Ok(deleted)
    }

    /// Removes the temp files of interrupted atomic writes from `checkpoints/`
    /// (call it only while no writer of this run is running); returns how many.
    pub fn remove_temp_files(&self) -> Result<usize, RunDirError> {
        let dir = self.checkpoints_dir();
        let mut removed = 0;
        for entry in std::fs::read_dir(&dir).map_err(io_err(&dir))?.filter_map(|e| e.ok()) {
            if entry.file_name().to_str().is_some_and(is_temp_file) {
                let p = entry.path();
                std::fs::remove_file(&p).map_err(io_err(&p))?;
                tracing::info!(path = %p.display(), "removed the temp file of an interrupted write");
                removed += 1;
            }
        }
        Ok(removed)
    }
}
