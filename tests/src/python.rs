//! The Python that tests use to check roam from another language (the reference
//! protobuf compiler, a Python gRPC client): the virtualenv `.venv` at the
//! workspace root, which the README's test command creates and fills from the one
//! pinned `requirements-test.txt`, or the interpreter named by `ROAM_TEST_PYTHON`.
//! A missing interpreter fails the test with what to run, never a silent skip.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The README's test command, quoted by the failure messages (`.ci/run` runs it).
pub const TEST_COMMAND: &str = "python3 -m venv .venv && .venv/bin/pip install -q -r requirements-test.txt \
                                && cargo test --workspace --release \
                                && .venv/bin/maturin develop --release -m python/Cargo.toml \
                                && .venv/bin/python -m pytest -q python/tests";

/// The workspace root (this test kit lives in its `tests/` folder).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ has a parent folder").to_path_buf()
}

/// The tests' Python: `$ROAM_TEST_PYTHON`, else `<workspace>/.venv/bin/python`.
/// Panics, naming the path and the command that installs it, when it is missing.
pub fn python() -> PathBuf {
    let (path, from) = match std::env::var_os("ROAM_TEST_PYTHON") {
        Some(p) => (PathBuf::from(p), "ROAM_TEST_PYTHON"),
        None => (workspace_root().join(".venv/bin/python"), "the tests' virtualenv"),
    };
    assert!(
        path.is_file(),
        "{} ({from}) does not exist: run the README's test command in {} to create the \
         virtualenv with requirements-test.txt:\n  {TEST_COMMAND}\nor point ROAM_TEST_PYTHON \
         at a Python that has those packages",
        path.display(),
        workspace_root().display(),
    );
    path
}

/// A command running the tests' Python with no `PYTHONPATH` inherited and no
/// `__pycache__` written into the checkout.
pub fn python_command() -> Command {
    let mut cmd = Command::new(python());
    cmd.env_remove("PYTHONPATH").env("PYTHONDONTWRITEBYTECODE", "1");
    cmd
}

/// Compiles `proto/roam.proto` with protoc from grpcio-tools into `out` (Python
/// messages `roam_pb2.py` and gRPC stubs `roam_pb2_grpc.py`); what protoc printed.
pub fn protoc_python(out: &Path) -> Output {
    let proto = workspace_root().join("proto");
    python_command()
        .args(["-m", "grpc_tools.protoc"])
        .arg(format!("--proto_path={}", proto.display()))
        .arg(format!("--python_out={}", out.display()))
        .arg(format!("--grpc_python_out={}", out.display()))
        .arg(proto.join("roam.proto"))
        .output()
        .unwrap_or_else(|e| panic!("starting {}: {e}", python().display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The command quoted above is the README's, and `.ci/run` runs it as its last line.
    #[test]
    fn the_test_command_is_the_readmes_and_what_ci_runs() {
        let read = |f: &str| std::fs::read_to_string(workspace_root().join(f)).unwrap();
        let readme = read("README.md");
        assert!(readme.lines().any(|l| l == TEST_COMMAND), "README.md gives no line {TEST_COMMAND:?}");
        let ci = read(".ci/run");
        assert_eq!(ci.lines().last(), Some(TEST_COMMAND), ".ci/run must end with the README's test command");
    }
}
