//! [`EventWriter`]: an append-only TensorBoard event file. A new (or replaced) file
//! starts with the `brain.Event:2` header event TensorBoard expects; reopening one
//! (a resumed run) first drops a record a crash cut short.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use super::event::{Event, FILE_VERSION, Scalar};
use super::record::{scan, write_record};
use crate::csv_file::OpenMode;
use crate::error::{RunDirError, io_err};

/// An event file open for appending.
#[derive(Debug)]
pub struct EventWriter {
    out: BufWriter<File>,
    path: PathBuf,
}

impl EventWriter {
    /// Opens `path` (created if missing; emptied first with [`OpenMode::Replace`]).
    pub fn open(path: &Path, mode: OpenMode) -> Result<Self, RunDirError> {
        let file = OpenOptions::new().create(true).append(true).open(path).map_err(io_err(path))?;
        if mode == OpenMode::Replace {
            file.set_len(0).map_err(io_err(path))?;
        }
        let size = file.metadata().map_err(io_err(path))?.len();
        let complete = scan(path)?.complete_len;
        if complete < size {
            file.set_len(complete).map_err(io_err(path))?;
        }
        let mut w = Self { out: BufWriter::new(file), path: path.to_owned() };
        if complete == 0 {
            let header =
                Event { wall_time: now(), step: 0, file_version: Some(FILE_VERSION.into()), scalars: vec![] };
            w.write(&header)?;
        }
        Ok(w)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends one event of `scalars` at `step` (wall time: now).
    pub fn scalars(&mut self, step: u64, scalars: &[(&str, f64)]) -> Result<(), RunDirError> {
        self.scalars_at(now(), step, scalars)
    }

    /// Appends one event of `scalars` at `step` and `wall_time` (seconds since the epoch).
    pub fn scalars_at(
        &mut self,
        wall_time: f64,
        step: u64,
        scalars: &[(&str, f64)],
    ) -> Result<(), RunDirError> {
        let scalars =
            scalars.iter().map(|&(tag, v)| Scalar { tag: tag.to_owned(), value: v as f32 }).collect();
        let step = i64::try_from(step).unwrap_or(i64::MAX);
        self.write(&Event { wall_time, step, file_version: None, scalars })
    }

    fn write(&mut self, e: &Event) -> Result<(), RunDirError> {
        write_record(&mut self.out, &e.encode()).map_err(io_err(&self.path))
    }

    pub fn flush(&mut self) -> Result<(), RunDirError> {
        self.out.flush().map_err(io_err(&self.path))
    }
}

impl Drop for EventWriter {
    fn drop(&mut self) {
        let _ = self.out.flush();
    }
}

/// Seconds since the Unix epoch (0 on a clock before it).
pub(crate) fn now() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tensorboard::read_events;

    #[test]
    fn header_once_append_and_replace() {
        let dir = roam_tests::tempdir("events-writer");
        let path = dir.path().join("events.out.tfevents.roam");
        {
            let mut w = EventWriter::open(&path, OpenMode::Append).unwrap();
            w.scalars(3, &[("a", 1.0), ("b", 2.0)]).unwrap();
        }
        {
            let mut w = EventWriter::open(&path, OpenMode::Append).unwrap();
            w.scalars(4, &[("a", 0.5)]).unwrap();
        }
        let e = read_events(&path).unwrap();
        assert_eq!(e.len(), 3);
        assert_eq!(e[0].file_version.as_deref(), Some(FILE_VERSION));
        assert_eq!((e[1].step, e[1].scalars.len(), e[2].step), (3, 2, 4));
        assert_eq!(e[2].scalars, [Scalar { tag: "a".into(), value: 0.5 }]);
        // A torn last record is dropped on reopening, then appended after.
        let len = std::fs::metadata(&path).unwrap().len();
        OpenOptions::new().write(true).open(&path).unwrap().set_len(len - 2).unwrap();
        EventWriter::open(&path, OpenMode::Append).unwrap().scalars(5, &[("a", 9.0)]).unwrap();
        let steps: Vec<i64> = read_events(&path).unwrap().iter().map(|e| e.step).collect();
        assert_eq!(steps, [0, 3, 5]);
        drop(EventWriter::open(&path, OpenMode::Replace).unwrap());
        assert_eq!(read_events(&path).unwrap().len(), 1);
    }
}
