//! The run directory of DESIGN.md, owned by the orchestrator (`up`) or the
//! single-process trainer (`train`):
//!
//! ```text
//! runs/<name>/            <name> defaults to the UTC start time, 20261212-130501
//!   config.toml           the resolved configuration
//!   episodes.csv          one row per finished episode
//!   learner.csv           one row per logging interval of the learner
//!   checkpoints/<version>.safetensors, checkpoints/latest (the newest file's name)
//!   plots/                figures drawn from the CSVs
//! ```
//!
//! CSV files are append-only with a header; reopening one (a resumed run) checks the
//! header and drops a torn last line left by a crash. Rows are written whole and
//! flushed at least every [`CsvWriter::FLUSH_EVERY`], so `tail -f` and a crash both
//! see complete rows. Files that must never be seen half-written (the config, the
//! `latest` pointer) go through [`atomic_write`].

use std::fmt::Display;
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

#[derive(Debug, thiserror::Error)]
pub enum RunDirError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("run directory {path} already exists (pick another --run-dir or name, or resume it)")]
    Exists { path: PathBuf },
    #[error("{path} is not a run directory (no checkpoints/ folder)")]
    NotARunDir { path: PathBuf },
    #[error("run name {name:?} is not allowed: use letters, digits, '-', '_' and '.', not starting with '.'")]
    BadName { name: String },
    #[error(
        "{path}: header is {found:?}, expected {expected:?} (a different run layout; use a new run directory)"
    )]
    HeaderMismatch { path: PathBuf, found: String, expected: String },
    #[error("{path}: a row has {found} fields, the header {expected}")]
    RowWidth { path: PathBuf, found: usize, expected: usize },
    #[error("{path}: {message}")]
    BadLatest { path: PathBuf, message: String },
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> RunDirError + '_ {
    move |source| RunDirError::Io { path: path.to_owned(), source }
}

/// Columns of `episodes.csv`.
/// The first seven are those `orchestrator train` writes, so one plotting script
/// reads both; `up` adds the policy version and the wall time.
pub const EPISODE_COLUMNS: [&str; 9] = [
    "env_step",
    "actor",
    "episode",
    "return",
    "length",
    "outcome",
    "success_rate_50",
    "policy_version",
    "wall_time_s",
];

/// One row of `episodes.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeRow {
    /// Environment steps of the whole run when the episode ended.
    pub env_step: u64,
    pub actor: u32,
    /// The actor's episode counter.
    pub episode: u64,
    pub episode_return: f64,
    pub length: u32,
    /// `success`, `collision`, `timeout`.
    pub outcome: String,
    /// The success rate over the last 50 episodes, this one included (`train`: its
    /// one actor; `up`: every actor's episodes in the order the learner got them).
    pub success_rate_50: f64,
    /// Version of the policy that acted at the episode's end.
    pub policy_version: u64,
    /// Seconds since the run started.
    pub wall_time_s: f64,
}

/// A run directory (see the module docs).
#[derive(Debug, Clone)]
pub struct RunDir {
    root: PathBuf,
}

