//! `config.toml`: the resolved configuration a run started with, written once by
//! `up` or `train` and read back on `--resume`. Its first line is a TOML comment
//! naming the snapshot format, so the file stays loadable as a configuration while
//! a snapshot of another format is recognised and refused (docs/checkpoints.md).

use crate::error::{RunDirError, io_err};
use crate::layout::RunDir;
use crate::meta::ROAM_VERSION;

/// The snapshot format this roam writes and reads; files without the header line
/// are format 0 (the same keys, accepted as they are).
pub const CONFIG_FORMAT_VERSION: u32 = 1;
const HEADER: &str = "# roam run configuration, format ";

/// The format version a snapshot's text declares (0 without the header line).
pub fn config_format_version(text: &str) -> Result<u32, String> {
    let Some(rest) = text.lines().next().and_then(|l| l.strip_prefix(HEADER)) else { return Ok(0) };
    let version = rest.split_whitespace().next().unwrap_or("");
    version.parse().map_err(|_| format!("format header names version {version:?}, expected a number"))
}

impl RunDir {
    /// Writes the resolved configuration (atomically), after the format header.
    pub fn write_config(&self, toml_text: &str) -> Result<(), RunDirError> {
        let path = self.config_path();
        let text = format!("{HEADER}{CONFIG_FORMAT_VERSION} (roam {ROAM_VERSION})\n{toml_text}");
        crate::atomic::atomic_write(&path, text.as_bytes()).map_err(io_err(&path))
    }

    /// Checks the snapshot's format before a resume loads it: the current format and
    /// format 0 are accepted, any other version is refused with both versions named.
    /// `Ok(None)` when the run has no snapshot.
    pub fn check_config_snapshot(&self) -> Result<Option<u32>, RunDirError> {
        let path = self.config_path();
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(io_err(&path)(e)),
        };
        let bad = |found: String| RunDirError::Format {
            path: path.clone(),
            what: "config snapshot",
            found,
            supported: CONFIG_FORMAT_VERSION,
            roam: ROAM_VERSION,
            migrates: ", and reads version 0 (no header) as is",
        };
        match config_format_version(&text) {
            Ok(v) if v == 0 || v == CONFIG_FORMAT_VERSION => Ok(Some(v)),
            Ok(v) => Err(bad(v.to_string())),
            Err(message) => Err(bad(message)),
        }
    }
}
