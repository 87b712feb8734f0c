//! [`RunDir`]: where a run's files are, creating and opening the folder, and the
//! writers of its CSV files and role logs. Checkpoints, the replay snapshot, the
//! config snapshot and the summary have their own modules (`impl RunDir` there).

use crate::csv_file::{CsvWriter, OpenMode};
use crate::error::{RunDirError, io_err};
use crate::name::{default_run_name, validate_name};
use crate::rows::{EpisodeRow, EvalRow, LearnerRow};
use crate::tensorboard::RunEvents;
use std::fs::{File, OpenOptions};
use std::path::{Path, PathBuf};
use std::time::SystemTime;

/// A run directory (see the crate docs for its layout).
#[derive(Debug, Clone)]
pub struct RunDir {
    root: PathBuf,
    /// The NMF basis every checkpoint carries (`env.reduction = "nmf"`, `nmf_basis.rs`).
    pub(crate) nmf_basis: Option<std::sync::Arc<roam_rl::nmf::NmfBasis>>,
}

impl RunDir {
    /// Creates `base/<name>` (or `base/<UTC timestamp>` without a name) with its
    /// subfolders. A given name must not exist yet; a default one gets `-2`, `-3`, …
    /// appended when two runs start within one second.
    pub fn create(base: &Path, name: Option<&str>) -> Result<Self, RunDirError> {
        std::fs::create_dir_all(base).map_err(io_err(base))?;
        let root = match name {
            Some(name) => {
                validate_name("run name", name)?;
                let root = base.join(name);
                match std::fs::create_dir(&root) {
                    Ok(()) => root,
                    Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                        return Err(RunDirError::Exists { path: root });
                    }
                    Err(e) => return Err(io_err(&root)(e)),
                }
            }
            None => create_numbered(base, &default_run_name(SystemTime::now()))?,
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
        Ok(Self { root: path.to_owned(), nmf_basis: None })
    }

    fn create_layout(root: PathBuf) -> Result<Self, RunDirError> {
        for sub in ["checkpoints", "plots", "logs"] {
            let p = root.join(sub);
            std::fs::create_dir_all(&p).map_err(io_err(&p))?;
        }
        Ok(Self { root, nmf_basis: None })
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
    pub fn eval_csv_path(&self) -> PathBuf {
        self.root.join("eval.csv")
    }
    pub fn checkpoints_dir(&self) -> PathBuf {
        self.root.join("checkpoints")
    }
    pub fn plots_dir(&self) -> PathBuf {
        self.root.join("plots")
    }
    pub fn logs_dir(&self) -> PathBuf {
        self.root.join("logs")
    }

    /// `logs/<role>.log`, where `up` sends a child's stdout and stderr (`role`: a
    /// child's name such as `learner`, `inference`, `actor-0`).
    pub fn log_path(&self, role: &str) -> Result<PathBuf, RunDirError> {
        validate_name("role name", role)?;
        Ok(self.logs_dir().join(format!("{role}.log")))
    }

    /// `logs/<role>.log` opened for appending (a restarted child continues the same
    /// file); clone the handle for both stdout and stderr.
    pub fn open_log(&self, role: &str) -> Result<File, RunDirError> {
        let path = self.log_path(role)?;
        let dir = self.logs_dir();
        std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
        OpenOptions::new().create(true).append(true).open(&path).map_err(io_err(&path))
    }

    /// `episodes.csv` with typed rows.
    pub fn episodes_writer(&self, mode: OpenMode) -> Result<CsvWriter<EpisodeRow>, RunDirError> {
        CsvWriter::open(&self.episodes_csv_path(), mode)
    }

    /// `learner.csv` with typed rows (the same columns for `train` and `up`).
    pub fn learner_writer(&self, mode: OpenMode) -> Result<CsvWriter<LearnerRow>, RunDirError> {
        CsvWriter::open(&self.learner_csv_path(), mode)
    }

    /// The TensorBoard event file (`tensorboard --logdir runs/`).
    pub fn events_path(&self) -> PathBuf {
        self.root.join(crate::tensorboard::EVENTS_FILE)
    }

    /// The TensorBoard scalars of the rows written to `episodes.csv` and `learner.csv`.
    pub fn events_writer(&self, mode: OpenMode) -> Result<RunEvents, RunDirError> {
        RunEvents::open(&self.events_path(), mode)
    }

    /// `eval.csv` with typed rows.
    pub fn eval_writer(&self, mode: OpenMode) -> Result<CsvWriter<EvalRow>, RunDirError> {
        CsvWriter::open(&self.eval_csv_path(), mode)
    }
}

/// `base/stem`, else `base/stem-2`, `base/stem-3`, … (the first that is free).
fn create_numbered(base: &Path, stem: &str) -> Result<PathBuf, RunDirError> {
    let mut n = 1;
    loop {
        let candidate = if n == 1 { base.join(stem) } else { base.join(format!("{stem}-{n}")) };
        match std::fs::create_dir(&candidate) {
            Ok(()) => return Ok(candidate),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => n += 1,
            Err(e) => return Err(io_err(&candidate)(e)),
        }
    }
}
