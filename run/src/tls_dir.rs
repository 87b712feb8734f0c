//! `<run>/tls/`: the throwaway CA and certificates `up` creates with `tls.generate`.
//! The directory is the owner's only (0700) and every file 0600 (keys among them),
//! each written to a temporary file of that mode and renamed over the old one, so a
//! restarted child never reads half a certificate.

use std::io::Write;
use std::os::unix::fs::{DirBuilderExt, OpenOptionsExt};
use std::path::PathBuf;

use crate::{RunDir, RunDirError};

impl RunDir {
    /// `<run>/tls/`.
    pub fn tls_dir(&self) -> PathBuf {
        self.path().join("tls")
    }

    /// Writes `(file name, contents)` into `<run>/tls/` (mode 0600, directory 0700);
    /// returns the directory.
    pub fn write_tls_files(&self, files: &[(&str, &str)]) -> Result<PathBuf, RunDirError> {
        let dir = self.tls_dir();
        let io = |path: &PathBuf| {
            let path = path.clone();
            move |source| RunDirError::Io { path, source }
        };
        std::fs::DirBuilder::new().recursive(true).mode(0o700).create(&dir).map_err(io(&dir))?;
        for (name, contents) in files {
            let path = dir.join(name);
            let tmp = dir.join(format!(".{name}.tmp"));
            let mut f = std::fs::OpenOptions::new()
                .write(true)
                .create(true)
                .truncate(true)
                .mode(0o600)
                .open(&tmp)
                .map_err(io(&tmp))?;
            f.write_all(contents.as_bytes()).and_then(|_| f.sync_all()).map_err(io(&tmp))?;
            std::fs::rename(&tmp, &path).map_err(io(&path))?;
        }
        Ok(dir)
    }
}

#[cfg(test)]
mod tests {
    use std::os::unix::fs::PermissionsExt;
    use std::path::PathBuf;

    #[test]
    fn tls_files_are_the_owners_only() {
        let tmp = roam_tests::tempdir("tls-dir");
        let run = crate::RunDir::create(tmp.path(), Some("t")).unwrap();
        let dir = run.write_tls_files(&[("ca.pem", "a"), ("key.pem", "b")]).unwrap();
        run.write_tls_files(&[("key.pem", "c")]).unwrap();
        assert_eq!(std::fs::read_to_string(dir.join("key.pem")).unwrap(), "c");
        let mode = |p: PathBuf| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(dir.clone()), 0o700);
        assert_eq!(mode(dir.join("ca.pem")), 0o600);
        assert_eq!(mode(dir.join("key.pem")), 0o600);
    }
}
