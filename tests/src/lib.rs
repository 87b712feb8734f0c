//! Helpers for roam's end-to-end tests, which start real `orchestrator` processes:
//! locating the binary, free ports, scraping `/metrics`, and checking from `/proc`
//! that no process outlived a test. The test-only stand-in roles are this
//! package's binary `roam-test-role` (`src/bin/roam-test-role/`), found by its own
//! tests through `CARGO_BIN_EXE_roam-test-role`.
//!
//! Locating the binary: Cargo gives `CARGO_BIN_EXE_orchestrator` only to the
//! orchestrator package's own integration tests. Tests here find it next to their own executable
//! in the target folder (`target/<profile>/orchestrator`), where `cargo test
//! --workspace` builds it because the orchestrator package has integration tests;
//! `ROAM_ORCHESTRATOR_BIN` overrides the path. On its own, `cargo test -p
//! roam-tests` needs `cargo build --release -p roam-orchestrator` first.

use std::path::PathBuf;
use std::time::{Duration, Instant};

pub use roam_telemetry::Samples;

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

/// A port that was free a moment ago on 127.0.0.1.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// Whether `pid` exists and is not a zombie.
pub fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => stat.rsplit_once(')').and_then(|(_, rest)| rest.split_whitespace().next()) != Some("Z"),
        Err(_) => false,
    }
}

/// Live processes whose parent is `parent`.
pub fn children_of(parent: u32) -> Vec<u32> {
    let Ok(dir) = std::fs::read_dir("/proc") else { return Vec::new() };
    dir.flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .filter(|&pid| {
            std::fs::read_to_string(format!("/proc/{pid}/stat")).ok().is_some_and(|stat| {
                // Fields after the parenthesised command name: state, ppid, …
                let mut rest = stat.rsplit_once(')').map(|(_, r)| r.split_whitespace()).into_iter().flatten();
                let _state = rest.next();
                rest.next().and_then(|p| p.parse::<u32>().ok()) == Some(parent)
            })
        })
        .filter(|&pid| alive(pid))
        .collect()
}

/// Polls `cond` every 20 ms until it holds (`true`) or `timeout` passes (`false`).
pub fn wait_until(timeout: Duration, mut cond: impl FnMut() -> bool) -> bool {
    let start = Instant::now();
    loop {
        if cond() {
            return true;
        }
        if start.elapsed() >= timeout {
            return false;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// SIGKILLs every listed process still alive when dropped, so a failed assertion
/// leaves no orphan behind (one would hold the harness's output pipe open).
#[derive(Debug, Default)]
pub struct Reaper(pub Vec<u32>);

impl Drop for Reaper {
    fn drop(&mut self) {
        for &pid in &self.0 {
            if alive(pid) {
                signal(pid, libc::SIGKILL);
            }
        }
    }
}

/// Sends `sig` to `pid`.
pub fn signal(pid: u32, sig: i32) {
    // SAFETY: kill(2) touches no memory; a stale pid only yields ESRCH.
    unsafe {
        libc::kill(pid as i32, sig);
    }
}

/// The address a role process logs after `marker` once it has bound it (e.g.
/// `"learner gRPC on "`, `"metrics on http://"`), read from its log file `log`. A role
/// given port 0 binds a port the kernel guarantees free, so a test that starts roles
/// by hand learns their addresses this way instead of choosing "free" ports up front
/// (another socket may take such a port before the role binds it). Fails at once,
/// showing the log, if the process exits first; after `limit`, likewise.
pub fn logged_addr(
    child: &mut std::process::Child,
    log: &std::path::Path,
    marker: &str,
    limit: Duration,
) -> Result<std::net::SocketAddr, String> {
    let start = Instant::now();
    loop {
        let text = std::fs::read_to_string(log).unwrap_or_default();
        let found = text.lines().find_map(|line| {
            let rest = &line[line.find(marker)? + marker.len()..];
            let end = rest.find(|c: char| c.is_whitespace() || c == '/').unwrap_or(rest.len());
            rest[..end].parse().ok()
        });
        if let Some(addr) = found {
            return Ok(addr);
        }
        let exited = child.try_wait().map_err(|e| format!("waiting on pid {}: {e}", child.id()))?;
        if let Some(status) = exited {
            return Err(format!("exited ({status}) before logging {marker:?}; {}:\n{text}", log.display()));
        }
        if start.elapsed() >= limit {
            return Err(format!("no {marker:?} in {} after {limit:?}:\n{text}", log.display()));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// `GET url` from blocking test code: status and body.
pub fn http_get(url: &str) -> Result<(u16, String), String> {
    http_get_with(url, None)
}

/// [`http_get`] with a bearer token.
pub fn http_get_with(url: &str, token: Option<&roam_telemetry::Token>) -> Result<(u16, String), String> {
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().map_err(|e| e.to_string())?;
    rt.block_on(roam_telemetry::http_get(url, token, Duration::from_secs(5)))
        .map(|r| (r.status, r.body))
        .map_err(|e| e.to_string())
}

/// Scrapes and parses a `/metrics` URL from blocking test code.
pub fn scrape(url: &str) -> Result<Samples, String> {
    scrape_with(url, None)
}

/// [`scrape`] with a bearer token.
pub fn scrape_with(url: &str, token: Option<&roam_telemetry::Token>) -> Result<Samples, String> {
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().map_err(|e| e.to_string())?;
    rt.block_on(roam_telemetry::scrape(url, token, Duration::from_secs(5)))
        .map(Samples::new)
        .map_err(|e| e.to_string())
}
