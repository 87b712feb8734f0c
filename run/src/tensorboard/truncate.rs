//! Cutting a run's event file back to a checkpoint on resume, as `csv_truncate.rs`
//! cuts the CSV files: the file ends before its first event past the checkpoint
//! (an episode event after environment step `env_steps`, a learner event after
//! update `updates`), so the resumed run's events follow on and TensorBoard shows
//! no step twice. Everything up to a checkpoint was written before it, so what
//! follows the first such event is past it too. The file is cut in place, so a
//! writer already open on it (appending) goes on at the new end.

use std::path::Path;

use super::record::scan;
use super::tags::EPISODE_PREFIX;
use crate::error::{RunDirError, io_err};

/// Truncates the event file at `path`; returns how many events were dropped. A
/// missing file has nothing to drop.
pub fn truncate_events(path: &Path, updates: u64, env_steps: u64) -> Result<usize, RunDirError> {
    let s = scan(path)?;
    let past = |e: &super::Event| {
        let episode = e.scalars.iter().any(|s| s.tag.starts_with(EPISODE_PREFIX));
        let limit = if episode { env_steps } else { updates };
        e.file_version.is_none() && !e.scalars.is_empty() && e.step > i64::try_from(limit).unwrap_or(i64::MAX)
    };
    let Some(first) = s.events.iter().position(|(_, e)| past(e)) else {
        return Ok(0);
    };
    let cut = if first == 0 { 0 } else { s.events[first - 1].0 };
    let f = std::fs::OpenOptions::new().write(true).open(path).map_err(io_err(path))?;
    f.set_len(cut).and_then(|()| f.sync_all()).map_err(io_err(path))?;
    Ok(s.events.len() - first)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::OpenMode;
    use crate::tensorboard::{EventWriter, read_events};

    #[test]
    fn cuts_before_the_first_event_past_the_checkpoint() {
        let dir = roam_tests::tempdir("events-truncate");
        let path = dir.path().join("events.out.tfevents.roam");
        assert_eq!(truncate_events(&path, 10, 100).unwrap(), 0, "a missing file has nothing to drop");
        let mut w = EventWriter::open(&path, OpenMode::Replace).unwrap();
        // (kind, step): episodes stepped by env steps, learner rows by updates.
        let written =
            [("episode/return", 60), ("learner/q_mean", 5), ("episode/return", 100), ("learner/q_mean", 10)];
        let after = [("episode/return", 130), ("learner/q_mean", 15), ("episode/return", 170)];
        for (tag, step) in written.iter().chain(&after) {
            w.scalars(*step, &[(tag, 1.0)]).unwrap();
        }
        w.flush().unwrap();
        assert_eq!(truncate_events(&path, 10, 100).unwrap(), after.len());
        // The open writer appends at the new end.
        w.scalars(11, &[("learner/q_mean", 2.0)]).unwrap();
        drop(w);
        let steps: Vec<i64> = read_events(&path).unwrap().iter().map(|e| e.step).collect();
        assert_eq!(steps, [0, 60, 5, 100, 10, 11]);
        assert_eq!(truncate_events(&path, 11, 100).unwrap(), 0);
        assert_eq!(truncate_events(&path, 0, 0).unwrap(), 5, "the header stays");
        assert_eq!(read_events(&path).unwrap().len(), 1);
    }
}
