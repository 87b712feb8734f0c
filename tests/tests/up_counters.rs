//! `orchestrator up`'s aggregate counters never go backwards: with stand-in roles
//! (`ROAM_ROLE_EXE` = `roam-test-role`, whose actors count env steps), kill -9 of
//! one actor must not make the aggregate `roam_env_steps_total` on `/metrics` nor
//! `env_steps` on `/status` decrease — not while the actor is gone (a missed
//! scrape keeps its last values) and not after its restart (the new process counts
//! from 0; its counters continue from its predecessor's).

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use roam_tests::{
    Reaper, free_port, loopback_port_sets, orchestrator_bin, scrape, scratch as tmp, signal, status_json,
    wait_until,
};

const LIMIT: Duration = Duration::from_secs(60);

/// `up` with two stand-in actors; a restart waits a full second, so scrapes of the
/// gap between the kill and the new process are certain.
fn start_up(run_dir: &Path, metrics_port: u16) -> Child {
    let mut sets = loopback_port_sets(metrics_port);
    sets.extend(["up.restart_backoff_ms=1000".into(), "up.stop_timeout_ms=3000".into()]);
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

fn pid_of(s: &serde_json::Value, name: &str) -> Option<u32> {
    s["children"].as_array()?.iter().find(|c| c["name"] == name)?["pid"].as_u64().map(|p| p as u32)
}

/// The largest values seen so far of the aggregate env-step counter on `/metrics`
/// and of `env_steps` on `/status`; every new reading must reach them.
#[derive(Default)]
struct Monotonic {
    metrics: f64,
    status: u64,
    readings: usize,
}

impl Monotonic {
    fn observe(&mut self, port: u16, log: &Path) {
        let m = scrape(&format!("http://127.0.0.1:{port}/metrics")).unwrap().sum("roam_env_steps_total", &[]);
        let s = status(port).and_then(|s| s["env_steps"].as_u64()).expect("/status has env_steps");
        let log = || std::fs::read_to_string(log).unwrap_or_default();
        assert!(
            m >= self.metrics,
            "/metrics roam_env_steps_total fell from {} to {m}\n{}",
            self.metrics,
            log()
        );
        assert!(s >= self.status, "/status env_steps fell from {} to {s}\n{}", self.status, log());
        (self.metrics, self.status) = (m, s);
        self.readings += 1;
    }
}

#[test]
fn aggregate_counters_never_decrease_when_an_actor_is_killed() {
    let run_dir = tmp("counters");
    let log = run_dir.with_extension("log");
    let port = free_port();
    let mut up = start_up(&run_dir, port);
    let mut reaper = Reaper(vec![up.id()]);

    let mut s = serde_json::Value::Null;
    let healthy = |s: &serde_json::Value| {
        ["learner", "inference", "actor"].iter().all(|r| s["roles"][r]["all_healthy"] == true)
    };
    assert!(
        wait_until(LIMIT, || status(port).is_some_and(|v| {
            s = v;
            healthy(&s)
        })),
        "healthy: {s}"
    );
    reaper.0.extend(["learner", "inference", "actor-0", "actor-1"].iter().filter_map(|n| pid_of(&s, n)));

    let mut seen = Monotonic::default();
    assert!(
        wait_until(LIMIT, || {
            seen.observe(port, &log);
            seen.metrics >= 200.0
        }),
        "the actors count env steps"
    );
    let before = seen.metrics;

    // kill -9 of actor-0; read both endpoints while it is gone, restarting and back.
    let victim = pid_of(&s, "actor-0").unwrap();
    signal(victim, libc::SIGKILL);
    let back = wait_until(LIMIT, || {
        seen.observe(port, &log);
        status(port).is_some_and(|v| {
            s = v;
            healthy(&s) && pid_of(&s, "actor-0").is_some_and(|p| p != victim)
        })
    });
    assert!(back, "actor-0 restarted: {s}");
    reaper.0.extend(pid_of(&s, "actor-0"));
    // The new actor's steps add to the old one's: the total grows past `before` plus
    // what the new process counts on its own.
    assert!(
        wait_until(LIMIT, || {
            seen.observe(port, &log);
            seen.metrics > before + 100.0
        }),
        "the total keeps growing after the restart"
    );
    assert!(seen.readings > 10, "enough readings around the restart: {}", seen.readings);
    signal(up.id(), libc::SIGTERM);
    assert!(wait_until(LIMIT, || up.try_wait().ok().flatten().is_some()), "up stops on SIGTERM");
}
