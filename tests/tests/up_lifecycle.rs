//! `orchestrator up`'s process lifecycle with stand-in roles (`ROAM_ROLE_EXE` names
//! the test-only `roam-test-role`, which takes a role's arguments and serves
//! /healthz and /metrics like the real one): the aggregate /metrics and /status with
//! integer counts, restart of a kill -9'd actor counted in
//! `roam_process_restarts_total{role="actor"}`, each child's log file, SIGTERM leaving
//! no process behind, a clean learner exit ending the run with success, a learner
//! crash loop ending it with an error, and a port in use refused up front.
//!
//! The same lifecycle with the real roles, training for real, is in `up_service.rs`.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use roam_tests::{
    Reaper, alive, children_of, free_port, http_get, orchestrator_bin, scrape, scratch as tmp, signal,
    wait_until,
};

const LIMIT: Duration = Duration::from_secs(60);

/// `up` with stand-in roles on a free metrics port, every child port chosen by `up`
/// (port 0); `learner` = the stand-in learner's behaviour flags (`ROAM_TEST_ROLE_LEARNER`).
fn start_up(run_dir: &Path, metrics_port: u16, learner: &str, extra: &[&str]) -> Child {
    start_up_with(run_dir, metrics_port, &[("ROAM_TEST_ROLE_LEARNER", learner)], extra)
}

/// [`start_up`] with the stand-ins' behaviour variables `roles` (`ROAM_TEST_ROLE_<ROLE>`).
fn start_up_with(run_dir: &Path, metrics_port: u16, roles: &[(&str, &str)], extra: &[&str]) -> Child {
    let mut cmd = Command::new(orchestrator_bin());
    cmd.env("ROAM_ROLE_EXE", env!("CARGO_BIN_EXE_roam-test-role")).envs(roles.iter().copied());
    cmd.args(["up", "--actors", "2", "--run-dir"])
        .arg(run_dir)
        .args(["--set", &format!("metrics.addr=127.0.0.1:{metrics_port}")])
        .args(["--set", "metrics.learner_addr=127.0.0.1:0", "--set", "metrics.inference_addr=127.0.0.1:0"])
        .args(["--set", "metrics.actor_base_port=0"])
        .args([
            "--set",
            "transport.learner_addr=127.0.0.1:0",
            "--set",
            "transport.inference_addr=127.0.0.1:0",
        ])
        .args(["--set", "up.restart_backoff_ms=50", "--set", "up.stop_timeout_ms=3000"])
        .args(extra)
        .stdout(Stdio::null())
        // A file, not a pipe: nobody reads while the run goes, and a full pipe would block.
        .stderr(std::fs::File::create(log_path(run_dir)).unwrap());
    cmd.spawn().expect("orchestrator up starts")
}

fn log_path(run_dir: &Path) -> PathBuf {
    run_dir.with_extension("log")
}

fn status(port: u16) -> Option<serde_json::Value> {
    let (code, body) = http_get(&format!("http://127.0.0.1:{port}/status")).ok()?;
    (code == 200).then(|| serde_json::from_str(&body).expect("/status is JSON"))
}

fn all_healthy(s: &serde_json::Value) -> bool {
    ["learner", "inference", "actor"].iter().all(|r| s["roles"][r]["all_healthy"] == true)
}

fn child_pid(s: &serde_json::Value, name: &str) -> Option<u32> {
    s["children"].as_array()?.iter().find(|c| c["name"] == name)?["pid"].as_u64().map(|p| p as u32)
}

#[test]
fn up_serves_status_restarts_a_killed_actor_and_stops_cleanly() {
    let run_dir = tmp("life");
    let port = free_port();
    let mut up = start_up(&run_dir, port, "", &[]);
    let mut reaper = Reaper(vec![up.id()]);

    let mut s = serde_json::Value::Null;
    assert!(
        wait_until(LIMIT, || status(port).is_some_and(|v| {
            s = v;
            all_healthy(&s)
        })),
        "every role healthy in /status: {s}"
    );
    assert_eq!(s["actors"], 2);
    for count in ["restarts_total", "env_steps", "updates", "episodes"] {
        assert!(s[count].is_u64(), "{count} is an integer: {s}");
    }
    assert!(s["run_dir"].as_str().unwrap().ends_with(run_dir.file_name().unwrap().to_str().unwrap()));
    assert!(run_dir.join("config.toml").is_file(), "resolved config written");
    let pids: Vec<u32> =
        ["learner", "inference", "actor-0", "actor-1"].iter().map(|n| child_pid(&s, n).unwrap()).collect();
    reaper.0.extend(&pids);

    // The aggregate /metrics: the actors' env steps, summed, grow.
    let metrics = format!("http://127.0.0.1:{port}/metrics");
    let steps = || scrape(&metrics).unwrap().sum("roam_env_steps_total", &[]);
    let first = steps();
    assert!(wait_until(LIMIT, || steps() > first), "env steps grow");

    // kill -9 an actor: restarted (new pid), counted, everything healthy again.
    signal(pids[2], libc::SIGKILL);
    assert!(
        wait_until(LIMIT, || scrape(&metrics)
            .unwrap()
            .get("roam_process_restarts_total", &[("role", "actor")])
            .is_some_and(|v| v >= 1.0)),
        "the restart is counted"
    );
    assert!(
        wait_until(LIMIT, || status(port).is_some_and(|v| {
            s = v;
            all_healthy(&s) && child_pid(&s, "actor-0").is_some_and(|p| p != pids[2])
        })),
        "actor-0 is back with a new pid: {s}"
    );
    assert_eq!(s["roles"]["actor"]["restarts"], 1);
    assert!(wait_until(LIMIT, || status(port).is_some_and(|v| v["restarts_total"] == 1)), "restarts_total");
    let new_actor = child_pid(&s, "actor-0").unwrap();
    reaper.0.push(new_actor);

    // SIGTERM: up exits 0, no child of it is left, every child pid is gone.
    signal(up.id(), libc::SIGTERM);
    let out = wait_output(&mut up, &run_dir);
    assert!(out.0, "up exits 0 on SIGTERM; stderr:\n{}", out.1);
    assert!(children_of(up.id()).is_empty());
    for pid in pids.iter().chain([&new_actor]) {
        assert!(!alive(*pid), "child {pid} outlived up");
    }
    // Each child's output also went to its log file (a restart appends), and still
    // to up's stderr.
    for name in ["learner", "inference", "actor-0", "actor-1"] {
        let log = std::fs::read_to_string(run_dir.join(format!("logs/{name}.log"))).unwrap();
        let starts = if name == "actor-0" { 2 } else { 1 };
        assert_eq!(log.matches(&format!("{name}: serving")).count(), starts, "{name}.log:\n{log}");
        assert!(out.1.contains(&format!("{name}: serving")), "{name} on up's stderr");
    }
}

