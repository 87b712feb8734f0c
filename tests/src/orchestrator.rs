//! Running the real `orchestrator` binary from a test: where it is, a command with
//! the test environment's noise removed, and reading what a run printed (its JSON
//! last line, or the error a bad argument gives).
//!
//! Where the binary is: Cargo gives `CARGO_BIN_EXE_orchestrator` only to the
//! orchestrator package's own integration tests. Tests elsewhere find it next to
//! their own executable in the target folder (`target/<profile>/orchestrator`), where
//! `cargo test --workspace` builds it because the orchestrator package has
//! integration tests; `ROAM_ORCHESTRATOR_BIN` overrides the path. On its own, `cargo
//! test -p roam-tests` needs `cargo build --release -p roam-orchestrator` first.

use std::path::PathBuf;
use std::process::{Command, Output};

/// The `orchestrator` binary of this build (see the module docs).
pub fn orchestrator_bin() -> PathBuf {
    if let Some(p) = std::env::var_os("ROAM_ORCHESTRATOR_BIN") {
        return PathBuf::from(p);
    }
    // target/<profile>/deps/<test>-<hash> → target/<profile>/orchestrator
    let exe = std::env::current_exe().expect("path of the test executable");
    let profile_dir = exe.parent().and_then(|deps| deps.parent()).expect("test executable inside target/");
    let bin = profile_dir.join("orchestrator");
    assert!(
        bin.is_file(),
        "{} does not exist: build it first (`cargo build --release -p roam-orchestrator`; \
         `cargo test --workspace --release` does) or set ROAM_ORCHESTRATOR_BIN",
        bin.display()
    );
    bin
}

/// A command running the orchestrator binary, with no `RUST_BACKTRACE` inherited
/// (a backtrace would change the stderr that tests read).
pub fn orchestrator_command() -> Command {
    let mut cmd = Command::new(orchestrator_bin());
    cmd.env_remove("RUST_BACKTRACE");
    cmd
}

/// Runs `orchestrator <args>` to its end and returns what it printed.
pub fn orchestrator(args: &[&str]) -> Output {
    orchestrator_command().args(args).output().expect("the orchestrator binary starts")
}

/// The JSON object on the last stdout line of a run that must have succeeded;
/// `what` names the run in the failure message (which shows its stderr).
pub fn last_json(what: &str, out: Output) -> serde_json::Value {
    assert!(out.status.success(), "{what}: {}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8(out.stdout).expect("stdout is UTF-8");
    let last = stdout.lines().last().unwrap_or_else(|| panic!("{what}: nothing on stdout"));
    serde_json::from_str(last).unwrap_or_else(|e| panic!("{what}: last line {last:?} is not JSON: {e}"))
}

/// Asserts that a run failed and that its stderr contains `needle` (the message
/// naming the bad argument or setting).
pub fn assert_fails_with(out: &Output, needle: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "expected a failure naming {needle:?}; it succeeded:\n{stderr}");
    assert!(stderr.contains(needle), "expected {needle:?} in stderr:\n{stderr}");
}
