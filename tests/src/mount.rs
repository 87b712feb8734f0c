//! Disk faults for the tests: [`Tmpfs::mount`] puts a small (full) disk on a folder,
//! and [`ReadOnly::bind`] makes a folder of a
//! run directory read-only in place (`mount --bind` then `remount,ro`), as a
//! read-only disk would be, and unmounts it when dropped. Root is bypassing file
//! permissions, so `chmod` cannot make a folder unwritable for the tests (CI runs
//! as root); a mount can. A test that cannot mount fails with the reason, it never
//! skips itself.

use std::path::{Path, PathBuf};
use std::process::Command;

/// A folder mounted read-only over itself, unmounted on drop.
#[derive(Debug)]
pub struct ReadOnly {
    path: PathBuf,
}

fn mount(args: &[&str], path: &Path) -> Result<(), String> {
    let out = Command::new("mount").args(args).arg(path).arg(path).output();
    match out {
        Ok(o) if o.status.success() => Ok(()),
        Ok(o) => Err(format!("mount {args:?} {}: {}", path.display(), String::from_utf8_lossy(&o.stderr))),
        Err(e) => Err(format!("running mount: {e}")),
    }
}

impl ReadOnly {
    /// Mounts `path` (an existing folder) read-only over itself; panics with the
    /// reason when it cannot (not root, no mount namespace rights).
    pub fn bind(path: &Path) -> ReadOnly {
        let result = mount(&["--bind"], path).and_then(|()| {
            let ro = mount(&["-o", "remount,bind,ro"], path);
            if ro.is_err() {
                let _ = Command::new("umount").arg(path).status();
            }
            ro
        });
        if let Err(e) = result {
            panic!("this test needs a read-only bind mount (run it as root): {e}");
        }
        ReadOnly { path: path.to_owned() }
    }
}

impl Drop for ReadOnly {
    fn drop(&mut self) {
        // Lazy: a process of the test that still has a file open there does not block it.
        let _ = Command::new("umount").arg("-l").arg(&self.path).status();
    }
}

/// A small tmpfs mounted on a folder (a full disk of `bytes`), unmounted on drop.
#[derive(Debug)]
pub struct Tmpfs {
    path: PathBuf,
}

impl Tmpfs {
    /// Mounts a tmpfs of `bytes` on `path` (an existing folder); panics with the
    /// reason when it cannot.
    pub fn mount(path: &Path, bytes: u64) -> Tmpfs {
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={bytes}"), "tmpfs"])
            .arg(path)
            .output();
        match out {
            Ok(o) if o.status.success() => Tmpfs { path: path.to_owned() },
            Ok(o) => panic!(
                "this test needs a tmpfs mount on {} (run it as root): {}",
                path.display(),
                String::from_utf8_lossy(&o.stderr)
            ),
            Err(e) => panic!("this test needs a tmpfs mount (running mount: {e})"),
        }
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.path).status();
    }
}
