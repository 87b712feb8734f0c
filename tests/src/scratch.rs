//! Scratch directories for tests, made by the `tempfile` crate: each test gets a
//! fresh, uniquely named directory that is removed when the test ends, passed or
//! failed, so reruns and parallel tests never see each other's files.

use std::ffi::OsStr;
use std::ops::Deref;
use std::path::{Path, PathBuf};

/// A path inside a fresh temporary directory that does not exist yet (the code
/// under test creates it, as a user's run directory or `--out` would be); the
/// whole temporary directory goes when this is dropped. Derefs to the path, and
/// sibling paths (`with_extension("log")`) stay inside the temporary directory.
#[derive(Debug)]
pub struct Scratch {
    path: PathBuf,
    // Dropped last: removes the directory and all that the test wrote in it.
    _dir: tempfile::TempDir,
}

impl Scratch {
    /// The path, for APIs that take a `PathBuf`.
    pub fn to_path_buf(&self) -> PathBuf {
        self.path.clone()
    }
}

impl Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.path
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        &self.path
    }
}

impl AsRef<OsStr> for Scratch {
    fn as_ref(&self) -> &OsStr {
        self.path.as_os_str()
    }
}

/// A not-yet-existing path named `tag` in a fresh temporary directory whose name
/// starts with `roam-<tag>-` (so a leftover one says which test made it).
pub fn scratch(tag: &str) -> Scratch {
    let dir = tempdir(tag);
    Scratch { path: dir.path().join(tag), _dir: dir }
}

/// A fresh, existing temporary directory named `roam-<tag>-…`, removed on drop.
pub fn tempdir(tag: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("roam-{tag}-"))
        .tempdir()
        .unwrap_or_else(|e| panic!("creating a temporary directory roam-{tag}-…: {e}"))
}
