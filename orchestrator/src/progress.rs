//! The one-line progress summary `up` logs every few seconds, computed from the
//! aggregated metrics of all roles:
//!
//! `steps 12.3k (1.52k/s) | updates 3.40k (95.1/s) | episodes 120 | success 64% | policy v34 lag 2 | replay 45.0k`
//!
//! [`RateMeter`] turns a counter's successive readings into a rate (surviving the
//! counter reset of a restarted child), [`ProgressTracker`] reads the samples, and
//! [`format_progress`] is pure formatting.

use std::time::{Duration, Instant};

use roam_telemetry::{AggregateView, CancellationToken, Samples, names};

/// Rate of a monotonically increasing counter from timed readings.
#[derive(Debug, Clone, Default)]
pub struct RateMeter {
    last: Option<(f64, f64)>,
}

impl RateMeter {
    /// Feeds the reading `value` at `t` seconds; returns the rate since the previous
    /// reading (`None` for the first one, or if time did not advance). A reading
    /// below the previous one means the counter restarted from 0 (a restarted
    /// process): the rate is then `value / dt`, never negative.
    pub fn update(&mut self, t: f64, value: f64) -> Option<f64> {
        let rate = match self.last {
            Some((t0, v0)) if t > t0 => {
                let dv = if value >= v0 { value - v0 } else { value };
                Some(dv / (t - t0))
            }
            _ => None,
        };
        if self.last.is_none_or(|(t0, _)| t > t0) {
            self.last = Some((t, value));
        }
        rate
    }
}

/// What the summary line shows; `None` where a role has not reported yet.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Progress {
    pub env_steps: f64,
    pub steps_per_s: Option<f64>,
    pub updates: f64,
    pub updates_per_s: Option<f64>,
    pub episodes: f64,
    /// Mean over actors of their 50-episode success rates.
    pub success_rate: Option<f64>,
    pub policy_version: Option<f64>,
    pub policy_lag: Option<f64>,
    pub replay_size: Option<f64>,
}

/// Computes [`Progress`] from successive aggregated scrapes.
#[derive(Debug, Clone, Default)]
pub struct ProgressTracker {
    steps: RateMeter,
    updates: RateMeter,
}

impl ProgressTracker {
    /// `samples` is the aggregate view (gauges carry `role` labels); `t` in seconds.
    pub fn observe(&mut self, t: f64, samples: &Samples) -> Progress {
        let env_steps = samples.sum(names::ENV_STEPS_TOTAL, &[]);
        let episodes = samples.sum(names::EPISODES_TOTAL, &[]);
        let updates = samples.sum(names::LEARNER_UPDATES_TOTAL, &[]);
        // A counter is fed to its meter only once a role reports it: a resumed
        // learner's first reading (tens of thousands of updates) must not count as
        // progress since a "0" read before the learner was up.
        let reported = |name: &str| samples.max(name, &[]).is_some();
        let steps_per_s = reported(names::ENV_STEPS_TOTAL).then(|| self.steps.update(t, env_steps)).flatten();
        let updates_per_s =
            reported(names::LEARNER_UPDATES_TOTAL).then(|| self.updates.update(t, updates)).flatten();
        let learner = [("role", "learner")];
        Progress {
            // The run's total as the learner counts it (a resumed run's earlier steps
            // included) once it reports; the rate stays the actors' own.
            env_steps: samples.max(names::LEARNER_ENV_STEPS, &[]).map_or(env_steps, |l| l.max(env_steps)),
            steps_per_s,
            updates,
            updates_per_s,
            // Likewise the run's episodes (the actors count theirs since they started).
            episodes: samples.max(names::LEARNER_EPISODES, &[]).map_or(episodes, |l| l.max(episodes)),
            success_rate: samples.mean(names::SUCCESS_RATE, &[]),
            policy_version: samples
                .max(names::POLICY_VERSION, &learner)
                .or_else(|| samples.max(names::POLICY_VERSION, &[])),
            policy_lag: samples.max(names::POLICY_LAG, &[]),
            replay_size: samples.max(names::REPLAY_SIZE, &[]),
        }
    }
}

/// `1234` → `1.23k`, `5_600_000` → `5.60M`.
fn si(x: f64) -> String {
    let a = x.abs();
    if a < 1e3 {
        if x.fract() == 0.0 { format!("{x:.0}") } else { format!("{x:.1}") }
    } else if a < 1e6 {
        let k = x / 1e3;
        match k.abs() {
            k_abs if k_abs < 10.0 => format!("{k:.2}k"),
            k_abs if k_abs < 100.0 => format!("{k:.1}k"),
            _ => format!("{k:.0}k"),
        }
    } else if a < 1e9 {
        format!("{:.2}M", x / 1e6)
    } else {
        format!("{:.2}G", x / 1e9)
    }
}

fn rate(r: Option<f64>) -> String {
    r.map(|r| format!("{}/s", si(r))).unwrap_or_else(|| "-/s".into())
}

/// The summary line.
pub fn format_progress(p: &Progress) -> String {
    let success = p.success_rate.map(|s| format!("{:.0}%", s * 100.0)).unwrap_or_else(|| "-".into());
    let version = p.policy_version.map(|v| format!("v{v:.0}")).unwrap_or_else(|| "v-".into());
    let lag = p.policy_lag.map(|l| format!("{l:.0}")).unwrap_or_else(|| "-".into());
    let replay = p.replay_size.map(si).unwrap_or_else(|| "-".into());
    format!(
        "steps {} ({}) | updates {} ({}) | episodes {} | success {} | policy {} lag {} | replay {}",
        si(p.env_steps),
        rate(p.steps_per_s),
        si(p.updates),
        rate(p.updates_per_s),
        si(p.episodes),
        success,
        version,
        lag,
        replay
    )
}

