//! roam's Prometheus metrics (names in deploy/README.md), grouped into one set per role.
//!
//! A role process creates a [`Registry`], registers the set(s) it owns
//! (`ActorMetrics::register(&mut registry)` …), keeps the returned handle (cheap to
//! clone; every metric is an `Arc` of atomics) and serves the registry with
//! [`crate::server`]. Each registry holds at most one set of each kind: metric names
//! are shared between roles (`roam_policy_version` exists in actor, inference and
//! learner), so two roles living in one process keep two registries and serve them
//! merged through [`crate::aggregate`].
//!
//! Counters are registered without the `_total` suffix; prometheus-client appends it
//! on encoding, so the exposition shows exactly the names listed in deploy/README.md.

use std::sync::{Arc, Mutex};

use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{Histogram, exponential_buckets};
use prometheus_client::registry::Registry;

use crate::health::Heartbeat;
use crate::success_rate::{PAPER_WINDOW, SuccessWindow};

/// Exposition names (as scraped, with `_total` on counters), for parsers and tests.
pub mod names {
    pub const ENV_STEPS_TOTAL: &str = "roam_env_steps_total";
    pub const EPISODES_TOTAL: &str = "roam_episodes_total";
    pub const SUCCESS_RATE: &str = "roam_success_rate";
    pub const EPISODE_RETURN: &str = "roam_episode_return";
    pub const LEARNER_UPDATES_TOTAL: &str = "roam_learner_updates_total";
    pub const LEARNER_ENV_STEPS: &str = "roam_learner_env_steps";
    pub const LEARNER_EPISODES: &str = "roam_learner_episodes";
    pub const REPLAY_SIZE: &str = "roam_replay_size";
    pub const POLICY_VERSION: &str = "roam_policy_version";
    pub const POLICY_LAG: &str = "roam_policy_lag";
    pub const INFERENCE_BATCH_SIZE: &str = "roam_inference_batch_size";
    pub const INFERENCE_LATENCY_SECONDS: &str = "roam_inference_latency_seconds";
    pub const REJECTED_MESSAGES_TOTAL: &str = "roam_rejected_messages_total";
    pub const PROCESS_RESTARTS_TOTAL: &str = "roam_process_restarts_total";
}

