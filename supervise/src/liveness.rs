//! The liveness probe of a running child, as Kubernetes does it: after the child
//! became healthy, its health URL is probed every `every` (each probe bounded by
//! `timeout`); a failure marks it `unresponsive` in the status, and `failures`
//! failures in a row get it killed (SIGKILL: a stopped or wedged process cannot be
//! trusted to shut down, and a clean exit would read as "done"), after which its
//! restart policy applies like after any crash. A SIGSTOPped child answers no
//! probe (its socket accepts, nothing replies); a wedged role fails its `/healthz`
//! itself once its main loop's heartbeat is stale (`roam_telemetry::health`).

use std::time::Duration;

/// When a running child counts as dead.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Liveness {
    /// Time between two probes.
    pub every: Duration,
    /// Time one probe may take.
    pub timeout: Duration,
    /// Consecutive failed probes that get the child killed (>= 1).
    pub failures: u32,
}

/// Counts consecutive failed probes (pure, so the rule is unit-tested).
#[derive(Debug, Clone, Default)]
pub struct ProbeCount {
    in_a_row: u32,
    last: Option<String>,
}

/// What one probe result means for the child.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Verdict {
    Live,
    /// Failed `in_a_row` times so far, fewer than allowed.
    Unresponsive {
        in_a_row: u32,
        reason: String,
    },
    /// Failed as often in a row as allowed: kill it.
    Dead {
        in_a_row: u32,
        reason: String,
    },
}

impl ProbeCount {
    /// Records one probe: `Ok` = HTTP 200, `Err(reason)` otherwise.
    pub fn record(&mut self, probe: Result<(), String>, allowed: u32) -> Verdict {
        match probe {
            Ok(()) => {
                self.in_a_row = 0;
                self.last = None;
                Verdict::Live
            }
            Err(reason) => {
                self.in_a_row += 1;
                self.last = Some(reason.clone());
                let in_a_row = self.in_a_row;
                if in_a_row >= allowed.max(1) {
                    Verdict::Dead { in_a_row, reason }
                } else {
                    Verdict::Unresponsive { in_a_row, reason }
                }
            }
        }
    }
}

/// One probe of `url`: `Ok` on HTTP 200, else why not (status and body, or the error).
pub(crate) async fn probe(url: &str, timeout: Duration) -> Result<(), String> {
    match roam_telemetry::http_get(url, None, timeout).await {
        Ok(r) if r.status == 200 => Ok(()),
        Ok(r) => Err(format!("HTTP {}: {}", r.status, r.body.trim())),
        Err(e) => Err(format!("no answer within {timeout:?}: {e}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_child_is_dead_after_the_allowed_failures_in_a_row() {
        let mut c = ProbeCount::default();
        assert_eq!(c.record(Ok(()), 3), Verdict::Live);
        let fail = || Err("no answer".to_string());
        assert!(matches!(c.record(fail(), 3), Verdict::Unresponsive { in_a_row: 1, .. }));
        assert!(matches!(c.record(fail(), 3), Verdict::Unresponsive { in_a_row: 2, .. }));
        // One good probe starts the count over.
        assert_eq!(c.record(Ok(()), 3), Verdict::Live);
        assert!(matches!(c.record(fail(), 3), Verdict::Unresponsive { in_a_row: 1, .. }));
        assert!(matches!(c.record(fail(), 3), Verdict::Unresponsive { in_a_row: 2, .. }));
        assert_eq!(c.record(fail(), 3), Verdict::Dead { in_a_row: 3, reason: "no answer".into() });
        assert!(matches!(ProbeCount::default().record(fail(), 0), Verdict::Dead { in_a_row: 1, .. }));
    }
}
