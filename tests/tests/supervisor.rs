//! The supervisor (`roam_supervise`) with real child processes: the test-only
//! `roam-test-role child` (serves /healthz and /metrics like a role), supervised
//! in-process through the library API or by `roam-test-role up` (to signal and kill
//! the supervising process itself).
//!
//! These tests live in `roam-tests` because Cargo hands `CARGO_BIN_EXE_roam-test-role`
//! (the freshly built stand-in) only to the integration tests of the package that
//! defines the binary.

use std::path::Path;
use std::time::{Duration, Instant};

use roam_supervise::backoff::{Backoff, RestartPolicy};
use roam_supervise::child::{ChildSpec, HealthCheck};
use roam_supervise::supervisor::{StatusHandle, StopReason, Supervisor, SupervisorConfig, SupervisorError};
use roam_telemetry::{CancellationToken, Registry, Samples, SupervisorMetrics, encode_registry, http_get};
use roam_tests::{Reaper, Scratch, alive, children_of, free_port, scratch, try_signal};

const EXE: &str = env!("CARGO_BIN_EXE_roam-test-role");
/// Generous bound for anything to happen on 2 busy cores; tests normally take far less.
const PATIENCE: Duration = Duration::from_secs(30);

fn fast_restart() -> RestartPolicy {
    RestartPolicy::on_failure().with_backoff(Backoff {
        initial: Duration::from_millis(50),
        max: Duration::from_millis(500),
        ..Backoff::default()
    })
}

fn dummy(name: &str, role: &str, port: u16, extra: &[&str]) -> ChildSpec {
    ChildSpec::new(name, role, EXE)
        .args(["child", "--port", &port.to_string(), "--name", name])
        .args(extra.iter().copied())
        .health(HealthCheck::Http { url: format!("http://127.0.0.1:{port}/healthz"), timeout: PATIENCE })
        .restart(fast_restart())
}

fn config() -> SupervisorConfig {
    SupervisorConfig { stop_timeout: Duration::from_secs(10), health_poll: Duration::from_millis(50) }
}