/// A gauge holding an `f64`.
pub type GaugeF64 = Gauge<f64, std::sync::atomic::AtomicU64>;

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct OutcomeLabel {
    outcome: String,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct ReasonLabel {
    reason: String,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct RoleLabel {
    role: String,
}

/// `roam_rejected_messages_total{reason}`: messages refused on arrival (bad
/// dimensions, non-finite numbers, over the size limit, bad token, …).
#[derive(Clone, Debug, Default)]
pub struct RejectedMessages {
    family: Family<ReasonLabel, Counter>,
}

impl RejectedMessages {
    fn register(registry: &mut Registry) -> Self {
        let this = Self::default();
        registry.register(
            "roam_rejected_messages",
            "Messages rejected on arrival, by reason",
            this.family.clone(),
        );
        this
    }

    /// Counts one rejected message. `reason` is a short stable identifier
    /// (`dimension`, `non_finite`, `too_large`, `unauthenticated`, …).
    pub fn inc(&self, reason: &str) {
        self.inc_by(reason, 1);
    }

    pub fn inc_by(&self, reason: &str, n: u64) {
        // Rejections are rare, so the label allocation here is off every hot path.
        self.family.get_or_create(&ReasonLabel { reason: reason.to_owned() }).inc_by(n);
    }

    /// The count for one reason (0 if never seen).
    pub fn get(&self, reason: &str) -> u64 {
        self.family.get(&ReasonLabel { reason: reason.to_owned() }).map(|c| c.get()).unwrap_or(0)
    }
}

/// `roam_actor_transitions_dropped_total{reason}`: what an actor pushed that the
/// learner never acknowledged, by why (its two reasons exist from the start, at 0).
#[derive(Clone, Debug)]
pub struct TransitionsDropped {
    pub link_lost: Counter,
    pub stopped: Counter,
}

impl TransitionsDropped {
    fn register(registry: &mut Registry) -> Self {
        let family = Family::<ReasonLabel, Counter>::default();
        let reason = |r: &str| family.get_or_create_owned(&ReasonLabel { reason: r.to_owned() });
        let this = Self { link_lost: reason("link_lost"), stopped: reason("stopped") };
        registry.register(
            "roam_actor_transitions_dropped",
            "Transitions pushed that the learner never acknowledged, by reason",
            family,
        );
        this
    }
}

/// Metrics of an actor process: env steps, finished episodes and their statistics
/// over the paper's 50-episode window, and the policy version it acts with.
#[derive(Clone, Debug)]
pub struct ActorMetrics {
    pub env_steps: Counter,
    /// Transitions the learner's link accepted (`roam_actor_transitions_pushed_total`):
    /// with the learner's `roam_learner_env_steps` it counts what a broken link lost.
    pub transitions_pushed: Counter,
    /// Transitions pushed and never acknowledged by the learner
    /// (`roam_actor_transitions_dropped_total{reason}`): `link_lost` when the actor
    /// gave up reconnecting, `stopped` when it stopped while holding some.
    pub transitions_dropped: TransitionsDropped,
    episodes: Family<OutcomeLabel, Counter>,
    /// Pre-resolved counters for the three outcomes, so recording allocates nothing.
    success: Counter,
    collision: Counter,
    timeout: Counter,
    pub success_rate: GaugeF64,
    pub episode_return: GaugeF64,
    /// Version of the policy that produced the latest actions.
    pub policy_version: Gauge,
    window: Arc<Mutex<SuccessWindow>>,
    /// Beaten by the actor's loop; served as a `/healthz` check.
    pub heartbeat: Heartbeat,
}

impl ActorMetrics {
    pub fn register(registry: &mut Registry) -> Self {
        let episodes = Family::<OutcomeLabel, Counter>::default();
        let outcome = |o: &str| episodes.get_or_create_owned(&OutcomeLabel { outcome: o.to_owned() });
        let this = Self {
            env_steps: Counter::default(),
            transitions_pushed: Counter::default(),
            transitions_dropped: TransitionsDropped::register(registry),
            success: outcome("success"),
            collision: outcome("collision"),
            timeout: outcome("timeout"),
            episodes: episodes.clone(),
            success_rate: GaugeF64::default(),
            episode_return: GaugeF64::default(),
            policy_version: Gauge::default(),
            window: Arc::new(Mutex::new(SuccessWindow::new(PAPER_WINDOW))),
            heartbeat: Heartbeat::new(),
        };
        registry.register("roam_env_steps", "Environment steps taken", this.env_steps.clone());
        registry.register(
            "roam_actor_transitions_pushed",
            "Transitions handed to the learner's link",
            this.transitions_pushed.clone(),
        );
        registry.register("roam_episodes", "Finished episodes, by outcome", this.episodes.clone());
        registry.register(
            "roam_success_rate",
            "Fraction of successful episodes over the last 50 episodes",
            this.success_rate.clone(),
        );
        registry.register(
            "roam_episode_return",
            "Mean episode return over the last 50 episodes",
            this.episode_return.clone(),
        );
        registry.register(
            "roam_policy_version",
            "Policy version this role currently uses",
            this.policy_version.clone(),
        );
        this
    }

    /// Records a finished episode: counts it by outcome (`success`, `collision`,
    /// `timeout`, or any other label) and updates the sliding-window gauges.
    pub fn record_episode(&self, outcome: &str, episode_return: f64) {
        match outcome {
            "success" => self.success.inc(),
            "collision" => self.collision.inc(),
            "timeout" => self.timeout.inc(),
            other => self.episodes.get_or_create(&OutcomeLabel { outcome: other.to_owned() }).inc(),
        };
        let mut window = self.window.lock().unwrap_or_else(|e| e.into_inner());
        window.record(outcome == "success", episode_return);
        self.success_rate.set(window.success_rate());
        self.episode_return.set(window.mean_return());
    }

    /// Episodes counted for one outcome.
    pub fn episodes(&self, outcome: &str) -> u64 {
        self.episodes.get(&OutcomeLabel { outcome: outcome.to_owned() }).map(|c| c.get()).unwrap_or(0)
    }
}

/// Metrics of the learner: updates, replay size, the published policy version, the
/// policy lag of ingested data, and rejected transition batches.
#[derive(Clone, Debug)]
pub struct LearnerMetrics {
    pub updates: Counter,
    /// Transitions ingested over the whole run, a resumed run's earlier ones included
    /// (the actors' `roam_env_steps_total` counts since each actor process started).
    pub env_steps: Gauge,
    /// Episodes reported over the whole run, a resumed run's earlier ones included.
    pub episodes: Gauge,
    pub replay_size: Gauge,
    /// Version of the latest published weights.
    pub policy_version: Gauge,
    /// Learner version − version that produced the latest ingested data.
    pub policy_lag: Gauge,
    pub rejected: RejectedMessages,
    /// Beaten by the learner's loop; served as a `/healthz` check.
    pub heartbeat: Heartbeat,
    /// Updates whose losses, Q estimate or state were not finite or beyond the
    /// divergence bound: undone (the last finite snapshot restored), never published.
    pub diverged_updates: Counter,
    /// Transition batches an actor sent again on a reopened link that the learner
    /// had taken already: dropped before the replay.
    pub duplicate_batches: Counter,
}

impl LearnerMetrics {
    pub fn register(registry: &mut Registry) -> Self {
        let this = Self {
            updates: Counter::default(),
            env_steps: Gauge::default(),
            episodes: Gauge::default(),
            replay_size: Gauge::default(),
            policy_version: Gauge::default(),
            policy_lag: Gauge::default(),
            rejected: RejectedMessages::register(registry),
            heartbeat: Heartbeat::new(),
            diverged_updates: Counter::default(),
            duplicate_batches: Counter::default(),
        };
        registry.register(
            "roam_learner_duplicate_batches",
            "Transition batches sent again after a broken link and dropped as already taken",
            this.duplicate_batches.clone(),
        );
        registry.register(
            "roam_learner_diverged_updates",
            "Updates that diverged (non-finite, or |Q| beyond the bound) and were undone",
            this.diverged_updates.clone(),
        );
        registry.register("roam_learner_updates", "Gradient updates done", this.updates.clone());
        registry.register(
            "roam_learner_env_steps",
            "Transitions the learner has ingested in this run, resumed ones included",
            this.env_steps.clone(),
        );
        registry.register(
            "roam_learner_episodes",
            "Episodes the learner has been reported in this run, resumed ones included",
            this.episodes.clone(),
        );
        registry.register("roam_replay_size", "Transitions in the replay buffer", this.replay_size.clone());
        registry.register(
            "roam_policy_version",
            "Policy version this role currently uses",
            this.policy_version.clone(),
        );
        registry.register(
            "roam_policy_lag",
            "Learner policy version minus the version that produced the latest ingested data",
            this.policy_lag.clone(),
        );
        this
    }

    /// Sets the policy lag for data produced by `data_version` (never negative).
    pub fn observe_data_version(&self, data_version: i64) {
        let lag = (self.policy_version.get() - data_version).max(0);
        self.policy_lag.set(lag);
    }
}

/// Metrics of the inference server: batch sizes and latencies of forward passes,
/// the served policy version, and rejected observation batches.
#[derive(Clone, Debug)]
pub struct InferenceMetrics {
    /// Observations per forward pass.
    pub batch_size: Histogram,
    /// Seconds from a request's arrival to its actions being sent.
    pub latency_seconds: Histogram,
    pub policy_version: Gauge,
    pub rejected: RejectedMessages,
    /// Beaten by the batching loop; served as a `/healthz` check.
    pub heartbeat: Heartbeat,
}

impl InferenceMetrics {
    pub fn register(registry: &mut Registry) -> Self {
        let this = Self {
            // 1, 2, 4, … 1024 observations.
            batch_size: Histogram::new(exponential_buckets(1.0, 2.0, 11)),
            // 1 µs … ~4 s, doubling.
            latency_seconds: Histogram::new(exponential_buckets(1e-6, 2.0, 22)),
            policy_version: Gauge::default(),
            rejected: RejectedMessages::register(registry),
            heartbeat: Heartbeat::new(),
        };
        registry.register(
            "roam_inference_batch_size",
            "Observations per inference forward pass",
            this.batch_size.clone(),
        );
        registry.register(
            "roam_inference_latency_seconds",
            "Inference latency from request arrival to reply",
            this.latency_seconds.clone(),
        );
        registry.register(
            "roam_policy_version",
            "Policy version this role currently uses",
            this.policy_version.clone(),
        );
        this
    }
}

/// Metrics of the orchestrator's supervisor: restarts of child processes by role.
#[derive(Clone, Debug, Default)]
pub struct SupervisorMetrics {
    restarts: Family<RoleLabel, Counter>,
}

impl SupervisorMetrics {
    pub fn register(registry: &mut Registry) -> Self {
        let this = Self::default();
        registry.register(
            "roam_process_restarts",
            "Child processes restarted by the supervisor, by role",
            this.restarts.clone(),
        );
        this
    }

    pub fn record_restart(&self, role: &str) {
        self.restarts.get_or_create(&RoleLabel { role: role.to_owned() }).inc();
    }

    pub fn restarts(&self, role: &str) -> u64 {
        self.restarts.get(&RoleLabel { role: role.to_owned() }).map(|c| c.get()).unwrap_or(0)
    }
}

/// Encodes a registry in the Prometheus text format (version 0.0.4).
pub fn encode_registry(registry: &Registry) -> String {
    let mut out = String::new();
    // Writing into a String cannot fail; prometheus-client only fails on writer errors.
    let _ = prometheus_client::encoding::prometheus_text::encode(&mut out, registry);
    out
}

/// `Content-Type` of [`encode_registry`]'s output.
pub const CONTENT_TYPE: &str = prometheus_client::encoding::prometheus_text::CONTENT_TYPE;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::exposition::{Samples, parse_exposition};

    #[test]
    fn actor_metrics_expose_design_names_and_window_statistics() {
        let mut reg = Registry::default();
        let m = ActorMetrics::register(&mut reg);
        m.env_steps.inc_by(120);
        m.record_episode("success", 10.0);
        m.record_episode("collision", -5.0);
        m.record_episode("success", 4.0);
        m.record_episode("timeout", 0.0);
        m.policy_version.set(7);
        let text = encode_registry(&reg);
        let s = Samples::new(parse_exposition(&text).unwrap());
        assert_eq!(s.get(names::ENV_STEPS_TOTAL, &[]), Some(120.0));
        assert_eq!(s.get(names::EPISODES_TOTAL, &[("outcome", "success")]), Some(2.0));
        assert_eq!(s.get(names::EPISODES_TOTAL, &[("outcome", "collision")]), Some(1.0));
        assert_eq!(s.sum(names::EPISODES_TOTAL, &[]), 4.0);
        assert_eq!(s.get(names::SUCCESS_RATE, &[]), Some(0.5));
        assert_eq!(s.get(names::EPISODE_RETURN, &[]), Some(2.25));
        assert_eq!(s.get(names::POLICY_VERSION, &[]), Some(7.0));
        assert_eq!(m.episodes("success"), 2);
    }

    #[test]
    fn learner_inference_and_supervisor_metrics_encode() {
        let mut reg = Registry::default();
        let l = LearnerMetrics::register(&mut reg);
        l.updates.inc_by(3);
        l.replay_size.set(1000);
        l.policy_version.set(10);
        l.observe_data_version(7);
        l.rejected.inc("non_finite");
        l.rejected.inc("non_finite");
        l.observe_data_version(12); // data newer than the learner's view: lag clamps to 0
        let text = encode_registry(&reg);
        let s = Samples::new(parse_exposition(&text).unwrap());
        assert_eq!(s.get(names::LEARNER_UPDATES_TOTAL, &[]), Some(3.0));
        assert_eq!(s.get(names::REPLAY_SIZE, &[]), Some(1000.0));
        assert_eq!(s.get(names::POLICY_LAG, &[]), Some(0.0));
        assert_eq!(s.get(names::REJECTED_MESSAGES_TOTAL, &[("reason", "non_finite")]), Some(2.0));
        assert_eq!(l.rejected.get("non_finite"), 2);

        let mut reg = Registry::default();
        let i = InferenceMetrics::register(&mut reg);
        i.batch_size.observe(16.0);
        i.batch_size.observe(3.0);
        i.latency_seconds.observe(20e-6);
        let text = encode_registry(&reg);
        let s = Samples::new(parse_exposition(&text).unwrap());
        assert_eq!(s.get("roam_inference_batch_size_count", &[]), Some(2.0));
        assert_eq!(s.get("roam_inference_batch_size_sum", &[]), Some(19.0));
        assert_eq!(s.get("roam_inference_batch_size_bucket", &[("le", "4")]), Some(1.0));
        assert_eq!(s.get("roam_inference_latency_seconds_count", &[]), Some(1.0));

        let mut reg = Registry::default();
        let sup = SupervisorMetrics::register(&mut reg);
        sup.record_restart("actor");
        let s = Samples::new(parse_exposition(&encode_registry(&reg)).unwrap());
        assert_eq!(s.get(names::PROCESS_RESTARTS_TOTAL, &[("role", "actor")]), Some(1.0));
        assert_eq!(sup.restarts("actor"), 1);
        assert_eq!(sup.restarts("learner"), 0);
    }
}
