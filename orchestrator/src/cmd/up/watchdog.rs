//! `up`'s progress watchdog: a run that makes no progress must fail, never run (or
//! hang) for ever. Every few seconds it reads two counters from the aggregate view,
//! the run's env steps (`roam_env_steps_total`, summed over the actors) and the
//! learner's updates (`roam_learner_updates_total`); a counter whose reading has
//! not changed for `up.watchdog_ms` (one not reported reads as 0) is a [`Stall`]. Then
//! the watchdog records it and cancels the run's shutdown token: the supervisor
//! stops the roles in order (the learner writes its final checkpoint) and `up`
//! exits non-zero with the stall as its error.
//!
//! A change in either direction counts as progress: a restarted child's counter
//! starts again from 0, and the watchdog must not call that a stall.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use roam_telemetry::{AggregateView, CancellationToken, Samples, names};

/// A counter that stood still for the watchdog's window.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Stall {
    /// What did not happen: "env steps", "updates".
    pub what: &'static str,
    pub metric: &'static str,
    /// How long it stood still.
    pub still_for: Duration,
    /// Its last reading, `None` if no role ever reported it.
    pub last: Option<f64>,
    pub window_ms: u64,
}

impl std::fmt::Display for Stall {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let last = match self.last {
            Some(v) => format!("{metric} stayed at {v}", metric = self.metric),
            None => format!("no role reported {}", self.metric),
        };
        write!(
            f,
            "watchdog: no {} for {:.0} s ({last}; up.watchdog_ms = {}); the run was stopped",
            self.what,
            self.still_for.as_secs_f64(),
            self.window_ms
        )
    }
}

/// One watched counter: its last reading and since when it has that value.
#[derive(Debug, Clone)]
struct Watched {
    what: &'static str,
    metric: &'static str,
    last: Option<f64>,
    since: Instant,
}

/// The watchdog's state: the window and the watched counters.
#[derive(Debug, Clone)]
pub(super) struct Watchdog {
    window: Duration,
    watched: [Watched; 2],
}

impl Watchdog {
    /// A watchdog of `window` whose clock starts at `now` (the run's start).
    pub(super) fn new(window: Duration, now: Instant) -> Self {
        let watch = |what, metric| Watched { what, metric, last: None, since: now };
        Watchdog {
            window,
            watched: [
                watch("env steps", names::ENV_STEPS_TOTAL),
                watch("updates", names::LEARNER_UPDATES_TOTAL),
            ],
        }
    }

    /// Feeds one aggregate scrape taken at `now`; the first counter that stood still
    /// for the window, if any.
    pub(super) fn observe(&mut self, now: Instant, samples: &Samples) -> Option<Stall> {
        let window_ms = self.window.as_millis() as u64;
        for w in &mut self.watched {
            // A counter not reported (yet) reads as 0: appearing at 0 is no progress.
            let reading = samples.max(w.metric, &[]).map(|_| samples.sum(w.metric, &[]));
            if reading.unwrap_or(0.0) != w.last.unwrap_or(0.0) {
                w.since = now;
            }
            if reading.is_some() {
                w.last = reading;
            }
            let still_for = now.saturating_duration_since(w.since);
            if still_for >= self.window {
                return Some(Stall { what: w.what, metric: w.metric, still_for, last: w.last, window_ms });
            }
        }
        None
    }

    /// How often to look: a tenth of the window, between 100 ms and 5 s.
    fn every(&self) -> Duration {
        (self.window / 10).clamp(Duration::from_millis(100), Duration::from_secs(5))
    }
}

/// Watches `view` until `stop`; on a stall logs it, keeps it in `verdict` and
/// cancels `shutdown` (which stops the run).
pub(super) async fn watch(
    view: AggregateView,
    mut dog: Watchdog,
    verdict: Arc<Mutex<Option<Stall>>>,
    shutdown: CancellationToken,
    stop: CancellationToken,
) {
    let mut tick = tokio::time::interval(dog.every());
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        tokio::select! {
            _ = stop.cancelled() => return,
            _ = tick.tick() => {}
        }
        let samples = Samples::new(view.collect().await);
        if let Some(stall) = dog.observe(Instant::now(), &samples) {
            tracing::error!("{stall}");
            *verdict.lock().unwrap_or_else(|e| e.into_inner()) = Some(stall);
            shutdown.cancel();
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use roam_telemetry::{ActorMetrics, Registry, encode_registry, parse_exposition};

    fn samples(steps: u64) -> Samples {
        let mut registry = Registry::default();
        let m = ActorMetrics::register(&mut registry);
        m.env_steps.inc_by(steps);
        Samples::new(parse_exposition(&encode_registry(&registry)).unwrap())
    }

    #[test]
    fn a_counter_that_stands_still_for_the_window_is_a_stall_naming_it() {
        let t0 = Instant::now();
        let s = Duration::from_secs(1);
        let mut dog = Watchdog::new(10 * s, t0);
        // Steps move: no stall (updates are never reported, but the window is not over).
        assert_eq!(dog.observe(t0 + 5 * s, &samples(10)), None);
        assert_eq!(dog.observe(t0 + 8 * s, &samples(20)), None);
        // A restarted actor's counter falls back: still progress.
        assert_eq!(dog.observe(t0 + 9 * s, &samples(3)), None);
        // Updates never reported for the window: a stall of the updates.
        let stall = dog.observe(t0 + 10 * s, &samples(30)).expect("updates stood still");
        assert_eq!((stall.what, stall.last), ("updates", None));
        assert!(stall.to_string().contains("no updates for 10 s"), "{stall}");
    }

    #[test]
    fn env_steps_that_stop_are_named_with_their_last_value() {
        let t0 = Instant::now();
        let s = Duration::from_secs(1);
        let mut dog = Watchdog::new(10 * s, t0);
        assert_eq!(dog.observe(t0 + s, &samples(7)), None);
        assert_eq!(dog.observe(t0 + 6 * s, &samples(7)), None);
        let stall = dog.observe(t0 + 11 * s, &samples(7)).expect("steps stood still");
        assert_eq!((stall.what, stall.last), ("env steps", Some(7.0)));
        let text = stall.to_string();
        assert!(
            text.contains("roam_env_steps_total stayed at 7") && text.contains("up.watchdog_ms = 10000"),
            "{text}"
        );
    }
}
