//! Talking to a service a test started: a free port, the address a role logged
//! once bound, `GET` and `/metrics` scrapes from blocking test code, and waiting
//! for a condition.

use std::time::{Duration, Instant};

use roam_telemetry::Samples;

/// A port that was free a moment ago on 127.0.0.1.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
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

/// The `--set` values that put every address of an `up` run on loopback with ports
/// chosen by `up` (port 0), except its own `/metrics` and `/status` on `metrics_port`.
pub fn loopback_port_sets(metrics_port: u16) -> Vec<String> {
    vec![
        format!("metrics.addr=127.0.0.1:{metrics_port}"),
        "metrics.learner_addr=127.0.0.1:0".into(),
        "metrics.inference_addr=127.0.0.1:0".into(),
        "metrics.actor_base_port=0".into(),
        "transport.learner_addr=127.0.0.1:0".into(),
        "transport.inference_addr=127.0.0.1:0".into(),
    ]
}

/// `up`'s `/status` on `port` as JSON, when it answers 200.
pub fn status_json(port: u16) -> Option<serde_json::Value> {
    let (code, body) = http_get(&format!("http://127.0.0.1:{port}/status")).ok()?;
    (code == 200).then(|| serde_json::from_str(&body).expect("/status is JSON"))
}