/// Waits (bounded) for `up` of `run_dir` to exit: (success, its log).
fn wait_output(child: &mut Child, run_dir: &Path) -> (bool, String) {
    let pid = child.id();
    assert!(wait_until(LIMIT, || !alive(pid)), "process {pid} did not exit");
    let ok = child.wait().unwrap().success();
    let log = std::fs::read_to_string(log_path(run_dir)).unwrap_or_default();
    let _ = std::fs::remove_file(log_path(run_dir));
    (ok, log)
}

#[test]
fn a_clean_learner_exit_ends_the_run_and_a_crash_fails_it() {
    let run_dir = tmp("done");
    let mut up = start_up(&run_dir, free_port(), "--exit-after 3", &[]);
    let _reaper = Reaper(vec![up.id()]);
    let (ok, stderr) = wait_output(&mut up, &run_dir);
    assert!(ok, "the learner finishing its budget ends up with success:\n{stderr}");
    assert!(stderr.contains("finished its budget"), "{stderr}");
    let _ = std::fs::remove_dir_all(&run_dir);

    let run_dir = tmp("crash");
    // Over gRPC a crashed learner is restarted; one that keeps crashing is given up
    // after five failures in a row, and that fails the run.
    let mut up = start_up(&run_dir, free_port(), "--crash-after 0.5", &[]);
    let _reaper = Reaper(vec![up.id()]);
    let (ok, stderr) = wait_output(&mut up, &run_dir);
    assert!(!ok, "a learner crash loop is an error");
    assert!(stderr.contains("learner") && stderr.contains("exit code 3"), "{stderr}");
    assert!(stderr.contains("failed 5 times in a row"), "{stderr}");
    let log = std::fs::read_to_string(run_dir.join("logs/learner.log")).unwrap();
    assert_eq!(log.matches("learner: crashing as asked").count(), 5, "every start in its log:\n{log}");
    assert!(children_of(up.id()).is_empty());
}

#[test]
fn a_port_in_use_is_a_clear_error() {
    let held = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let busy = held.local_addr().unwrap().port();
    // The aggregate endpoint's port.
    let run_dir = tmp("busy1");
    let mut up = start_up(&run_dir, busy, "", &[]);
    let _reaper = Reaper(vec![up.id()]);
    let (ok, stderr) = wait_output(&mut up, &run_dir);
    assert!(!ok);
    assert!(stderr.contains("metrics.addr") && stderr.contains(&busy.to_string()), "{stderr}");
    let _ = std::fs::remove_dir_all(&run_dir);
    // A child's port.
    let run_dir = tmp("busy2");
    let mut up =
        start_up(&run_dir, free_port(), "", &["--set", &format!("metrics.learner_addr=127.0.0.1:{busy}")]);
    let _reaper = Reaper(vec![up.id()]);
    let (ok, stderr) = wait_output(&mut up, &run_dir);
    assert!(!ok);
    assert!(stderr.contains("metrics.learner_addr") && stderr.contains("in use"), "{stderr}");
    assert!(children_of(up.id()).is_empty());
}

/// The progress watchdog: a run whose roles report no env steps fails after
/// `up.watchdog_ms` with a non-zero exit and a message naming the counter, how long
/// it stood still and its last value, instead of running for ever.
#[test]
fn up_fails_when_no_env_steps_are_made_for_the_watchdog_time() {
    let run_dir = tmp("watchdog");
    let port = free_port();
    let still = "--no-steps";
    let roles = [
        ("ROAM_TEST_ROLE_LEARNER", still),
        ("ROAM_TEST_ROLE_INFERENCE", still),
        ("ROAM_TEST_ROLE_ACTOR", still),
    ];
    let mut up = start_up_with(&run_dir, port, &roles, &["--set", "up.watchdog_ms=2000"]);
    let _reaper = Reaper(vec![up.id()]);
    let ended = wait_until(LIMIT, || !alive(up.id()));
    let log = std::fs::read_to_string(log_path(&run_dir)).unwrap_or_default();
    assert!(ended, "up ends by itself when no env steps are made\n{log}");
    let status = up.wait().unwrap();
    assert!(!status.success(), "a run that makes no progress fails: {status}\n{log}");
    assert!(
        log.contains("watchdog: no env steps for") && log.contains("roam_env_steps_total"),
        "the message names the counter and the time\n{log}"
    );
    assert!(children_of(up.id()).is_empty(), "no child outlives up");
}
