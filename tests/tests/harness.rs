//! The test helpers themselves, against a real `roam-test-role child`: the binary
//! is found, its metrics scrape and parse, SIGTERM stops it, /proc sees it gone; and
//! the `orchestrator` binary is found.

use std::process::Command;
use std::time::Duration;

use roam_tests::{Reaper, alive, free_port, http_get, orchestrator_bin, scrape, signal, wait_until};

fn test_role_bin() -> &'static str {
    env!("CARGO_BIN_EXE_roam-test-role")
}

#[test]
fn dummy_child_is_found_scraped_and_stopped() {
    let port = free_port();
    assert!(orchestrator_bin().is_file());
    let mut child = Command::new(test_role_bin())
        .args(["child", "--port", &port.to_string()])
        .spawn()
        .expect("roam-test-role starts");
    let pid = child.id();
    let _reaper = Reaper(vec![pid]);
    let health = format!("http://127.0.0.1:{port}/healthz");
    assert!(wait_until(Duration::from_secs(30), || http_get(&health).is_ok_and(|(s, _)| s == 200)));
    let metrics = format!("http://127.0.0.1:{port}/metrics");
    assert!(wait_until(Duration::from_secs(30), || {
        scrape(&metrics).unwrap().get("roam_env_steps_total", &[]).is_some_and(|v| v > 0.0)
    }));
    signal(pid, libc::SIGTERM);
    assert!(child.wait().unwrap().success());
    assert!(!alive(pid));
}