async fn wait_for(what: &str, mut cond: impl FnMut() -> bool) {
    let start = Instant::now();
    while !cond() {
        assert!(start.elapsed() < PATIENCE, "timed out waiting for {what}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

async fn healthy(port: u16) -> bool {
    let url = format!("http://127.0.0.1:{port}/healthz");
    matches!(http_get(&url, None, Duration::from_secs(2)).await, Ok(r) if r.status == 200)
}

fn running(status: &StatusHandle, name: &str) -> Option<u32> {
    status.child(name).filter(|c| c.state == "running").and_then(|c| c.pid)
}

fn kill(pid: u32, signal: i32) {
    try_signal(pid, signal).unwrap_or_else(|e| panic!("kill({pid}, {signal}): {e}"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_child_is_restarted_and_counted() {
    let (pa, pb) = (free_port(), free_port());
    let mut registry = Registry::default();
    let metrics = SupervisorMetrics::register(&mut registry);
    let supervisor = Supervisor::new(config(), metrics.clone());
    let status = supervisor.status();
    let shutdown = CancellationToken::new();
    let specs = vec![dummy("inference", "inference", pa, &[]), dummy("actor-0", "actor", pb, &[])];
    let run = tokio::spawn(supervisor.run(specs, shutdown.clone()));

    wait_for("both children running", || {
        running(&status, "inference").is_some() && running(&status, "actor-0").is_some()
    })
    .await;
    let inference_pid = running(&status, "inference").unwrap();
    let old = running(&status, "actor-0").unwrap();
    kill(old, libc::SIGKILL);
    wait_for("actor-0 restarted", || running(&status, "actor-0").is_some_and(|p| p != old)).await;
    let new = running(&status, "actor-0").unwrap();
    assert!(healthy(pb).await, "the restarted child serves /healthz again");
    assert_eq!(status.child("actor-0").unwrap().restarts, 1);
    assert_eq!(metrics.restarts("actor"), 1);
    assert_eq!(metrics.restarts("inference"), 0);
    let scraped = Samples::new(roam_telemetry::parse_exposition(&encode_registry(&registry)).unwrap());
    assert_eq!(scraped.get("roam_process_restarts_total", &[("role", "actor")]), Some(1.0));
    assert_eq!(status.child("inference").unwrap().pid, Some(inference_pid), "the other child was left alone");

    shutdown.cancel();
    let report = run.await.unwrap().unwrap();
    assert_eq!(report.reason, StopReason::Requested);
    assert_eq!(report.children[1].restarts, 1);
    assert_eq!(report.children[1].last_exit.as_deref(), Some("exit code 0"));
    assert!(report.children.iter().all(|c| c.stopped.as_deref() == Some("terminated")), "{report:?}");
    for pid in [inference_pid, old, new] {
        assert!(!alive(pid), "pid {pid} survived the shutdown");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_child_that_never_becomes_healthy_is_a_clear_error() {
    let (pa, pb) = (free_port(), free_port());
    let supervisor = Supervisor::new(config(), SupervisorMetrics::default());
    let status = supervisor.status();
    let mut stuck = dummy("inference", "inference", pb, &["--never-healthy"]);
    let url = format!("http://127.0.0.1:{pb}/healthz");
    stuck.health = HealthCheck::Http { url: url.clone(), timeout: Duration::from_millis(1500) };
    let specs = vec![dummy("learner", "learner", pa, &[]), stuck];
    let run = tokio::spawn(supervisor.run(specs, CancellationToken::new()));
    wait_for("the learner running", || running(&status, "learner").is_some()).await;
    let learner_pid = running(&status, "learner").unwrap();
    wait_for("the stuck child started", || status.child("inference").unwrap().pid.is_some()).await;
    let stuck_pid = status.child("inference").unwrap().pid.unwrap();

    let err = run.await.unwrap().unwrap_err();
    assert!(matches!(err, SupervisorError::Unhealthy { .. }), "{err:?}");
    let msg = err.to_string();
    assert!(msg.contains("\"inference\"") && msg.contains(&url) && msg.contains("HTTP 503"), "{msg}");
    assert!(!alive(learner_pid) && !alive(stuck_pid), "children left behind after a failed start");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn start_failures_name_the_child() {
    let supervisor = Supervisor::new(config(), SupervisorMetrics::default());
    let missing = ChildSpec::new("ghost", "actor", "/nonexistent/roam-binary");
    let err = supervisor.run(vec![missing], CancellationToken::new()).await.unwrap_err();
    assert!(
        err.to_string().contains("\"ghost\"") && err.to_string().contains("/nonexistent/roam-binary"),
        "{err}"
    );

    let supervisor = Supervisor::new(config(), SupervisorMetrics::default());
    let crasher = dummy("crasher", "actor", free_port(), &["--crash-after", "0", "--never-healthy"]);
    let err = supervisor.run(vec![crasher], CancellationToken::new()).await.unwrap_err();
    assert!(matches!(err, SupervisorError::ExitedBeforeHealthy { .. }), "{err:?}");
    assert!(err.to_string().contains("\"crasher\"") && err.to_string().contains("exit code 3"), "{err}");

    let supervisor = Supervisor::new(config(), SupervisorMetrics::default());
    let a = ChildSpec::new("same", "actor", EXE);
    let err = supervisor.run(vec![a.clone(), a], CancellationToken::new()).await.unwrap_err();
    assert!(matches!(err, SupervisorError::BadSpec { .. }), "{err:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_failed_critical_child_ends_the_run_and_stops_the_rest() {
    let (pa, pb) = (free_port(), free_port());
    let supervisor = Supervisor::new(config(), SupervisorMetrics::default());
    let status = supervisor.status();
    let learner = dummy("learner", "learner", pa, &["--crash-after", "1"])
        .restart(RestartPolicy::never())
        .critical(true);
    let specs = vec![learner, dummy("actor-0", "actor", pb, &[])];
    let run = tokio::spawn(supervisor.run(specs, CancellationToken::new()));
    wait_for("the actor running", || running(&status, "actor-0").is_some()).await;
    let actor_pid = running(&status, "actor-0").unwrap();
    let err = run.await.unwrap().unwrap_err();
    assert!(matches!(err, SupervisorError::CriticalFailed { .. }), "{err:?}");
    assert!(err.to_string().contains("\"learner\"") && err.to_string().contains("exit code 3"), "{err}");
    assert!(!alive(actor_pid));
}

/// A restarted critical child in a crash loop (healthy, then a crash, again and
/// again) is given up after `giving_up_after(n)` failures in a row, and that fails
/// the run like a learner that is never restarted.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_crash_looping_critical_child_is_given_up_and_fails_the_run() {
    let supervisor = Supervisor::new(config(), SupervisorMetrics::default());
    let learner = dummy("learner", "learner", free_port(), &["--crash-after", "0.2"])
        .restart(fast_restart().giving_up_after(3))
        .critical(true);
    let run = supervisor.run(vec![learner], CancellationToken::new());
    let err = tokio::time::timeout(Duration::from_secs(60), run)
        .await
        .expect("given up, not restarted forever")
        .unwrap_err();
    assert!(matches!(err, SupervisorError::CriticalFailed { .. }), "{err:?}");
    assert!(err.to_string().contains("exit code 3"), "{err}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_child_deaf_to_sigterm_is_killed_after_the_grace_period() {
    let port = free_port();
    let config = SupervisorConfig { stop_timeout: Duration::from_millis(300), ..config() };
    let supervisor = Supervisor::new(config, SupervisorMetrics::default());
    let status = supervisor.status();
    let shutdown = CancellationToken::new();
    let run = tokio::spawn(
        supervisor.run(vec![dummy("deaf", "actor", port, &["--ignore-sigterm"])], shutdown.clone()),
    );
    wait_for("the child running", || running(&status, "deaf").is_some()).await;
    let pid = running(&status, "deaf").unwrap();
    shutdown.cancel();
    let report = run.await.unwrap().unwrap();
    assert_eq!(report.children[0].stopped.as_deref(), Some("killed"));
    assert_eq!(report.children[0].last_exit.as_deref(), Some("killed by signal 9 (SIGKILL)"));
    assert!(!alive(pid));
}

/// Starts `roam-test-role up` with the given NAME:ROLE children and waits until
/// they are all healthy; returns the supervisor, its children's pids, the ports.
async fn start_dummy_up(
    children: &[(&str, &str)],
    stop_log: &Path,
    metrics_port: Option<u16>,
) -> (tokio::process::Child, Vec<u32>) {
    let ports: Vec<u16> = children.iter().map(|_| free_port()).collect();
    let mut cmd = tokio::process::Command::new(EXE);
    cmd.arg("up").arg("--stop-log").arg(stop_log);
    if let Some(port) = metrics_port {
        cmd.arg("--metrics-addr").arg(format!("127.0.0.1:{port}"));
    }
    for ((name, role), port) in children.iter().zip(&ports) {
        cmd.arg("--child").arg(format!("{name}:{role}:{port}"));
    }
    cmd.stdout(std::process::Stdio::piped()).kill_on_drop(true);
    let supervisor = cmd.spawn().unwrap();
    let pid = supervisor.id().unwrap();
    for &port in &ports {
        let start = Instant::now();
        while !healthy(port).await {
            assert!(start.elapsed() < PATIENCE, "child on port {port} never became healthy");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }
    let kids = children_of(pid);
    assert_eq!(kids.len(), children.len(), "children of the supervisor: {kids:?}");
    (supervisor, kids)
}

/// Where the stand-in supervisor records the order its children stopped in.
fn stop_log(tag: &str) -> Scratch {
    scratch(&format!("stoplog-{tag}"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_to_the_supervisor_stops_all_children_actors_first_learner_last() {
    let log = stop_log("order");
    let children =
        [("learner", "learner"), ("inference", "inference"), ("actor-0", "actor"), ("actor-1", "actor")];
    let (mut supervisor, kids) = start_dummy_up(&children, &log, None).await;
    let _reaper = Reaper(kids.clone());
    kill(supervisor.id().unwrap(), libc::SIGTERM);
    let status = tokio::time::timeout(PATIENCE, supervisor.wait()).await.expect("supervisor exits").unwrap();
    assert!(status.success(), "supervisor exit: {status}");
    let mut stdout = String::new();
    tokio::io::AsyncReadExt::read_to_string(&mut supervisor.stdout.take().unwrap(), &mut stdout)
        .await
        .unwrap();
    let report: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(report["reason"], "Requested");
    for pid in &kids {
        assert!(!alive(*pid), "child {pid} outlived the supervisor");
    }
    let order: Vec<String> = std::fs::read_to_string(&log).unwrap().lines().map(str::to_owned).collect();
    assert_eq!(order.len(), 4, "{order:?}");
    let mut actors = order[..2].to_vec();
    actors.sort();
    assert_eq!(actors, ["actor-0", "actor-1"], "actors stop first: {order:?}");
    assert_eq!(order[2..], ["inference", "learner"], "then inference, the learner last: {order:?}");
    std::fs::remove_file(&log).unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kill_9_of_the_supervisor_takes_the_children_down() {
    let log = stop_log("pdeathsig");
    let (mut supervisor, kids) =
        start_dummy_up(&[("learner", "learner"), ("actor-0", "actor")], &log, None).await;
    let _reaper = Reaper(kids.clone());
    kill(supervisor.id().unwrap(), libc::SIGKILL);
    supervisor.wait().await.unwrap();
    wait_for("the orphaned children to die", || kids.iter().all(|&p| !alive(p))).await;
    // They got the parent-death SIGTERM and stopped the normal way.
    let mut stopped: Vec<String> =
        std::fs::read_to_string(&log).unwrap().lines().map(str::to_owned).collect();
    stopped.sort();
    assert_eq!(stopped, ["actor-0", "learner"]);
    std::fs::remove_file(&log).unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_aggregate_endpoint_merges_children_and_counts_a_restart() {
    let log = stop_log("aggregate");
    let port = free_port();
    let children = [("learner", "learner"), ("actor-0", "actor"), ("actor-1", "actor")];
    let (mut supervisor, kids) = start_dummy_up(&children, &log, Some(port)).await;
    let mut reaper = Reaper(kids.clone());
    let url = format!("http://127.0.0.1:{port}/metrics");
    let scrape = || async {
        let samples = roam_telemetry::scrape(&url, None, Duration::from_secs(5)).await.unwrap();
        Samples::new(samples)
    };
    // The dummies count one env step per 10 ms each: the sum over all three grows.
    let first = scrape().await.get("roam_env_steps_total", &[]).expect("summed env steps");
    let s = loop {
        let s = scrape().await;
        if s.get("roam_env_steps_total", &[]).unwrap() > first {
            break s;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert_eq!(s.get("roam_scrape_up", &[("instance", "actor-1")]), Some(1.0));
    assert_eq!(s.matching("roam_success_rate", &[("role", "actor")]).count(), 2, "one gauge per actor");
    assert_eq!(s.get("roam_process_restarts_total", &[("role", "actor")]), None, "no restart yet");

    // kill -9 of one actor: restarted and counted in the aggregate view.
    let status_url = format!("http://127.0.0.1:{port}/status");
    let status: serde_json::Value =
        serde_json::from_str(&http_get(&status_url, None, PATIENCE).await.unwrap().body).unwrap();
    let victim = status["children"][1]["pid"].as_u64().unwrap() as u32;
    assert_eq!(status["children"][1]["name"], "actor-0");
    kill(victim, libc::SIGKILL);
    let start = Instant::now();
    loop {
        let s = scrape().await;
        if s.get("roam_process_restarts_total", &[("role", "actor")]) == Some(1.0)
            && s.get("roam_scrape_up", &[("instance", "actor-0")]) == Some(1.0)
        {
            break;
        }
        assert!(start.elapsed() < PATIENCE, "restart never showed in the aggregate");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    reaper.0.extend(children_of(supervisor.id().unwrap()));
    kill(supervisor.id().unwrap(), libc::SIGTERM);
    assert!(tokio::time::timeout(PATIENCE, supervisor.wait()).await.unwrap().unwrap().success());
    assert!(reaper.0.iter().all(|&p| !alive(p)), "children left after shutdown");
    std::fs::remove_file(&log).unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ctrl_c_stops_the_supervisor_like_sigterm() {
    let log = stop_log("sigint");
    let (mut supervisor, kids) = start_dummy_up(&[("actor-0", "actor")], &log, None).await;
    let _reaper = Reaper(kids.clone());
    kill(supervisor.id().unwrap(), libc::SIGINT);
    assert!(tokio::time::timeout(PATIENCE, supervisor.wait()).await.unwrap().unwrap().success());
    assert!(kids.iter().all(|&p| !alive(p)));
    assert_eq!(std::fs::read_to_string(&log).unwrap(), "actor-0\n");
    std::fs::remove_file(&log).unwrap();
}
