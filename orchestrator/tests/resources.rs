//! The configuration checked against the machine at the start: a replay or
//! networks larger than the available memory, a run directory that cannot fit on
//! its disk, and a `replay.min_size` no run could reach are refused by `train`, `up`
//! and the learner role with a non-zero exit whose message names the key — never an
//! allocation abort, a run that trains for hours first, or a run that "completes"
//! with 0 updates.

use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use roam_tests::{Reaper, alive, assert_fails_with, orchestrator, orchestrator_bin, scratch};

/// A small, fast training setup (pendulum, tiny networks).
const SMALL: [&str; 8] = [
    "--env",
    "pendulum",
    "--set",
    "network.hidden=[16,16]",
    "--set",
    "run.eval_episodes=1",
    "--set",
    "replay.min_size=100",
];

fn train(steps: &str, set: &[&str]) -> Output {
    let dir = scratch("res-train");
    let mut args = vec!["train", "--steps", steps, "--run-dir", dir.to_str().unwrap()];
    args.extend_from_slice(&SMALL);
    for s in set {
        args.extend_from_slice(&["--set", s]);
    }
    orchestrator(&args)
}

/// `orchestrator up` with `set`, every port chosen by `up`; must exit within 60 s
/// (it is killed, and the test fails, otherwise).
fn up(set: &[&str]) -> Output {
    let dir = scratch("res-up");
    let mut cmd = Command::new(orchestrator_bin());
    cmd.args(["up", "--actors", "1", "--run-dir"]).arg(&*dir);
    for s in [
        "metrics.addr=127.0.0.1:0",
        "metrics.learner_addr=127.0.0.1:0",
        "metrics.inference_addr=127.0.0.1:0",
        "metrics.actor_base_port=0",
        "transport.learner_addr=127.0.0.1:0",
        "transport.inference_addr=127.0.0.1:0",
        "up.restart_backoff_ms=50",
    ]
    .iter()
    .chain(set)
    {
        cmd.args(["--set", s]);
    }
    let child = cmd.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let _reaper = Reaper(vec![child.id()]);
    let start = Instant::now();
    while alive(child.id()) && start.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(!alive(child.id()), "up did not refuse {set:?} within 60 s");
    child.wait_with_output().unwrap()
}

#[test]
fn a_replay_or_networks_beyond_memory_are_refused_naming_the_key() {
    let out = train("300", &["replay.capacity=1000000000000"]);
    assert_fails_with(&out, "`replay.capacity` = 1000000000000");
    assert_fails_with(&out, "available");
    let out = train("300", &["network.hidden=[100000, 100000]"]);
    assert_fails_with(&out, "`network.hidden` = [100000, 100000]");
    let out = up(&["replay.capacity=1000000000000"]);
    assert_fails_with(&out, "`replay.capacity` = 1000000000000");
    // The learner role on its own, before it allocates anything.
    let dir = scratch("res-learner");
    let out = orchestrator(&[
        "learner",
        "--run-dir",
        dir.to_str().unwrap(),
        "--metrics-addr",
        "127.0.0.1:0",
        "--set",
        "transport.learner_addr=127.0.0.1:0",
        "--set",
        "network.hidden=[100000, 100000]",
    ]);
    assert_fails_with(&out, "`network.hidden` = [100000, 100000]");
}

#[test]
fn a_run_directory_that_cannot_fit_on_its_disk_is_refused() {
    // 1000 checkpoints of ~0.8 GB networks: far beyond any test machine's free disk.
    let out = up(&["learner.keep_checkpoints=1000", "network.hidden=[4000, 4000]"]);
    assert_fails_with(&out, "`learner.keep_checkpoints` = 1000");
    assert_fails_with(&out, "free");
}

#[test]
fn a_min_size_no_run_can_reach_is_a_config_error() {
    let out = train("2000", &["replay.capacity=1000", "replay.min_size=1500"]);
    assert_fails_with(&out, "`replay.min_size` = 1500");
    assert_fails_with(&out, "replay.capacity = 1000");
    // min_size above a 300-step run: no update would ever run.
    let out = train("300", &["replay.min_size=1000"]);
    assert_fails_with(&out, "`replay.min_size` = 1000");
    assert_fails_with(&out, "run.steps = 300");
}
