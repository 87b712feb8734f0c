//! `orchestrator up`'s liveness probe: with stand-in roles (`ROAM_ROLE_EXE` =
//! `roam-test-role`), a SIGSTOPped actor answers no `/healthz` any more. `/status`
//! must stop calling it running (`unresponsive`), and after `up.liveness_failures`
//! failed probes in a row (default settings: 5 probes a second apart) `up` kills it
//! and starts it again, as a Kubernetes liveness probe does.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use roam_tests::{
    Reaper, alive, free_port, loopback_port_sets, orchestrator_bin, scratch as tmp, signal, status_json,
    wait_until,
};

const LIMIT: Duration = Duration::from_secs(60);

fn start_up(run_dir: &Path, metrics_port: u16) -> Child {
    let mut sets = loopback_port_sets(metrics_port);
    sets.extend(["up.restart_backoff_ms=50".into(), "up.stop_timeout_ms=3000".into()]);
    let mut cmd = Command::new(orchestrator_bin());
    cmd.env("ROAM_ROLE_EXE", env!("CARGO_BIN_EXE_roam-test-role"))
        .args(["up", "--actors", "2", "--run-dir"])
        .arg(run_dir)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(run_dir.with_extension("log")).unwrap());
    for s in sets {
        cmd.args(["--set", &s]);
    }
    cmd.spawn().expect("orchestrator up starts")
}

fn status(port: u16) -> Option<serde_json::Value> {
    status_json(port)
}

fn child<'a>(s: &'a serde_json::Value, name: &str) -> Option<&'a serde_json::Value> {
    s["children"].as_array()?.iter().find(|c| c["name"] == name)
}

fn pid_of(s: &serde_json::Value, name: &str) -> Option<u32> {
    child(s, name)?["pid"].as_u64().map(|p| p as u32)
}

fn healthy(s: &serde_json::Value) -> bool {
    ["learner", "inference", "actor"].iter().all(|r| s["roles"][r]["all_healthy"] == true)
}

#[test]
fn a_sigstopped_actor_is_reported_unresponsive_then_killed_and_restarted() {
    let run_dir = tmp("liveness");
    let log = run_dir.with_extension("log");
    let log = || std::fs::read_to_string(&log).unwrap_or_default();
    let port = free_port();
    let mut up = start_up(&run_dir, port);
    let mut reaper = Reaper(vec![up.id()]);

    let mut s = serde_json::Value::Null;
    assert!(
        wait_until(LIMIT, || status(port).is_some_and(|v| {
            s = v;
            healthy(&s)
        })),
        "healthy: {s}"
    );
    reaper.0.extend(["learner", "inference", "actor-0", "actor-1"].iter().filter_map(|n| pid_of(&s, n)));
    let victim = pid_of(&s, "actor-0").unwrap();

    signal(victim, libc::SIGSTOP);
    // Not "running" while it fails its probes (or already restarting).
    let flagged = wait_until(LIMIT, || {
        status(port).is_some_and(|v| {
            s = v;
            child(&s, "actor-0").is_some_and(|c| c["state"] != "running")
        })
    });
    assert!(flagged, "/status stops calling the stopped actor running: {s}\n{}", log());
    assert_eq!(s["roles"]["actor"]["all_healthy"], false, "{s}");
    // Killed and started again: a new pid, counted as a restart, every role healthy.
    let restarted = wait_until(LIMIT, || {
        status(port).is_some_and(|v| {
            s = v;
            healthy(&s) && pid_of(&s, "actor-0").is_some_and(|p| p != victim)
        })
    });
    assert!(restarted, "the stopped actor is restarted: {s}\n{}", log());
    reaper.0.extend(pid_of(&s, "actor-0"));
    assert!(s["roles"]["actor"]["restarts"].as_u64() >= Some(1), "{s}");
    assert!(wait_until(LIMIT, || !alive(victim)), "the stopped process was killed");
    assert!(log().contains("liveness probe"), "the kill is logged:\n{}", log());
    signal(up.id(), libc::SIGTERM);
    assert!(wait_until(LIMIT, || up.try_wait().ok().flatten().is_some()), "up stops on SIGTERM");
}