impl RunDir {
    /// Creates `base/<name>` (or `base/<UTC timestamp>` without a name) with its
    /// subfolders. A given name must not exist yet; a default one gets `-2`, `-3`, …
    /// appended when two runs start within one second.
    pub fn create(base: &Path, name: Option<&str>) -> Result<Self, RunDirError> {
        std::fs::create_dir_all(base).map_err(io_err(base))?;
        let root = match name {
            Some(name) => {
                validate_name(name)?;
                let root = base.join(name);
                match std::fs::create_dir(&root) {
                    Ok(()) => root,
                    Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                        return Err(RunDirError::Exists { path: root });
                    }
                    Err(e) => return Err(io_err(&root)(e)),
                }
            }
            None => {
                let stem = default_run_name(SystemTime::now());
                let mut n = 1;
                loop {
                    let candidate = if n == 1 { base.join(&stem) } else { base.join(format!("{stem}-{n}")) };
                    match std::fs::create_dir(&candidate) {
                        Ok(()) => break candidate,
                        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => n += 1,
                        Err(e) => return Err(io_err(&candidate)(e)),
                    }
                }
            }
        };
        Self::create_layout(root)
    }

    /// Uses exactly `path` (`--run-dir DIR`): creates it if missing, reuses it if it
    /// is already a run directory (resume), refuses another non-empty folder.
    pub fn create_or_open(path: &Path) -> Result<Self, RunDirError> {
        if path.join("checkpoints").is_dir() {
            return Self::open(path);
        }
        if path.exists() {
            let mut entries = std::fs::read_dir(path).map_err(io_err(path))?;
            if entries.next().is_some() {
                return Err(RunDirError::Exists { path: path.to_owned() });
            }
        }
        std::fs::create_dir_all(path).map_err(io_err(path))?;
        Self::create_layout(path.to_owned())
    }

    /// An existing run directory (for `--resume`).
    pub fn open(path: &Path) -> Result<Self, RunDirError> {
        if !path.join("checkpoints").is_dir() {
            return Err(RunDirError::NotARunDir { path: path.to_owned() });
        }
        Ok(Self { root: path.to_owned() })
    }

    fn create_layout(root: PathBuf) -> Result<Self, RunDirError> {
        for sub in ["checkpoints", "plots"] {
            let p = root.join(sub);
            std::fs::create_dir_all(&p).map_err(io_err(&p))?;
        }
        Ok(Self { root })
    }

    pub fn path(&self) -> &Path {
        &self.root
    }
    pub fn config_path(&self) -> PathBuf {
        self.root.join("config.toml")
    }
    pub fn episodes_csv_path(&self) -> PathBuf {
        self.root.join("episodes.csv")
    }
    pub fn learner_csv_path(&self) -> PathBuf {
        self.root.join("learner.csv")
    }
    pub fn checkpoints_dir(&self) -> PathBuf {
        self.root.join("checkpoints")
    }
    pub fn plots_dir(&self) -> PathBuf {
        self.root.join("plots")
    }

    /// Writes the resolved configuration (atomically).
    pub fn write_config(&self, toml_text: &str) -> Result<(), RunDirError> {
        let path = self.config_path();
        atomic_write(&path, toml_text.as_bytes()).map_err(io_err(&path))
    }

    /// `episodes.csv`, appended to.
    pub fn episodes_writer(&self) -> Result<EpisodeWriter, RunDirError> {
        Ok(EpisodeWriter(CsvWriter::open(&self.episodes_csv_path(), &EPISODE_COLUMNS)?))
    }

    /// `learner.csv` with the learner's own columns, appended to.
    pub fn learner_writer(&self, columns: &[&str]) -> Result<CsvWriter, RunDirError> {
        CsvWriter::open(&self.learner_csv_path(), columns)
    }

    /// Where the checkpoint of `version` goes (the caller writes it atomically, then
    /// calls [`Self::set_latest`]).
    pub fn checkpoint_path(&self, version: u64) -> PathBuf {
        self.checkpoints_dir().join(format!("{version}.safetensors"))
    }

    /// Points `checkpoints/latest` at `version`'s file (atomically).
    pub fn set_latest(&self, version: u64) -> Result<(), RunDirError> {
        let path = self.checkpoints_dir().join("latest");
        atomic_write(&path, format!("{version}.safetensors\n").as_bytes()).map_err(io_err(&path))
    }

    /// The version and file `checkpoints/latest` points at; `None` before the first
    /// checkpoint. A pointer to a missing or oddly named file is an error.
    pub fn latest_checkpoint(&self) -> Result<Option<(u64, PathBuf)>, RunDirError> {
        let path = self.checkpoints_dir().join("latest");
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(io_err(&path)(e)),
        };
        let file = text.trim();
        let bad = |message: String| RunDirError::BadLatest { path: path.clone(), message };
        let version = file
            .strip_suffix(".safetensors")
            .and_then(|v| v.parse::<u64>().ok())
            .ok_or_else(|| bad(format!("names {file:?}, expected <version>.safetensors")))?;
        let target = self.checkpoint_path(version);
        if !target.is_file() {
            return Err(bad(format!("names {file:?}, which does not exist")));
        }
        Ok(Some((version, target)))
    }

    /// Deletes all but the newest `keep` checkpoints (never the one `latest` names);
    /// returns how many were deleted.
    pub fn prune_checkpoints(&self, keep: usize) -> Result<usize, RunDirError> {
        let dir = self.checkpoints_dir();
        let latest = self.latest_checkpoint()?.map(|(v, _)| v);
        let mut versions: Vec<u64> = std::fs::read_dir(&dir)
            .map_err(io_err(&dir))?
            .filter_map(|e| e.ok())
            .filter_map(|e| e.file_name().to_str()?.strip_suffix(".safetensors")?.parse().ok())
            .collect();
        versions.sort_unstable_by(|a, b| b.cmp(a));
        let mut deleted = 0;
        for v in versions.into_iter().skip(keep) {
            if Some(v) != latest {
                let p = self.checkpoint_path(v);
                std::fs::remove_file(&p).map_err(io_err(&p))?;
                deleted += 1;
            }
        }
        Ok(deleted)
    }

    /// Rows of `episodes.csv` reported by actor `id` (0 without the file): the
    /// episodes that id finished in the run, as far as the learner got them.
    pub fn episodes_of_actor(&self, id: u32) -> u64 {
        let Ok(text) = std::fs::read_to_string(self.episodes_csv_path()) else { return 0 };
        let mut lines = text.lines();
        let Some(col) = lines.next().and_then(|h| h.split(',').position(|c| c == "actor")) else { return 0 };
        let id = id.to_string();
        lines.filter(|l| l.split(',').nth(col) == Some(id.as_str())).count() as u64
    }

    /// Where the run stands, from its files: the last row of `episodes.csv` (env step,
    /// episode count, sliding-50 success rate) and `checkpoints/latest`. `None` when
    /// no episode has been written yet or the file is not one of the learner's.
    pub fn summary(&self) -> Option<RunSummary> {
        let text = std::fs::read_to_string(self.episodes_csv_path()).ok()?;
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next()?.split(',').collect();
        let col = |name: &str| header.iter().position(|h| *h == name);
        let (step, episode, rate) = (col("env_step")?, col("episode")?, col("success_rate_50")?);
        let last: Vec<&str> = lines.rfind(|l| !l.trim().is_empty())?.split(',').collect();
        Some(RunSummary {
            env_steps: last.get(step)?.parse().ok()?,
            episodes: last.get(episode)?.parse().ok()?,
            success_rate_50: last.get(rate)?.parse().ok()?,
            checkpoint: self.latest_checkpoint().ok().flatten().map(|(_, p)| p),
        })
    }
}

