//! Append-only CSV files of typed rows, written and read with the `csv` crate.
//!
//! Reopening a file (a resumed run) checks its header against the row type's
//! columns and drops a torn last line left by a crash. Each row is serialised whole
//! and handed to the file in one write, and the file is flushed at least every
//! [`CsvWriter::FLUSH_EVERY`], so `tail -f` and a crash both see complete rows.

use crate::error::{RunDirError, io_err};
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::marker::PhantomData;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// A row type of one of the run's CSV files: its serde fields are the columns.
pub trait Row: Serialize + DeserializeOwned {
    /// The header, in field order (checked against serde's names by each row's test).
    const COLUMNS: &'static [&'static str];
}

/// What to do with an existing file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OpenMode {
    /// Keep its rows and append (a resumed run).
    Append,
    /// Start it over (a fresh start in a reused directory).
    Replace,
}

/// An append-only CSV file of rows `R`.
#[derive(Debug)]
pub struct CsvWriter<R: Row> {
    out: BufWriter<File>,
    path: PathBuf,
    /// One row's bytes, reused between rows.
    line: Vec<u8>,
    last_flush: Instant,
    rows: PhantomData<fn(&R)>,
}

impl<R: Row> CsvWriter<R> {
    /// Longest time a written row waits in the buffer.
    pub const FLUSH_EVERY: Duration = Duration::from_secs(1);

    /// Opens `path`: writes the header into a new or empty (or replaced) file;
    /// checks it against an existing file's first line, dropping a torn last line.
    pub fn open(path: &Path, mode: OpenMode) -> Result<Self, RunDirError> {
        let mut file =
            OpenOptions::new().create(true).read(true).append(true).open(path).map_err(io_err(path))?;
        if mode == OpenMode::Replace {
            file.set_len(0).map_err(io_err(path))?;
        }
        let expected = header_line::<R>();
        let mut existing = String::new();
        file.read_to_string(&mut existing).map_err(io_err(path))?;
        if existing.is_empty() {
            file.write_all(format!("{expected}\n").as_bytes()).map_err(io_err(path))?;
        } else {
            let found = existing.lines().next().unwrap_or("");
            if found != expected {
                let (path, found) = (path.to_owned(), found.to_owned());
                return Err(RunDirError::HeaderMismatch { path, found, expected });
            }
            if !existing.ends_with('\n') {
                // A crash cut the last row short: drop it rather than append to it.
                let keep = existing.rfind('\n').map(|i| i + 1).unwrap_or(0) as u64;
                file.set_len(keep).map_err(io_err(path))?;
                file.seek(SeekFrom::End(0)).map_err(io_err(path))?;
            }
        }
        Ok(Self {
            out: BufWriter::new(file),
            path: path.to_owned(),
            line: Vec::with_capacity(256),
            last_flush: Instant::now(),
            rows: PhantomData,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends one row (fields with `,`, `"` or line breaks quoted).
    pub fn write(&mut self, row: &R) -> Result<(), RunDirError> {
        let mut line = std::mem::take(&mut self.line);
        line.clear();
        let mut w = csv::WriterBuilder::new().has_headers(false).buffer_capacity(256).from_writer(line);
        let csv_err = |e: &dyn std::fmt::Display| RunDirError::Csv {
            path: self.path.clone(),
            message: format!("writing a row: {e}"),
        };
        w.serialize(row).map_err(|e| csv_err(&e))?;
        self.line = w.into_inner().map_err(|e| csv_err(&e))?;
        // One write_all per row: BufWriter either buffers it whole or writes it whole.
        self.out.write_all(&self.line).map_err(io_err(&self.path))?;
        if self.last_flush.elapsed() >= Self::FLUSH_EVERY {
            self.flush()?;
        }
        Ok(())
    }

    pub fn flush(&mut self) -> Result<(), RunDirError> {
        self.last_flush = Instant::now();
        self.out.flush().map_err(io_err(&self.path))
    }
}

impl<R: Row> Drop for CsvWriter<R> {
    fn drop(&mut self) {
        let _ = self.out.flush();
    }
}

fn header_line<R: Row>() -> String {
    let mut w = csv::WriterBuilder::new().from_writer(Vec::new());
    // Writing plain column names into a Vec cannot fail.
    let _ = w.write_record(R::COLUMNS);
    let bytes = w.into_inner().unwrap_or_default();
    String::from_utf8_lossy(&bytes).trim_end().to_owned()
}

/// Every complete row of `path` (a torn last line of a file being written is left
/// out; a missing file is an error). The header must be `R`'s.
pub fn read_rows<R: Row>(path: &Path) -> Result<Vec<R>, RunDirError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    let complete = &text[..text.rfind('\n').map_or(0, |i| i + 1)];
    let mut reader = csv::ReaderBuilder::new().from_reader(complete.as_bytes());
    let found = reader
        .headers()
        .map_err(|e| RunDirError::Csv { path: path.to_owned(), message: e.to_string() })?
        .iter()
        .collect::<Vec<_>>()
        .join(",");
    let expected = header_line::<R>();
    if !complete.is_empty() && found != expected {
        return Err(RunDirError::HeaderMismatch { path: path.to_owned(), found, expected });
    }
    reader
        .deserialize()
        .map(|r| {
            r.map_err(|e| {
                let line = e.position().map_or(0, |p| p.line());
                RunDirError::Csv { path: path.to_owned(), message: format!("line {line}: {e}") }
            })
        })
        .collect()
}
