//! The replay saved with every checkpoint, incrementally (`learner.save_replay`;
//! the format is `roam_run`'s `checkpoints/replay/`): at a checkpoint only the
//! transitions inserted since the previous save are copied out of the replay, on
//! the learner's thread (the whole pause: a copy of the new rows, not of the
//! replay), and a background thread writes them as one segment, then the
//! checkpoint's manifest, then prunes superseded files. Saves are one at a time:
//! a checkpoint waits for the previous save first.
//!
//! A failed background save is a warning and the next save writes the whole
//! replay again (so no manifest ever names a segment that was not written); the
//! final save at shutdown fails the run if it fails.
//!
//! Resume rebuilds the replay from the checkpoint's manifest, the same transitions
//! in the same order; a run directory of an older roam has only the whole-replay
//! snapshot `checkpoints/replay.safetensors`, which is still read.

use std::time::{Duration, Instant};

use roam_rl::replay::Replay;
use roam_run::{
    REPLAY_MANIFEST_FORMAT, ReplayManifest, ReplayMatch, RunDir, RunDirError, Segment, SegmentRef,
};

use crate::{LearnerConfig, LearnerError};

/// A background save: `(version, transitions)` when it is done.
type Writer = std::thread::JoinHandle<Result<(u64, u64), RunDirError>>;

pub(crate) struct ReplaySaver {
    enabled: bool,
    /// The run-wide index of the replay's first insert (its rows count from here).
    base: u64,
    /// Rows before this run-wide index are in segments already.
    saved_to: u64,
    /// The segments the last manifest named, oldest first.
    segments: Vec<SegmentRef>,
    writer: Option<Writer>,
    /// Saves that completed.
    pub(crate) saves: u64,
    /// The learner thread's time in the last save (copying the new rows).
    pub(crate) last_pause: Duration,
}

impl ReplaySaver {
    pub(crate) fn new(cfg: &LearnerConfig) -> Self {
        ReplaySaver {
            enabled: cfg.save_replay,
            base: 0,
            saved_to: 0,
            segments: Vec::new(),
            writer: None,
            saves: 0,
            last_pause: Duration::ZERO,
        }
    }

    /// Called after writing the checkpoint of `version`: starts its replay save.
    pub(crate) fn at_checkpoint(
        &mut self,
        replay: &Replay,
        version: u64,
        run: &RunDir,
    ) -> Result<(), LearnerError> {
        if !self.enabled {
            return Ok(());
        }
        if let Err(e) = self.wait() {
            tracing::warn!(
                "replay save failed (the run goes on; the next save writes the whole replay): {e}"
            );
        }
        let t = Instant::now();
        let end = self.base + replay.inserted();
        let start = end - replay.len() as u64;
        let from = self.saved_to.max(start);
        let segment = (from < end).then(|| Segment::copy(replay, self.base, from, end));
        self.segments.retain(|s| s.to > start);
        if from < end {
            self.segments.push(SegmentRef::rows(from, end));
        }
        self.saved_to = end;
        let (tensors, _) = replay.state();
        let width = |k: usize| tensors[k].data.len() / replay.len().max(1);
        let manifest = ReplayManifest {
            format: REPLAY_MANIFEST_FORMAT,
            checkpoint_version: version,
            obs_dim: width(0),
            act_dim: width(1),
            start,
            end,
            segments: self.segments.clone(),
        };
        self.last_pause = t.elapsed();
        let run = run.clone();
        let writer = std::thread::Builder::new()
            .name("roam-replay-save".into())
            .spawn(move || write(&run, segment, &manifest))
            .map_err(|source| LearnerError::Io { path: "roam-replay-save thread".into(), source })?;
        self.writer = Some(writer);
        Ok(())
    }

    /// The final save (after the final checkpoint of `version`), waited for: an
    /// error fails the run.
    pub(crate) fn finish(&mut self, replay: &Replay, version: u64, run: &RunDir) -> Result<(), LearnerError> {
        if !self.enabled {
            return Ok(());
        }
        self.at_checkpoint(replay, version, run)?;
        self.wait()?;
        tracing::info!(path = %run.replay_dir().display(), transitions = replay.len(), version, "replay saved");
        Ok(())
    }

    /// Waits for the save in flight, if any. A failed one makes the next save
    /// write the whole replay.
    pub(crate) fn wait(&mut self) -> Result<(), LearnerError> {
        let Some(w) = self.writer.take() else { return Ok(()) };
        let result = w.join().unwrap_or_else(|_| {
            Err(RunDirError::Io {
                path: "roam-replay-save thread".into(),
                source: std::io::Error::other("panicked"),
            })
        });
        match result {
            Ok((version, transitions)) => {
                self.saves += 1;
                tracing::debug!(version, transitions, "replay saved with its checkpoint");
                Ok(())
            }
            Err(e) => {
                self.saved_to = 0;
                self.segments.clear();
                Err(e.into())
            }
        }
    }

    /// Refills the empty `replay` for resuming checkpoint `version`: from its
    /// manifest, exactly; else (an older run directory) from the whole-replay
    /// snapshot; returns the transitions restored, `None` when there was nothing.
    pub(crate) fn restore(
        &mut self,
        replay: &mut Replay,
        version: u64,
        run: &RunDir,
    ) -> Result<Option<usize>, LearnerError> {
        if let Some(m) = run.replay_manifest(version)? {
            let n = run.load_replay(&m, replay)?;
            (self.base, self.saved_to, self.segments) = (m.start, m.end, m.segments);
            tracing::info!(path = %run.replay_dir().display(), transitions = n, version, "replay restored");
            return Ok(Some(n));
        }
        restore_snapshot(replay, version, run)
    }
}

/// The background half of a save: the segment, then the manifest that names it,
/// then pruning.
fn write(
    run: &RunDir,
    segment: Option<Segment>,
    manifest: &ReplayManifest,
) -> Result<(u64, u64), RunDirError> {
    if let Some(s) = &segment {
        run.write_segment(s)?;
    }
    run.write_manifest(manifest)?;
    run.prune_replay()?;
    Ok((manifest.checkpoint_version, manifest.len()))
}

/// The whole-replay snapshot of an older roam (`checkpoints/replay.safetensors`),
/// if it is of this checkpoint or an earlier one (then a warning says how old).
fn restore_snapshot(replay: &mut Replay, version: u64, run: &RunDir) -> Result<Option<usize>, LearnerError> {
    let (snapshot, saved) = match run.replay_for(version)? {
        ReplayMatch::Missing { .. } => {
            tracing::warn!(path = %run.replay_dir().display(), version,
                "no saved replay for this checkpoint: the run refills replay.min_size first");
            return Ok(None);
        }
        ReplayMatch::Newer { path, saved } => {
            tracing::warn!(path = %path.display(), replay_version = saved, checkpoint_version = version,
                "the saved replay is newer than the checkpoint: not restored");
            return Ok(None);
        }
        ReplayMatch::Usable { snapshot, saved } => (snapshot, saved),
    };
    let n = replay.restore(&snapshot)?;
    let path = snapshot.path.display();
    if saved < version {
        tracing::warn!(path = %path, transitions = n, replay_version = saved, checkpoint_version = version,
            "replay restored from an older snapshot: the transitions ingested after it are missing");
    } else {
        tracing::info!(path = %path, transitions = n, "replay restored");
    }
    Ok(Some(n))
}
