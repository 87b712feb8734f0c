//! Cutting a run's CSV files back to a checkpoint when it is resumed: every row
//! written after the checkpoint (by a learner that then crashed) is dropped, so
//! the resumed learner's rows follow on without duplicates and every column that
//! grows over a run (`updates`, `episode`, `env_step`) stays monotonic.

use std::path::Path;

use crate::csv_file::Row;
use crate::error::{RunDirError, io_err};
use crate::layout::RunDir;
use crate::rows::{EpisodeRow, LearnerRow};

/// Truncates `path` before its first row for which `keep` is false; returns how
/// many rows were dropped. A missing file has nothing to drop.
pub fn truncate_rows<R: Row>(path: &Path, keep: impl Fn(&R) -> bool) -> Result<usize, RunDirError> {
    let text = match std::fs::read(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
        Err(e) => return Err(io_err(path)(e)),
    };
    let mut reader = csv::ReaderBuilder::new().from_reader(text.as_slice());
    let csv_err = |e: csv::Error| RunDirError::Csv { path: path.to_owned(), message: e.to_string() };
    let headers = reader.headers().map_err(csv_err)?.clone();
    let mut cut = None;
    let mut dropped = 0;
    for record in reader.records() {
        let record = record.map_err(csv_err)?;
        if cut.is_none() {
            let row: R = record.deserialize(Some(&headers)).map_err(csv_err)?;
            if keep(&row) {
                continue;
            }
            cut = record.position().map(|p| p.byte());
        }
        dropped += 1;
    }
    if let Some(at) = cut {
        let f = std::fs::OpenOptions::new().write(true).open(path).map_err(io_err(path))?;
        f.set_len(at).and_then(|()| f.sync_all()).map_err(io_err(path))?;
    }
    Ok(dropped)
}

impl RunDir {
    /// Drops the rows of `learner.csv` after update `updates` and of `episodes.csv`
    /// after episode `episodes` (the resumed checkpoint's counters).
    pub fn truncate_to_checkpoint(&self, updates: u64, episodes: u64) -> Result<(usize, usize), RunDirError> {
        let learner = truncate_rows::<LearnerRow>(&self.learner_csv_path(), |r| r.updates <= updates)?;
        let episodes = truncate_rows::<EpisodeRow>(&self.episodes_csv_path(), |r| r.episode <= episodes)?;
        Ok((learner, episodes))
    }

    /// Drops the TensorBoard events past the resumed checkpoint: learner events
    /// after update `updates`, episode events after environment step `env_steps`
    /// (`tensorboard::truncate_events`); returns how many.
    pub fn truncate_events_to_checkpoint(&self, updates: u64, env_steps: u64) -> Result<usize, RunDirError> {
        crate::tensorboard::truncate_events(&self.events_path(), updates, env_steps)
    }
}
