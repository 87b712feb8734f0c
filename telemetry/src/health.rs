//! What `/healthz` checks besides readiness: named liveness checks, and the one
//! every role has, the [`Heartbeat`] of its main loop.
//!
//! A role whose process is alive but whose main loop is stuck (a deadlock, a
//! blocking call that never returns, SIGSTOP) still answers HTTP from its metrics
//! thread; only a beat from the loop itself shows that it makes progress. Each
//! role's loop calls [`Heartbeat::beat`] every iteration (an atomic store), and
//! `/healthz` fails with 503, naming the heartbeat's age, once it is older than the
//! configured limit (`metrics.heartbeat_timeout_ms`). A heartbeat that never beat
//! does not fail: a role restoring a checkpoint has not entered its loop yet, and
//! readiness covers that time.
//!
//! Other checks are added the same way ([`HealthChecks::add`]: a name and a
//! function answering `Err(reason)` when unhealthy), e.g. a learner that cannot
//! publish finite weights.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// A role's main-loop heartbeat: the time of its last beat. Cheap to clone (one
/// `Arc`); beating is one relaxed atomic store.
#[derive(Debug, Clone)]
pub struct Heartbeat {
    /// The clock's origin; beats are stored as nanoseconds after it.
    origin: Instant,
    /// Nanoseconds after `origin` of the last beat, plus one; 0 = never beat.
    last: Arc<AtomicU64>,
}

impl Default for Heartbeat {
    fn default() -> Self {
        Self::new()
    }
}

impl Heartbeat {
    pub fn new() -> Self {
        Self { origin: Instant::now(), last: Arc::default() }
    }

    /// The loop made progress now.
    pub fn beat(&self) {
        self.beat_at(Instant::now());
    }

    fn beat_at(&self, at: Instant) {
        let nanos = at.saturating_duration_since(self.origin).as_nanos().min(u64::MAX as u128 - 1) as u64;
        self.last.store(nanos + 1, Ordering::Relaxed);
    }

    /// The loop ended on purpose (a role writing its final checkpoint is not stuck):
    /// the heartbeat no longer fails until the next beat.
    pub fn pause(&self) {
        self.last.store(0, Ordering::Relaxed);
    }

    /// How long ago, seen at `now`, the last beat was; `None` before the first.
    pub fn age_at(&self, now: Instant) -> Option<Duration> {
        match self.last.load(Ordering::Relaxed) {
            0 => None,
            n => Some(now.saturating_duration_since(self.origin + Duration::from_nanos(n - 1))),
        }
    }

    /// `Err` naming the age when the last beat, seen at `now`, is older than `limit`.
    pub fn check_at(&self, now: Instant, limit: Duration) -> Result<(), String> {
        match self.age_at(now) {
            Some(age) if age > limit => Err(format!(
                "main loop heartbeat is {:.1} s old (limit {:.1} s): the loop is stuck or the process stopped",
                age.as_secs_f64(),
                limit.as_secs_f64()
            )),
            _ => Ok(()),
        }
    }
}

type CheckFn = Arc<dyn Fn() -> Result<(), String> + Send + Sync>;

/// The named checks `/healthz` runs after readiness; the first failing one answers.
#[derive(Clone, Default)]
pub struct HealthChecks {
    checks: Vec<(String, CheckFn)>,
}

impl HealthChecks {
    /// Adds a check: `Err(reason)` makes `/healthz` answer 503 `<name>: <reason>`.
    pub fn add(
        &mut self,
        name: impl Into<String>,
        check: impl Fn() -> Result<(), String> + Send + Sync + 'static,
    ) {
        self.checks.push((name.into(), Arc::new(check)));
    }

    /// Adds the heartbeat check (named `heartbeat`) with its age limit.
    pub fn add_heartbeat(&mut self, heartbeat: Heartbeat, limit: Duration) {
        self.add("heartbeat", move || heartbeat.check_at(Instant::now(), limit));
    }

    /// `Err("<name>: <reason>")` of the first failing check.
    pub fn run(&self) -> Result<(), String> {
        for (name, check) in &self.checks {
            check().map_err(|reason| format!("{name}: {reason}"))?;
        }
        Ok(())
    }

    pub fn is_empty(&self) -> bool {
        self.checks.is_empty()
    }
}

impl std::fmt::Debug for HealthChecks {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.checks.iter().map(|(n, _)| n)).finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_heartbeat_older_than_its_limit_fails_naming_the_age() {
        let hb = Heartbeat::new();
        let limit = Duration::from_secs(5);
        let t0 = Instant::now();
        assert_eq!(hb.age_at(t0), None);
        assert!(hb.check_at(t0 + Duration::from_secs(60), limit).is_ok(), "never beat: not failing");
        hb.beat_at(t0);
        assert!(hb.check_at(t0 + Duration::from_secs(5), limit).is_ok(), "at the limit: live");
        let e = hb.check_at(t0 + Duration::from_millis(7200), limit).unwrap_err();
        assert!(e.contains("7.2 s old") && e.contains("limit 5.0 s"), "{e}");
        hb.pause();
        assert!(hb.check_at(t0 + Duration::from_secs(60), limit).is_ok(), "paused: not failing");
        // A new beat makes it live again; clones share the beat.
        hb.clone().beat_at(t0 + Duration::from_secs(7));
        assert!(hb.check_at(t0 + Duration::from_millis(7200), limit).is_ok());
        assert_eq!(hb.age_at(t0 + Duration::from_secs(8)), Some(Duration::from_secs(1)));
    }

    #[test]
    fn the_first_failing_check_answers_with_its_name() {
        let mut checks = HealthChecks::default();
        assert!(checks.run().is_ok() && checks.is_empty());
        checks.add("always", || Ok(()));
        checks.add("weights", || Err("no finite weights published for 30 s".into()));
        checks.add("later", || Err("not reached".into()));
        assert_eq!(checks.run().unwrap_err(), "weights: no finite weights published for 30 s");
    }
}
