//! What `up` serves on `/status` (JSON: the run, each role's children and their
//! health, the run's totals and rates) and the progress loop that logs the one-line
//! summary and keeps its rates for `/status`. Counts are integers: the aggregate's
//! sums are floats (an empty sum is `-0.0`), converted by [`count`].

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use roam_supervise::supervisor::StatusHandle;
use roam_telemetry::{AggregateView, CancellationToken, Samples, names};

use crate::progress::{Progress, ProgressTracker, format_progress};

/// Logs the progress line every `every` and keeps its figures (rates included) in
/// `latest` for `/status`, until `stop`.
pub(super) async fn progress_loop(
    view: AggregateView,
    every: Duration,
    latest: Arc<Mutex<Progress>>,
    stop: CancellationToken,
) {
    let start = Instant::now();
    let mut tracker = ProgressTracker::default();
    let mut tick = tokio::time::interval(every);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        tokio::select! {
            _ = stop.cancelled() => return,
            _ = tick.tick() => {}
        }
        let samples = Samples::new(view.collect().await);
        let p = tracker.observe(start.elapsed().as_secs_f64(), &samples);
        if p.steps_per_s.is_some() {
            tracing::info!(target: "progress", "{}", format_progress(&p));
        }
        *latest.lock().unwrap_or_else(|e| e.into_inner()) = p;
    }
}

/// A count read from metrics (a float sum, possibly `-0.0`) as the integer it is.
pub(super) fn count(x: f64) -> u64 {
    // `as` saturates: NaN and negatives become 0.
    x.round() as u64
}

/// What `/status` reports.
#[derive(Clone)]
pub(super) struct StatusInfo {
    pub children: StatusHandle,
    pub view: AggregateView,
    pub latest: Arc<Mutex<Progress>>,
    pub run_dir: String,
    pub transport: &'static str,
    pub actors: usize,
    pub started: Instant,
}

impl StatusInfo {
    /// The `/status` document, totals from a scrape now and rates from the progress
    /// loop's last tick.
    pub(super) async fn json(&self) -> serde_json::Value {
        let samples = Samples::new(self.view.collect().await);
        let mut now = ProgressTracker::default().observe(0.0, &samples);
        {
            let last = self.latest.lock().unwrap_or_else(|e| e.into_inner());
            now.steps_per_s = last.steps_per_s;
            now.updates_per_s = last.updates_per_s;
        }
        serde_json::json!({
            "run_dir": self.run_dir,
            "transport": self.transport,
            "actors": self.actors,
            "uptime_s": self.started.elapsed().as_secs_f64(),
            "roles": self.roles(),
            "children": self.children.snapshot(),
            "env_steps": count(now.env_steps),
            "env_steps_per_s": now.steps_per_s,
            "updates": count(now.updates),
            "updates_per_s": now.updates_per_s,
            "episodes": count(now.episodes),
            "success_rate": now.success_rate,
            "policy_version": now.policy_version.map(count),
            "policy_lag": now.policy_lag.map(count),
            "replay_size": now.replay_size.map(count),
            "restarts_total": count(samples.sum(names::PROCESS_RESTARTS_TOTAL, &[])),
        })
    }

    /// Per role: children expected, up, healthy, and their restarts.
    fn roles(&self) -> serde_json::Map<String, serde_json::Value> {
        let children = self.children.snapshot();
        let mut roles = serde_json::Map::new();
        for role in ["learner", "inference", "actor"] {
            let of_role: Vec<_> = children.iter().filter(|c| c.role == role).collect();
            let up = of_role.iter().filter(|c| c.pid.is_some() && c.state != "exited").count();
            let healthy = of_role.iter().filter(|c| c.state == "running").count();
            let restarts: u32 = of_role.iter().map(|c| c.restarts).sum();
            roles.insert(
                role.into(),
                serde_json::json!({
                    "expected": of_role.len(), "up": up, "healthy": healthy,
                    "all_healthy": healthy == of_role.len(), "restarts": restarts,
                }),
            );
        }
        roles
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use roam_telemetry::{Registry, SupervisorMetrics};

    fn status(view: AggregateView) -> StatusInfo {
        StatusInfo {
            children: StatusHandle::default(),
            view,
            latest: Arc::default(),
            run_dir: "runs/x".into(),
            transport: "grpc",
            actors: 0,
            started: Instant::now(),
        }
    }

    /// Before any restart the sum of `roam_process_restarts_total` is empty (`-0.0`
    /// as a float sum): `/status` still prints the integer 0, and after restarts the
    /// integer count.
    #[tokio::test]
    async fn counts_are_integers() {
        let json = status(AggregateView::new(vec![])).json().await;
        assert!(json["restarts_total"].is_u64(), "{json}");
        assert!(!json.to_string().contains("-0.0"), "{json}");
        assert_eq!(json["restarts_total"], 0);
        for key in ["env_steps", "updates", "episodes"] {
            assert!(json[key].is_u64(), "{key}: {json}");
        }

        let mut registry = Registry::default();
        let metrics = SupervisorMetrics::register(&mut registry);
        metrics.record_restart("actor");
        metrics.record_restart("actor");
        let view = AggregateView::new(vec![]).with_local("orchestrator", "orchestrator", Arc::new(registry));
        let json = status(view).json().await;
        assert_eq!(json["restarts_total"], 2, "{json}");
        assert!(json["restarts_total"].is_u64(), "{json}");
    }

    #[test]
    fn count_rounds_and_clamps() {
        assert_eq!((count(-0.0), count(0.0), count(2.0), count(2.9999999)), (0, 0, 2, 3));
        assert_eq!((count(-3.0), count(f64::NAN)), (0, 0));
    }
}
