//! roam's test kit, the one home of test setup for every crate's tests: scratch
//! directories ([`scratch`], via `tempfile`), running the real `orchestrator`
//! binary ([`orchestrator`]), free ports and logged addresses, `GET` and `/metrics`
//! scrapes, read-only bind mounts and small tmpfs mounts ([`ReadOnly`], [`Tmpfs`])
//! for disk faults, checking from `/proc` that no process outlived a test, and the
//! tests' Python ([`python`]: the `.venv` of `requirements-test.txt`, with protoc
//! from grpcio-tools, and TensorBoard's readers holding a run's event file to its
//! CSVs: [`check_tensorboard_against_csvs`]), and every decoder of outside input fed
//! raw bytes ([`decoders`]: the property tests' and fuzz targets' one entry point).
//! The end-to-end tests that start whole `orchestrator up` runs
//! live in this package's `tests/`; the test-only stand-in roles are its binary
//! `roam-test-role`
//! (`src/bin/roam-test-role/`), found by its own tests through
//! `CARGO_BIN_EXE_roam-test-role`.
//!
//! Other crates take it as a dev-dependency. Cargo allows the dev-dependency
//! cycle this makes for the crates it depends on (telemetry, supervise): their
//! integration tests link the one ordinary build of the crate.

pub mod decoders;
pub mod fault_proxy;
mod mount;
pub mod multihost;
mod net;
pub mod netns;
mod orchestrator;
mod process;
mod python;
mod scratch;
mod tensorboard;

pub use mount::{ReadOnly, Tmpfs};
pub use net::{
    free_port, http_get, http_get_with, logged_addr, loopback_port_sets, scrape, scrape_with, status_json,
    wait_until,
};
pub use orchestrator::{assert_fails_with, last_json, orchestrator, orchestrator_bin, orchestrator_command};
pub use process::{Reaper, alive, children_of, signal, try_signal};
pub use python::{TEST_COMMAND, protoc_python, python, python_command, workspace_root};
pub use roam_telemetry::Samples;
pub use scratch::{Scratch, scratch, tempdir};
pub use tempfile::TempDir;
pub use tensorboard::{Scalars, check_tensorboard_against_csvs, tensorboard_scalars};
