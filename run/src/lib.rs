//! Everything a run keeps on disk, in one place (docs/architecture.md, "roam-run"):
//!
//! ```text
//! runs/<name>/            <name> defaults to the UTC start time, 20261212-130501
//!   config.toml           the resolved configuration (a format header, then TOML)
//!   episodes.csv          one EpisodeRow per finished episode
//!   learner.csv           one LearnerRow per logging interval (train, up, experiments)
//!   eval.csv              one EvalRow per evaluation (train)
//!   lock                  the live run's PID, flock-ed while it runs (one run per directory)
//!   checkpoints/<version>.safetensors   agent state + CheckpointMeta
//!   checkpoints/latest    the newest checkpoint's file name
//!   checkpoints/replay/   the replay, saved incrementally: segments + one manifest per checkpoint
//!   checkpoints/replay.safetensors      the whole-replay snapshot of older runs (still read)
//!   logs/<role>.log       each role's log (up redirects its children here)
//!   plots/                figures drawn from the CSVs
//!   events.out.tfevents.roam  TensorBoard scalars of the same rows (`tensorboard`)
//!   tls/                  the run CA and certificates of `tls.generate` (0700, files 0600)
//! ```
//!
//! Only this crate writes into a run directory. Files that must never be seen
//! half-written (checkpoints, replay, `latest`, the config) go through the one
//! atomic writer, [`atomic_write`]; the CSV files are append-only with typed rows
//! ([`CsvWriter`], [`read_rows`]). The checkpoint metadata schema and its version
//! rules are in [`meta`] and docs/checkpoints.md.

mod atomic;
mod checkpoints;
mod config_snapshot;
mod csv_file;
mod csv_truncate;
mod disk_use;
mod error;
mod layout;
mod lock;
pub mod meta;
mod name;
mod nmf_basis;
mod replay;
mod replay_store;
mod rows;
mod summary;
pub mod tensorboard;
mod tls_dir;

pub use atomic::{BEFORE_RENAME, FAILPOINT_ENV, atomic_write, is_temp_file};
pub use config_snapshot::{CONFIG_FORMAT_VERSION, config_format_version};
pub use csv_file::{CsvWriter, OpenMode, Row, read_rows};
pub use csv_truncate::truncate_rows;
pub use disk_use::{DiskUse, LOG_ALLOWANCE_BYTES};
pub use error::RunDirError;
pub use layout::RunDir;
pub use lock::{LOCK_FILE, LOCK_HOLDER_ENV, LockHold, RunLock};
pub use meta::{
    ActionMapping, CheckpointMeta, EnvSettings, LearnerCounters, NetworkMeta, NmfEncoderMeta,
    ObservationLayout, ReplayMeta,
};
pub use name::default_run_name;
pub use nmf_basis::NMF_BASIS_FILE;
pub use replay::{ReplayMatch, replay_snapshot_bytes};
pub use replay_store::{REPLAY_MANIFEST_FORMAT, ReplayManifest, Segment, SegmentRef};
pub use rows::{EpisodeRow, EvalRow, LearnerRow};
pub use summary::RunSummary;
