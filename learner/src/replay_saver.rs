//! The periodic replay saves of `learner.replay_save_every_ms`: at a checkpoint,
//! when a save is due and the previous one has finished, the replay is serialised
//! here (one copy) and written by a background thread through the run directory's
//! atomic writer, so the update loop does not wait for the disk. A failed
//! background write is a warning: the run goes on, and the final save tries again
//! (and fails the run if it fails too).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use roam_rl::replay::Replay;
use roam_run::{RunDir, RunDirError, replay_snapshot_bytes};

use crate::{LearnerConfig, LearnerError};

/// A background replay write: `(path, transitions, version)` when it is done.
type ReplayWriter = std::thread::JoinHandle<Result<(PathBuf, usize, u64), RunDirError>>;

pub(crate) struct ReplaySaver {
    every: Option<Duration>,
    last: Instant,
    writer: Option<ReplayWriter>,
    /// Background saves that completed.
    pub(crate) saves: u64,
}

impl ReplaySaver {
    pub(crate) fn new(cfg: &LearnerConfig) -> Self {
        let every = (cfg.save_replay && cfg.replay_save_every_ms > 0)
            .then(|| Duration::from_millis(cfg.replay_save_every_ms));
        ReplaySaver { every, last: Instant::now(), writer: None, saves: 0 }
    }

    /// Called after writing the checkpoint of `version`.
    pub(crate) fn at_checkpoint(
        &mut self,
        replay: &Replay,
        version: u64,
        run: &RunDir,
    ) -> Result<(), LearnerError> {
        let Some(every) = self.every else { return Ok(()) };
        if self.last.elapsed() < every || self.writer.as_ref().is_some_and(|w| !w.is_finished()) {
            return Ok(());
        }
        self.wait();
        let path = run.replay_path();
        let bytes = replay_snapshot_bytes(replay, version, &path)?;
        let n = replay.len();
        self.last = Instant::now();
        let run = run.clone();
        let writer = std::thread::Builder::new()
            .name("roam-replay-save".into())
            .spawn(move || Ok((run.write_replay(&bytes)?, n, version)))
            .map_err(|source| LearnerError::Io { path, source })?;
        self.writer = Some(writer);
        Ok(())
    }

    /// Waits for the background save in flight, if any (the final save writes the same file).
    pub(crate) fn wait(&mut self) {
        let Some(w) = self.writer.take() else { return };
        match w.join() {
            Ok(Ok((path, transitions, version))) => {
                self.saves += 1;
                tracing::info!(path = %path.display(), transitions, version, "replay saved (periodic)");
            }
            Ok(Err(e)) => tracing::warn!("periodic replay save failed (the run goes on): {e}"),
            Err(_) => tracing::warn!("the replay writer thread panicked (the run goes on)"),
        }
    }
}