/// The headline of a run (see [`RunDir::summary`]).
#[derive(Debug, Clone, PartialEq)]
pub struct RunSummary {
    pub env_steps: u64,
    pub episodes: u64,
    /// Successes over the last 50 episodes, 0..=1.
    pub success_rate_50: f64,
    pub checkpoint: Option<PathBuf>,
}

impl std::fmt::Display for RunSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} episodes (the last ended at env step {}), success {:.0} % over the last 50",
            self.episodes,
            self.env_steps,
            100.0 * self.success_rate_50
        )?;
        match &self.checkpoint {
            Some(p) => write!(f, ", final checkpoint {}", p.display()),
            None => write!(f, ", no checkpoint"),
        }
    }
}

fn validate_name(name: &str) -> Result<(), RunDirError> {
    let ok = !name.is_empty()
        && !name.starts_with('.')
        && name.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if ok { Ok(()) } else { Err(RunDirError::BadName { name: name.to_owned() }) }
}

/// `YYYYmmdd-HHMMSS` in UTC.
pub fn default_run_name(now: SystemTime) -> String {
    let secs = now.duration_since(UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    let (days, rem) = (secs / 86_400, secs % 86_400);
    let (y, m, d) = civil_from_days(days as i64);
    format!("{y:04}{m:02}{d:02}-{:02}{:02}{:02}", rem / 3600, rem % 3600 / 60, rem % 60)
}

/// Days since 1970-01-01 → (year, month, day), proleptic Gregorian (H. Hinnant's
/// `civil_from_days`).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + (m <= 2) as i64;
    (y, m, d)
}