/// Logs the summary line every `every` until `shutdown`, from `view`'s scrapes.
pub async fn log_progress(view: AggregateView, every: Duration, shutdown: CancellationToken) {
    let start = Instant::now();
    let mut tracker = ProgressTracker::default();
    let mut tick = tokio::time::interval(every);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    tick.tick().await; // the first tick is immediate; nothing to show yet
    loop {
        tokio::select! {
            _ = shutdown.cancelled() => return,
            _ = tick.tick() => {}
        }
        let samples = Samples::new(view.collect().await);
        let progress = tracker.observe(start.elapsed().as_secs_f64(), &samples);
        tracing::info!(target: "progress", "{}", format_progress(&progress));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use roam_telemetry::{Source, aggregate, parse_exposition};

    #[test]
    fn rate_meter_rates_and_resets() {
        let mut m = RateMeter::default();
        assert_eq!(m.update(0.0, 100.0), None);
        assert_eq!(m.update(2.0, 300.0), Some(100.0));
        assert_eq!(m.update(2.0, 400.0), None, "no time passed");
        assert_eq!(m.update(4.0, 500.0), Some(100.0));
        // The counter restarted (child restarted) and counted 50 since.
        assert_eq!(m.update(5.0, 50.0), Some(50.0));
        assert_eq!(m.update(6.0, 80.0), Some(30.0));
    }

    #[test]
    fn si_formatting() {
        assert_eq!(si(0.0), "0");
        assert_eq!(si(999.0), "999");
        assert_eq!(si(95.14), "95.1");
        assert_eq!(si(1234.0), "1.23k");
        assert_eq!(si(12_345.0), "12.3k");
        assert_eq!(si(123_456.0), "123k");
        assert_eq!(si(5_600_000.0), "5.60M");
    }

    #[test]
    fn progress_from_aggregated_samples() {
        let actor = |steps: u32, rate: f64| {
            format!(
                "# TYPE roam_env_steps_total counter\nroam_env_steps_total {steps}\n\
                 # TYPE roam_episodes_total counter\nroam_episodes_total{{outcome=\"success\"}} 3\n\
                 roam_episodes_total{{outcome=\"timeout\"}} 2\n\
                 # TYPE roam_success_rate gauge\nroam_success_rate {rate}\n\
                 # TYPE roam_policy_version gauge\nroam_policy_version 30\n"
            )
        };
        let learner = |updates: u32| {
            format!(
                "# TYPE roam_learner_updates_total counter\nroam_learner_updates_total {updates}\n\
                 # TYPE roam_policy_version gauge\nroam_policy_version 34\n\
                 # TYPE roam_policy_lag gauge\nroam_policy_lag 2\n\
                 # TYPE roam_replay_size gauge\nroam_replay_size 45000\n"
            )
        };
        let scrape = |steps0, steps1, updates| {
            let sources = [
                Source::new("actor", "actor-0", parse_exposition(&actor(steps0, 0.5)).unwrap()),
                Source::new("actor", "actor-1", parse_exposition(&actor(steps1, 0.78)).unwrap()),
                Source::new("learner", "learner", parse_exposition(&learner(updates)).unwrap()),
            ];
            Samples::new(aggregate(&sources))
        };
        let mut tracker = ProgressTracker::default();
        let p0 = tracker.observe(10.0, &scrape(1000, 2000, 100));
        assert_eq!(p0.steps_per_s, None);
        let p = tracker.observe(12.0, &scrape(2500, 3540, 290));
        assert_eq!(p.env_steps, 6040.0);
        assert_eq!(p.steps_per_s, Some(1520.0));
        assert_eq!(p.updates_per_s, Some(95.0));
        assert_eq!(p.episodes, 10.0);
        assert!((p.success_rate.unwrap() - 0.64).abs() < 1e-12);
        assert_eq!(p.policy_version, Some(34.0), "the learner's version, not the actors'");
        assert_eq!(p.policy_lag, Some(2.0));
        assert_eq!(
            format_progress(&p),
            "steps 6.04k (1.52k/s) | updates 290 (95/s) | episodes 10 | success 64% | policy v34 lag 2 | replay 45.0k"
        );
        assert_eq!(
            format_progress(&Progress::default()),
            "steps 0 (-/s) | updates 0 (-/s) | episodes 0 | success - | policy v- lag - | replay -"
        );

        // A resumed learner shows up late with 47,000 updates: no rate until its
        // second reading, then the real one.
        let actors_only = |steps| {
            let a = Source::new("actor", "actor-0", parse_exposition(&actor(steps, 0.5)).unwrap());
            Samples::new(aggregate(&[a]))
        };
        let mut tracker = ProgressTracker::default();
        assert_eq!(tracker.observe(1.0, &actors_only(10)).updates_per_s, None);
        assert_eq!(tracker.observe(2.0, &scrape(10, 10, 47_000)).updates_per_s, None);
        assert_eq!(tracker.observe(4.0, &scrape(10, 10, 51_000)).updates_per_s, Some(2000.0));
        // After a resume the learner's run-wide step and episode counts are the ones shown.
        let resumed = Source::new(
            "learner",
            "learner",
            parse_exposition(
                "# TYPE roam_learner_env_steps gauge\nroam_learner_env_steps 27000\n\
                 # TYPE roam_learner_episodes gauge\nroam_learner_episodes 140\n",
            )
            .unwrap(),
        );
        let a = Source::new("actor", "actor-0", parse_exposition(&actor(7000, 0.5)).unwrap());
        let p = tracker.observe(6.0, &Samples::new(aggregate(&[a, resumed])));
        assert_eq!((p.env_steps, p.episodes), (27000.0, 140.0));
    }
}
