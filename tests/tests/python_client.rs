//! roam from another language, with the Python of `requirements-test.txt` (the
//! `.venv` the README's test command makes; a missing one fails these tests):
//!
//! - `proto/roam.proto` compiles with the reference compiler, protoc from
//!   grpcio-tools, to Python messages and gRPC stubs;
//! - a Python client built only from those stubs (`tests/python/learner_client.py`)
//!   talks to a real learner started on its own with a bearer token: its pushed
//!   batches come back counted in the `PushSummary` and reach the replay, the first
//!   `Weights` message carries the actor network of the configured shape, and a
//!   wrong token is refused with UNAUTHENTICATED on both calls.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use roam_tests::{
    Reaper, alive, logged_addr, orchestrator_bin, protoc_python, python_command, scrape_with, scratch,
    signal, tempdir, wait_until, workspace_root,
};

const LIMIT: Duration = Duration::from_secs(120);
const TOKEN: &str = "python-client-test-token";
/// The default reduced state: 20 laser bins + goal distance, bearing, v, ω.
const OBS_DIM: usize = 24;
const ACT_DIM: usize = 2;
const HIDDEN: [usize; 2] = [16, 16];
/// What `learner_client.py` pushes: `BATCHES` batches of `COUNT`, one episode each.
const BATCHES: u64 = 3;
const COUNT: u64 = 8;

/// Compiles roam.proto into `out`, failing with protoc's own message.
fn compile_stubs(out: &Path) {
    let o = protoc_python(out);
    assert!(
        o.status.success(),
        "protoc (grpcio-tools) refuses proto/roam.proto ({}):\n{}{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn roam_proto_compiles_with_protoc_from_grpcio_tools() {
    let out = tempdir("protoc");
    compile_stubs(out.path());
    for file in ["roam_pb2.py", "roam_pb2_grpc.py"] {
        assert!(out.path().join(file).is_file(), "protoc wrote no {file}");
    }
}

/// A learner started on its own (no `up`), with `TOKEN` as the run's token and
/// every address on port 0; its gRPC and metrics ports as it logged them.
struct Learner {
    child: Child,
    grpc: u16,
    metrics: u16,
    log: String,
    _reaper: Reaper,
}

fn start_learner(run_dir: &Path) -> Learner {
    std::fs::create_dir_all(run_dir).unwrap();
    let log = run_dir.with_extension("log");
    let hidden = format!("network.hidden=[{},{}]", HIDDEN[0], HIDDEN[1]);
    let mut cmd = Command::new(orchestrator_bin());
    cmd.args(["learner", "--run-dir"]).arg(run_dir).args(["--metrics-addr", "127.0.0.1:0"]);
    for s in ["env.scene=1", "run.seed=7", "transport.learner_addr=127.0.0.1:0", &hidden] {
        cmd.args(["--set", s]);
    }
    cmd.env_remove("ROAM_TOKEN_FILE").env("ROAM_TOKEN", TOKEN);
    let mut child = cmd
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .expect("orchestrator learner starts");
    let reaper = Reaper(vec![child.id()]);
    let mut bound =
        |marker: &str| logged_addr(&mut child, &log, marker, LIMIT).unwrap_or_else(|e| panic!("{e}"));
    let metrics = bound("metrics on http://").port();
    let grpc = bound("learner gRPC on ").port();
    Learner { child, grpc, metrics, log: log.display().to_string(), _reaper: reaper }
}

/// Runs the Python client against `port`; the JSON object it printed.
fn run_client(stubs: &Path, port: u16) -> serde_json::Value {
    let script = workspace_root().join("tests/python/learner_client.py");
    let out = python_command()
        .arg(&script)
        .arg(stubs)
        .arg(format!("127.0.0.1:{port}"))
        .args([TOKEN, &OBS_DIM.to_string(), &ACT_DIM.to_string()])
        .output()
        .expect("the Python client starts");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{} failed ({}):\n{stdout}{}", script.display(), out.status, {
        String::from_utf8_lossy(&out.stderr)
    });
    let last = stdout.lines().last().unwrap_or_default();
    serde_json::from_str(last).unwrap_or_else(|e| panic!("the client printed {last:?}, not JSON: {e}"))
}

/// Parameters of the actor MLP `OBS_DIM → HIDDEN → ACT_DIM` (weights and biases).
fn actor_params() -> u64 {
    let widths: Vec<usize> = [OBS_DIM].into_iter().chain(HIDDEN).chain([ACT_DIM]).collect();
    widths.windows(2).map(|w| (w[0] * w[1] + w[1]) as u64).sum()
}

#[test]
fn a_python_client_pushes_transitions_and_reads_weights_with_the_token() {
    let stubs = tempdir("python-stubs");
    compile_stubs(stubs.path());
    let run_dir = scratch("python-client");
    let learner = start_learner(&run_dir);
    let report = run_client(stubs.path(), learner.grpc);
    let log = std::fs::read_to_string(&learner.log).unwrap_or_default();

    for call in ["push", "weights"] {
        assert_eq!(
            report["wrong_token"][call], "UNAUTHENTICATED",
            "{call} with a wrong token: {report}\n{log}"
        );
    }
    let push = &report["push"];
    for (field, want) in
        [("batches", BATCHES), ("transitions", BATCHES * COUNT), ("episodes", BATCHES), ("rejected", 0)]
    {
        assert_eq!(push[field].as_u64(), Some(want), "PushSummary.{field}: {report}\n{log}");
    }
    let w = &report["weights"];
    assert!(w["version"].as_u64().is_some_and(|v| v >= 1), "a published version: {report}");
    let n = actor_params();
    let want = serde_json::json!([{ "name": "actor", "shape": [n], "len": n, "finite": true }]);
    assert_eq!(w["tensors"], want, "the actor network {OBS_DIM}→{HIDDEN:?}→{ACT_DIM}: {report}");

    // The pushed transitions reached the replay (the ingest runs behind the answer).
    let token = roam_telemetry::Token::parse(TOKEN, "test").unwrap();
    let url = format!("http://127.0.0.1:{}/metrics", learner.metrics);
    let replay = || scrape_with(&url, Some(&token)).ok().and_then(|s| s.get("roam_replay_size", &[]));
    let all_in = wait_until(Duration::from_secs(30), || replay() == Some((BATCHES * COUNT) as f64));
    assert!(all_in, "replay holds the {} pushed transitions, has {:?}\n{log}", BATCHES * COUNT, replay());

    let pid = learner.child.id();
    signal(pid, libc::SIGTERM);
    assert!(wait_until(LIMIT, || !alive(pid)), "the learner exits on SIGTERM\n{log}");
}