/// Writes `bytes` to `path` so that readers see the old content or the new, never a
/// mix: a temp file in the same folder, fsync, rename over `path`, fsync the folder.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().ok_or_else(|| std::io::Error::other("path has no file name"))?;
    // Unique per process and call, so concurrent writers never share a temp file.
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = dir.join(format!(".{}.tmp-{}-{n}", name.to_string_lossy(), std::process::id()));
    let result = (|| {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)?;
        // The rename itself is durable only once the folder is synced.
        File::open(dir)?.sync_all()
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// An append-only CSV file with a fixed header.
#[derive(Debug)]
pub struct CsvWriter {
    out: BufWriter<File>,
    path: PathBuf,
    columns: usize,
    line: String,
    last_flush: Instant,
}

impl CsvWriter {
    /// Longest time a written row waits in the buffer.
    pub const FLUSH_EVERY: Duration = Duration::from_secs(1);

    /// Opens `path` for appending: writes `header` into a new or empty file; checks
    /// it against an existing file's first line, dropping a torn last line.
    pub fn open(path: &Path, header: &[&str]) -> Result<Self, RunDirError> {
        let err = io_err(path);
        let mut file = OpenOptions::new().create(true).read(true).append(true).open(path).map_err(err)?;
        let expected = header.iter().map(|h| escape(h)).collect::<Vec<_>>().join(",");
        let mut existing = String::new();
        file.read_to_string(&mut existing).map_err(io_err(path))?;
        if existing.is_empty() {
            file.write_all(format!("{expected}\n").as_bytes()).map_err(io_err(path))?;
        } else {
            let found = existing.lines().next().unwrap_or("");
            if found != expected {
                return Err(RunDirError::HeaderMismatch {
                    path: path.to_owned(),
                    found: found.to_owned(),
                    expected,
                });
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
            columns: header.len(),
            line: String::with_capacity(256),
            last_flush: Instant::now(),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends one row (as many fields as the header). Fields containing `,`, `"` or
    /// line breaks are quoted.
    pub fn write_row(&mut self, fields: &[&dyn Display]) -> Result<(), RunDirError> {
        if fields.len() != self.columns {
            return Err(RunDirError::RowWidth {
                path: self.path.clone(),
                found: fields.len(),
                expected: self.columns,
            });
        }
        self.line.clear();
        for (i, f) in fields.iter().enumerate() {
            if i > 0 {
                self.line.push(',');
            }
            let start = self.line.len();
            use std::fmt::Write as _;
            let _ = write!(self.line, "{f}");
            if self.line[start..].contains([',', '"', '\n', '\r']) {
                let field = self.line.split_off(start);
                self.line.push_str(&escape(&field));
            }
        }
        self.line.push('\n');
        // One write_all per row: BufWriter either buffers it whole or writes it whole.
        self.out.write_all(self.line.as_bytes()).map_err(io_err(&self.path))?;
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

impl Drop for CsvWriter {
    fn drop(&mut self) {
        let _ = self.out.flush();
    }
}

fn escape(field: &str) -> String {
    if field.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", field.replace('"', "\"\""))
    } else {
        field.to_owned()
    }
}

/// `episodes.csv` with typed rows.
#[derive(Debug)]
pub struct EpisodeWriter(pub CsvWriter);

impl EpisodeWriter {
    pub fn write(&mut self, row: &EpisodeRow) -> Result<(), RunDirError> {
        self.0.write_row(&[
            &row.env_step,
            &row.actor,
            &row.episode,
            &row.episode_return,
            &row.length,
            &row.outcome,
            &format_args!("{:.4}", row.success_rate_50),
            &row.policy_version,
            &format_args!("{:.3}", row.wall_time_s),
        ])
    }

    pub fn flush(&mut self) -> Result<(), RunDirError> {
        self.0.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(tag: &str) -> PathBuf {
        let p = std::env::temp_dir().join(format!("roam-rundir-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        p
    }

    #[test]
    fn summary_from_the_last_episode_row_and_latest() {
        let base = tmp("summary");
        let run = RunDir::create(&base, Some("s")).unwrap();
        assert_eq!(run.summary(), None, "no episodes.csv yet");
        std::fs::write(
            run.episodes_csv_path(),
            "env_step,actor,episode,return,length,outcome,success_rate_50,policy_version,wall_time_s\n\
             187,0,1,-116.1,187,collision,0.0000,0,0.001\n\
             300032,1,2951,95.2,88,success,0.9200,11838,310.2\n",
        )
        .unwrap();
        std::fs::write(run.checkpoint_path(11838), b"").unwrap();
        run.set_latest(11838).unwrap();
        let s = run.summary().unwrap();
        assert_eq!((s.env_steps, s.episodes, s.success_rate_50), (300_032, 2951, 0.92));
        assert_eq!((run.episodes_of_actor(0), run.episodes_of_actor(1), run.episodes_of_actor(2)), (1, 1, 0));
        assert_eq!(s.checkpoint, Some(run.checkpoint_path(11838)));
        let text = s.to_string();
        assert!(
            text.starts_with(
                "2951 episodes (the last ended at env step 300032), success 92 % over the last 50"
            ),
            "{text}"
        );
        std::fs::remove_dir_all(&base).unwrap();
    }

    #[test]
    fn timestamp_names() {
        assert_eq!(default_run_name(UNIX_EPOCH), "19700101-000000");
        // 2026-12-12 13:05:01 UTC = 1797080701 s.
        assert_eq!(default_run_name(UNIX_EPOCH + Duration::from_secs(1_797_080_701)), "20261212-130501");
        // Leap day.
        assert_eq!(default_run_name(UNIX_EPOCH + Duration::from_secs(951_782_400)), "20000229-000000");
    }

    #[test]
    fn layout_names_and_collisions() {
        let base = tmp("layout");
        let a = RunDir::create(&base, None).unwrap();
        let b = RunDir::create(&base, None).unwrap();
        assert_ne!(a.path(), b.path(), "two runs in one second get distinct folders");
        assert!(a.checkpoints_dir().is_dir() && a.plots_dir().is_dir());
        let named = RunDir::create(&base, Some("exp-1")).unwrap();
        assert_eq!(named.path(), base.join("exp-1"));
        assert!(matches!(RunDir::create(&base, Some("exp-1")), Err(RunDirError::Exists { .. })));
        for bad in ["", "../x", ".hidden", "a/b", "a b"] {
            assert!(matches!(RunDir::create(&base, Some(bad)), Err(RunDirError::BadName { .. })), "{bad:?}");
        }
        // --run-dir: creates, then reopens the same run; refuses a foreign folder.
        let exact = base.join("exact");
        RunDir::create_or_open(&exact).unwrap();
        RunDir::create_or_open(&exact).unwrap();
        let foreign = base.join("foreign");
        std::fs::create_dir_all(&foreign).unwrap();
        std::fs::write(foreign.join("x"), "x").unwrap();
        assert!(matches!(RunDir::create_or_open(&foreign), Err(RunDirError::Exists { .. })));
        assert!(matches!(RunDir::open(&foreign), Err(RunDirError::NotARunDir { .. })));
        std::fs::remove_dir_all(&base).unwrap();
    }

    #[test]
    fn csv_append_resume_quote_and_torn_line() {
        let base = tmp("csv");
        let run = RunDir::create(&base, Some("r")).unwrap();
        {
            let mut w = run.episodes_writer().unwrap();
            w.write(&EpisodeRow {
                env_step: 10,
                actor: 0,
                episode: 1,
                episode_return: 1.5,
                length: 10,
                outcome: "success".into(),
                success_rate_50: 1.0,
                policy_version: 2,
                wall_time_s: 0.25,
            })
            .unwrap();
        }
        // A crash mid-row.
        let path = run.episodes_csv_path();
        let mut f = OpenOptions::new().append(true).open(&path).unwrap();
        f.write_all(b"20,1,-3").unwrap();
        drop(f);
        {
            let mut w = run.episodes_writer().unwrap();
            w.write(&EpisodeRow {
                env_step: 30,
                actor: 1,
                episode: 1,
                episode_return: -2.0,
                length: 20,
                outcome: "a,\"b\"".into(),
                success_rate_50: 0.0,
                policy_version: 3,
                wall_time_s: 1.0,
            })
            .unwrap();
            assert!(matches!(w.0.write_row(&[&1]), Err(RunDirError::RowWidth { found: 1, expected: 9, .. })));
        }
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(
            text,
            "env_step,actor,episode,return,length,outcome,success_rate_50,policy_version,wall_time_s\n\
             10,0,1,1.5,10,success,1.0000,2,0.250\n\
             30,1,1,-2,20,\"a,\"\"b\"\"\",0.0000,3,1.000\n"
        );
        let e = run.learner_writer(&["update", "critic_loss"]).unwrap();
        drop(e);
        let e = run.learner_writer(&["update", "actor_loss"]).unwrap_err();
        assert!(e.to_string().contains("learner.csv") && e.to_string().contains("critic_loss"), "{e}");
        std::fs::remove_dir_all(&base).unwrap();
    }

    #[test]
    fn flushes_within_the_interval() {
        let base = tmp("flush");
        let run = RunDir::create(&base, Some("r")).unwrap();
        let mut w = run.learner_writer(&["update"]).unwrap();
        w.write_row(&[&1]).unwrap();
        w.flush().unwrap();
        assert_eq!(std::fs::read_to_string(run.learner_csv_path()).unwrap(), "update\n1\n");
        std::fs::remove_dir_all(&base).unwrap();
    }

    #[test]
    fn config_latest_pointer_and_pruning() {
        let base = tmp("ckpt");
        let run = RunDir::create(&base, Some("r")).unwrap();
        run.write_config("[run]\nname = \"r\"\n").unwrap();
        assert_eq!(std::fs::read_to_string(run.config_path()).unwrap(), "[run]\nname = \"r\"\n");
        assert!(run.latest_checkpoint().unwrap().is_none());
        for v in [100, 200, 300] {
            atomic_write(&run.checkpoint_path(v), b"weights").unwrap();
            run.set_latest(v).unwrap();
        }
        assert_eq!(run.latest_checkpoint().unwrap(), Some((300, run.checkpoint_path(300))));
        assert_eq!(run.prune_checkpoints(2).unwrap(), 1);
        assert!(!run.checkpoint_path(100).exists() && run.checkpoint_path(200).exists());
        // No temp files left behind.
        let names: Vec<_> =
            std::fs::read_dir(run.checkpoints_dir()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 3, "{names:?}");
        // A dangling or garbled pointer is a clear error.
        std::fs::remove_file(run.checkpoint_path(300)).unwrap();
        let e = run.latest_checkpoint().unwrap_err();
        assert!(e.to_string().contains("does not exist"), "{e}");
        atomic_write(&run.checkpoints_dir().join("latest"), b"junk").unwrap();
        assert!(run.latest_checkpoint().unwrap_err().to_string().contains("junk"));
        std::fs::remove_dir_all(&base).unwrap();
    }
}
