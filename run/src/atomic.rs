//! The one atomic writer of the tree: every file of a run that must never be seen
//! half-written (checkpoints, the replay snapshot, `latest`, the config snapshot)
//! goes through [`atomic_write`]. `roam_rl` only produces the bytes
//! (`checkpoint::to_safetensors`); this module puts them on disk.
//!
//! A test-only failpoint sits in the real writer: with `ROAM_FAILPOINT` set to
//! [`BEFORE_RENAME`] the process aborts after the temp file is synced and before
//! the rename, the worst moment for a crash. orchestrator/tests/failpoint_resume.rs
//! uses it to show that the previous version survives and is resumed.

use std::fs::File;
use std::io::Write;
use std::path::Path;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};

/// The environment variable that arms a failpoint (read once per process).
pub const FAILPOINT_ENV: &str = "ROAM_FAILPOINT";
/// Abort after the temp file's fsync, before the rename.
pub const BEFORE_RENAME: &str = "atomic-write-before-rename";

/// The marker between a file's name and the writer's unique suffix in temp files:
/// `.<name>.tmp-<pid>-<n>`.
const TEMP_MARK: &str = ".tmp-";

fn failpoint() -> Option<&'static str> {
    static FAILPOINT: OnceLock<Option<String>> = OnceLock::new();
    FAILPOINT.get_or_init(|| std::env::var(FAILPOINT_ENV).ok()).as_deref()
}

/// Whether `name` is a temp file of [`atomic_write`] (one a crash left behind).
pub fn is_temp_file(name: &str) -> bool {
    name.starts_with('.') && name.contains(TEMP_MARK)
}

/// Writes `bytes` to `path` so that readers see the old content or the new, never a
/// mix: a temp file in the same folder, fsync, rename over `path`, fsync the folder.
/// On any error the temp file is removed.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().ok_or_else(|| std::io::Error::other("path has no file name"))?;
    // Unique per process and call, so concurrent writers never share a temp file.
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    let tmp = dir.join(format!(".{}{TEMP_MARK}{}-{n}", name.to_string_lossy(), std::process::id()));
    let result = (|| {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        if failpoint() == Some(BEFORE_RENAME) {
            eprintln!("{FAILPOINT_ENV}={BEFORE_RENAME}: aborting before renaming {}", tmp.display());
            std::process::abort();
        }
        std::fs::rename(&tmp, path)?;
        // The rename itself is durable only once the folder is synced.
        File::open(dir)?.sync_all()
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replaces_whole_and_leaves_no_temp_file() {
        let tmp = roam_tests::tempdir("atomic");
        let dir = tmp.path();
        let path = dir.join("f");
        atomic_write(&path, b"one").unwrap();
        atomic_write(&path, b"two").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"two");
        // A failed write (the target is a folder) removes its temp file.
        std::fs::create_dir(dir.join("sub")).unwrap();
        std::fs::write(dir.join("sub/x"), b"x").unwrap();
        assert!(atomic_write(&dir.join("sub"), b"three").is_err());
        let names: Vec<String> =
            std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
        assert!(names.iter().all(|n| !is_temp_file(n)), "{names:?}");
        assert!(is_temp_file(".7.safetensors.tmp-12-0") && !is_temp_file("7.safetensors"));
    }
}
