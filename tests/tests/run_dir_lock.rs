//! One run per run directory: while `orchestrator up` runs on a directory (here
//! with the stand-in roles of `roam-test-role`), a second `up --resume` on it and
//! a standalone `orchestrator learner` on it are refused, naming the PID of the
//! `up` that holds the directory's lock, and leave the directory as it was. Once
//! that `up` has exited, its lock file is stale and the directory resumes.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use roam_tests::{Reaper, alive, free_port, http_get, orchestrator_bin, scratch, wait_until};

const LIMIT: Duration = Duration::from_secs(60);

/// `up` with stand-in roles on `run_dir`, every port chosen by `up`; its stderr in `log`.
fn up(run_dir: &Path, metrics_port: u16, resume: bool, log: &Path) -> Child {
    let mut cmd = Command::new(orchestrator_bin());
    cmd.env("ROAM_ROLE_EXE", env!("CARGO_BIN_EXE_roam-test-role"))
        .env_remove("ROAM_TEST_ROLE_LEARNER")
        .args(["up", "--actors", "1", "--run-dir"])
        .arg(run_dir);
    if resume {
        cmd.arg("--resume");
    }
    for s in [
        format!("metrics.addr=127.0.0.1:{metrics_port}"),
        "metrics.learner_addr=127.0.0.1:0".into(),
        "metrics.inference_addr=127.0.0.1:0".into(),
        "metrics.actor_base_port=0".into(),
        "transport.learner_addr=127.0.0.1:0".into(),
        "transport.inference_addr=127.0.0.1:0".into(),
    ] {
        cmd.args(["--set", &s]);
    }
    cmd.stdout(Stdio::null()).stderr(std::fs::File::create(log).unwrap()).spawn().expect("up starts")
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_default()
}

/// Whether every role of the `up` serving `/status` on `port` is healthy.
fn all_healthy(port: u16) -> bool {
    let Ok((200, body)) = http_get(&format!("http://127.0.0.1:{port}/status")) else { return false };
    let s: serde_json::Value = serde_json::from_str(&body).expect("/status is JSON");
    ["learner", "inference", "actor"].iter().all(|r| s["roles"][r]["all_healthy"] == true)
}

/// Waits (bounded) for `child` to exit on its own; whether it succeeded.
fn exits(child: &mut Child, what: &str, log: &Path) -> bool {
    let pid = child.id();
    assert!(wait_until(LIMIT, || !alive(pid)), "{what} exits by itself\n{}", read(log));
    child.wait().unwrap().success()
}

#[test]
fn a_second_run_on_a_live_run_directory_is_refused_naming_the_holder() {
    let run_dir = scratch("lock");
    let log1 = run_dir.with_extension("1.log");
    let port = free_port();
    let mut first = up(&run_dir, port, false, &log1);
    let mut reaper = Reaper(vec![first.id()]);
    let healthy = || all_healthy(port);
    assert!(wait_until(LIMIT, healthy), "the first run is up\n{}", read(&log1));
    let config_before = read(&run_dir.join("config.toml"));
    let holder = first.id().to_string();

    // A second `up --resume` (other ports): refused before it touches anything.
    let log2 = run_dir.with_extension("2.log");
    let mut second = up(&run_dir, free_port(), true, &log2);
    reaper.0.push(second.id());
    assert!(!exits(&mut second, "the second up", &log2), "the second up fails\n{}", read(&log2));
    let err = read(&log2);
    assert!(err.contains("locked") && err.contains(&holder), "names the lock's holder {holder}:\n{err}");
    assert_eq!(read(&run_dir.join("config.toml")), config_before, "the second up left config.toml alone");

    // A standalone learner on the live directory: refused too.
    let log3 = run_dir.with_extension("3.log");
    let mut learner = Command::new(orchestrator_bin())
        .args(["learner", "--run-dir"])
        .arg(&*run_dir)
        .args(["--metrics-addr", "127.0.0.1:0", "--set", "transport.learner_addr=127.0.0.1:0"])
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log3).unwrap())
        .spawn()
        .unwrap();
    reaper.0.push(learner.id());
    assert!(!exits(&mut learner, "the standalone learner", &log3), "refused\n{}", read(&log3));
    let err = read(&log3);
    assert!(err.contains("locked") && err.contains(&holder), "names the lock's holder {holder}:\n{err}");
    assert!(alive(first.id()) && healthy(), "the first run goes on\n{}", read(&log1));

    // The first run ends; its lock file stays behind, stale: a resume is not blocked.
    roam_tests::signal(first.id(), libc::SIGTERM);
    assert!(exits(&mut first, "the first up", &log1), "{}", read(&log1));
    let log4 = run_dir.with_extension("4.log");
    let port4 = free_port();
    let mut again = up(&run_dir, port4, true, &log4);
    reaper.0.push(again.id());
    assert!(wait_until(LIMIT, || all_healthy(port4)), "the resumed run is up\n{}", read(&log4));
    roam_tests::signal(again.id(), libc::SIGTERM);
    assert!(exits(&mut again, "the resumed up", &log4), "{}", read(&log4));
}
