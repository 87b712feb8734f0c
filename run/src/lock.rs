//! `<run>/lock`: one run per run directory. The run holds an exclusive `flock` on
//! this file for as long as it lives, and writes its PID into it; a second run on
//! the same directory (a second `up --resume`, a standalone `orchestrator learner`)
//! is refused with [`RunDirError::Locked`] naming that PID, before it writes
//! anything. The kernel drops the lock when the holder exits, however it exits, so
//! a lock file left by a dead run is stale and blocks nothing.
//!
//! `up` and its children: `up` takes the lock and tells the children it starts
//! that it holds it ([`LOCK_HOLDER_ENV`] = its PID). A role told so runs *under*
//! the holder ([`RunDir::lock_or_join`]): it takes no lock of its own, after
//! checking that the holder is its parent process, that the lock file names it and
//! that the lock is held. A role started any other way takes the lock itself.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::error::{RunDirError, io_err};
use crate::layout::RunDir;

/// The lock file's name in the run directory.
pub const LOCK_FILE: &str = "lock";

/// Set by `up` in its children's environment: the PID of the process holding the
/// run directory's lock (`up` itself).
pub const LOCK_HOLDER_ENV: &str = "ROAM_RUN_LOCK_HOLDER";

/// The held lock of a run directory; released when dropped (or when the process ends).
#[derive(Debug)]
pub struct RunLock {
    // Closing the file releases the flock.
    _file: File,
    path: PathBuf,
}

impl RunLock {
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// How a role relates to its run directory's lock.
#[derive(Debug)]
pub enum LockHold {
    /// It holds the lock itself.
    Own(RunLock),
    /// It runs under the holder named by [`LOCK_HOLDER_ENV`] (its parent, `up`).
    Under { holder: u32 },
}

impl RunDir {
    pub fn lock_path(&self) -> PathBuf {
        self.path().join(LOCK_FILE)
    }

    /// Takes the run directory's lock and writes this process's PID into it; a live
    /// holder makes it [`RunDirError::Locked`] with that holder's PID.
    pub fn lock(&self) -> Result<RunLock, RunDirError> {
        let path = self.lock_path();
        let mut file = open(&path)?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                return Err(RunDirError::Locked { holder: read_holder(&mut file, &path), path });
            }
            Err(TryLockError::Error(e)) => return Err(io_err(&path)(e)),
        }
        let pid = std::process::id();
        let write = |f: &mut File| -> std::io::Result<()> {
            f.set_len(0)?;
            f.seek(SeekFrom::Start(0))?;
            f.write_all(format!("{pid}\n").as_bytes())?;
            f.sync_all()
        };
        write(&mut file).map_err(io_err(&path))?;
        Ok(RunLock { _file: file, path })
    }

    /// The lock for a role: under its parent when [`LOCK_HOLDER_ENV`] names the
    /// parent and the parent holds the lock, else its own ([`RunDir::lock`]).
    pub fn lock_or_join(&self) -> Result<LockHold, RunDirError> {
        let told = std::env::var(LOCK_HOLDER_ENV).ok().and_then(|v| v.trim().parse::<u32>().ok());
        let Some(holder) = told.filter(|&h| h == std::os::unix::process::parent_id()) else {
            return self.lock().map(LockHold::Own);
        };
        match self.lock() {
            // The lock is held; it must be by the parent that told us so.
            Err(RunDirError::Locked { holder: found, .. }) if found == holder.to_string() => {
                Ok(LockHold::Under { holder })
            }
            // Free (the parent is gone or never locked): this role holds it now.
            other => other.map(LockHold::Own),
        }
    }
}

fn open(path: &Path) -> Result<File, RunDirError> {
    OpenOptions::new().read(true).write(true).create(true).truncate(false).open(path).map_err(io_err(path))
}

/// The PID a held lock file names ("unknown" if it names none yet: the holder is
/// between taking the lock and writing its PID).
fn read_holder(file: &mut File, path: &Path) -> String {
    let mut text = String::new();
    let _ = file.read_to_string(&mut text);
    let pid = text.trim();
    if pid.is_empty() || pid.parse::<u32>().is_err() {
        tracing::debug!(path = %path.display(), "lock file names no PID yet");
        return "unknown".into();
    }
    pid.to_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_held_lock_refuses_a_second_one_naming_the_pid_and_a_stale_file_does_not_block() {
        let tmp = roam_tests::tempdir("lock");
        let run = RunDir::create_or_open(&tmp.path().join("run")).unwrap();
        let held = run.lock().unwrap();
        let pid = std::process::id().to_string();
        assert_eq!(std::fs::read_to_string(held.path()).unwrap().trim(), pid);
        match run.lock() {
            Err(e @ RunDirError::Locked { .. }) => assert!(e.to_string().contains(&pid), "{e}"),
            other => panic!("expected Locked, got {other:?}"),
        }
        drop(held);
        // A file naming a dead process is stale: the lock is free.
        std::fs::write(run.lock_path(), "4194999\n").unwrap();
        let again = run.lock().unwrap();
        assert_eq!(std::fs::read_to_string(again.path()).unwrap().trim(), pid);
        // Told of a holder that is not its parent, a role takes the lock itself:
        // refused here, since this test holds it.
        assert!(matches!(run.lock_or_join(), Err(RunDirError::Locked { .. })));
    }
}
