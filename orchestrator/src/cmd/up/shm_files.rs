//! Shared-memory files that earlier `up` runs left behind. Every run names its
//! iceoryx2 files `up<pid>x<n>_…` (the run name `up` gives itself, with the pid of
//! that `up`) under /dev/shm and iceoryx2's root folder. A run removes its own on
//! every ordinary exit ([`roam_proto::shm::release_domain`]); one killed with -9
//! cannot, and its files (a world-writable management segment among them) would
//! stay for ever. So each `up` that uses shared memory first removes the files of
//! runs whose `up` process is gone. Files of a live run, and files named any other
//! way (a `transport.shm.prefix` of the user's), are never touched.

use std::path::Path;

/// Where iceoryx2 keeps a run's files.
const DIRS: [&str; 2] = ["/dev/shm", "/tmp/iceoryx2"];

/// The pid of the `up` that named a file `up<pid>x<digits>_…`, if it is named so.
fn owner_pid(name: &str) -> Option<u32> {
    let rest = name.strip_prefix("up")?;
    let (pid, rest) = rest.split_once('x')?;
    let (n, _) = rest.split_once('_')?;
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    (digits(pid) && digits(n)).then(|| pid.parse().ok()).flatten()
}

/// Whether a process with this pid exists (a zombie counts: its parent may still clean up).
fn alive(pid: u32) -> bool {
    Path::new("/proc").join(pid.to_string()).exists()
}

/// Removes, under `dir` (recursively), every entry named by an `up` that is gone;
/// returns how many it removed.
fn remove_under(dir: &Path) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else { return 0 };
    let mut removed = 0;
    for e in entries.flatten() {
        let path = e.path();
        let name = e.file_name();
        let stale =
            owner_pid(&name.to_string_lossy()).is_some_and(|pid| pid != std::process::id() && !alive(pid));
        let is_dir = e.file_type().is_ok_and(|t| t.is_dir());
        if stale {
            let gone = if is_dir { std::fs::remove_dir_all(&path) } else { std::fs::remove_file(&path) };
            match gone {
                Ok(()) => removed += 1,
                Err(err) => tracing::warn!("removing the stale shared-memory file {}: {err}", path.display()),
            }
        } else if is_dir {
            removed += remove_under(&path);
        }
    }
    removed
}

/// Removes the shared-memory files of earlier `up` runs that are gone (see the module docs).
pub(super) fn remove_stale() {
    let removed: usize = DIRS.iter().map(|d| remove_under(Path::new(d))).sum();
    if removed > 0 {
        tracing::info!("removed {removed} shared-memory files of earlier runs whose `up` is gone");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_files_named_by_an_up_are_claimed() {
        assert_eq!(owner_pid("up123x456_roam_obs.dynamic"), Some(123));
        assert_eq!(owner_pid("up123x456_"), Some(123));
        for other in ["roamt1shm_x", "up123_x", "upx1_", "up12x_", "iox2_up1x2_", "up1ax2_"] {
            assert_eq!(owner_pid(other), None, "{other}");
        }
    }

    #[test]
    fn stale_files_go_and_live_ones_stay() {
        let dir = roam_tests::tempdir("shm-stale");
        // No pid is above the kernel's pid_max (at most 2^22).
        let dead = dir.path().join("up99999999x1_roam_weights");
        let live = dir.path().join(format!("up{}x1_roam_weights", std::process::id()));
        let mine = dir.path().join("roamt7_roam_weights");
        std::fs::create_dir(dir.path().join("sub")).unwrap();
        let nested = dir.path().join("sub/up99999999x1_node");
        for f in [&dead, &live, &mine, &nested] {
            std::fs::write(f, b"x").unwrap();
        }
        assert_eq!(remove_under(dir.path()), 2);
        assert!(!dead.exists() && !nested.exists());
        assert!(live.exists() && mine.exists());
    }
}
