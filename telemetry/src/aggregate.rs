//! Merges the expositions of several role processes into the orchestrator's one
//! aggregate `/metrics` view.
//!
//! Cumulative samples (counters, histogram buckets/sums/counts, summary sums/counts) are
//! summed per label set across all sources, so `roam_env_steps_total` is the total
//! of all actors and `roam_inference_latency_seconds_bucket{le}` the histogram of all
//! inference servers. Gauges (and untyped samples) do not add up meaningfully —
//! two actors' success rates are two numbers — so each is kept and labelled with its
//! source's `role` and `instance` (labels a sample already carries are kept as-is).

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use prometheus_client::registry::Registry;

use crate::auth::Token;
use crate::continuity::{Continuity, Restart, is_cumulative};
use crate::exposition::{MetricKind, Sample, encode_samples, parse_exposition};
use crate::metrics::encode_registry;
use crate::server::Endpoints;

/// One scraped process.
#[derive(Debug, Clone)]
pub struct Source {
    /// `learner`, `inference`, `actor`, `orchestrator`, …
    pub role: String,
    /// Distinguishes processes of one role, e.g. `actor-0`.
    pub instance: String,
    pub samples: Vec<Sample>,
}

impl Source {
    pub fn new(role: impl Into<String>, instance: impl Into<String>, samples: Vec<Sample>) -> Self {
        Self { role: role.into(), instance: instance.into(), samples }
    }
}

/// The merged samples, in order of first appearance (encode them with
/// [`crate::exposition::encode_samples`]).
pub fn aggregate(sources: &[Source]) -> Vec<Sample> {
    let mut out: Vec<Sample> = Vec::new();
    // (name, sorted labels) → index in `out`, for cumulative samples only.
    let mut sums: HashMap<(String, Vec<(String, String)>), usize> = HashMap::new();
    // Families whose kind was fixed by the first source that exposed them; a later
    // source declaring the same family differently is dropped (a name clash).
    let mut kinds: HashMap<String, MetricKind> = HashMap::new();
    for source in sources {
        for sample in &source.samples {
            let kind = *kinds.entry(sample.family.clone()).or_insert(sample.kind);
            if kind != sample.kind {
                tracing::warn!(
                    family = %sample.family,
                    role = %source.role,
                    instance = %source.instance,
                    "metric family declared with two types; dropping the later one"
                );
                continue;
            }
            // A summary's quantiles are not counts: they stay per source like gauges.
            if is_cumulative(sample) {
                let mut key_labels = sample.labels.clone();
                key_labels.sort();
                match sums.get(&(sample.name.clone(), key_labels.clone())) {
                    Some(&i) => out[i].value += sample.value,
                    None => {
                        sums.insert((sample.name.clone(), key_labels), out.len());
                        out.push(sample.clone());
                    }
                }
            } else {
                let mut s = sample.clone();
                if s.label("role").is_none() {
                    s.labels.push(("role".into(), source.role.clone()));
                }
                if s.label("instance").is_none() {
                    s.labels.push(("instance".into(), source.instance.clone()));
                }
                out.push(s);
            }
        }
    }
    out
}

/// A child's `/metrics` URL to scrape.
#[derive(Debug, Clone)]
pub struct Target {
    pub role: String,
    pub instance: String,
    pub url: String,
    /// What its counters do when it restarts (see [`crate::continuity`]).
    pub restart: Restart,
}

impl Target {
    pub fn new(role: impl Into<String>, instance: impl Into<String>, url: impl Into<String>) -> Self {
        Self { role: role.into(), instance: instance.into(), url: url.into(), restart: Restart::default() }
    }

    /// The target restores its counters when restarted (the learner, from its
    /// checkpoint) instead of counting from 0.
    pub fn restores_counts(mut self) -> Self {
        self.restart = Restart::RestoresCounts;
        self
    }
}

/// Name of the gauge [`AggregateView`] adds per target: 1 if its scrape succeeded
/// (Prometheus's own `up`, for the targets the orchestrator scrapes).
pub const SCRAPE_UP: &str = "roam_scrape_up";

/// The orchestrator's aggregate `/metrics`: scrapes every [`Target`] concurrently,
/// adds registries of its own process (the supervisor's metrics), and merges them.
/// Scrapes of one view never overlap (its callers — `/metrics`, `/status`, the
/// progress line — take turns): two overlapping scrapes can reach a child in the
/// opposite order of their start, and the older values applied last would read as
/// a counter drop, i.e. a restart that never happened.
/// A target that does not answer (restarting, not started yet) shows as
/// `roam_scrape_up{role,instance} 0` and keeps contributing its last counters; a
/// restarted target's counters continue from its predecessor's
/// ([`crate::continuity`]), so the merged counters never decrease.
#[derive(Clone)]
pub struct AggregateView {
    targets: Arc<Vec<Target>>,
    local: Vec<(String, String, Arc<Registry>)>,
    token: Option<Token>,
    timeout: Duration,
    continuity: Arc<Mutex<Continuity>>,
    /// Numbers the scrapes in the order they start (see [`Continuity::observe`]).
    scrapes: Arc<AtomicU64>,
    /// Held for a whole scrape, so the values reach [`Continuity`] in the order the
    /// children served them.
    one_at_a_time: Arc<tokio::sync::Mutex<()>>,
}

impl AggregateView {
    pub fn new(targets: Vec<Target>) -> Self {
        Self {
            targets: Arc::new(targets),
            local: Vec::new(),
            token: None,
            timeout: Duration::from_secs(2),
            continuity: Arc::default(),
            scrapes: Arc::default(),
            one_at_a_time: Arc::default(),
        }
    }

    /// Adds this process's own registry under `role`/`instance`.
    pub fn with_local(mut self, role: &str, instance: &str, registry: Arc<Registry>) -> Self {
        self.local.push((role.to_owned(), instance.to_owned(), registry));
        self
    }

    /// Token sent to the targets (when their `/metrics` require one).
    pub fn with_token(mut self, token: Option<Token>) -> Self {
        self.token = token;
        self
    }

    /// Per-target scrape timeout (default 2 s).
    pub fn with_timeout(mut self, timeout: Duration) -> Self {
        self.timeout = timeout;
        self
    }

    /// Scrapes and merges once.
    pub async fn collect(&self) -> Vec<Sample> {
        let _turn = self.one_at_a_time.lock().await;
        let seq = self.scrapes.fetch_add(1, Ordering::Relaxed);
        let mut set = tokio::task::JoinSet::new();
        for (i, t) in self.targets.iter().enumerate() {
            let (url, token, timeout) = (t.url.clone(), self.token.clone(), self.timeout);
            set.spawn(async move { (i, crate::client::scrape(&url, token.as_ref(), timeout).await) });
        }
        let mut scraped: Vec<Option<Vec<Sample>>> = vec![None; self.targets.len()];
        while let Some(joined) = set.join_next().await {
            let Ok((i, result)) = joined else { continue };
            match result {
                Ok(samples) => scraped[i] = Some(samples),
                Err(e) => tracing::debug!("scrape failed: {e}"),
            }
        }
        let mut sources = Vec::with_capacity(self.targets.len() + self.local.len() + 1);
        for (role, instance, registry) in &self.local {
            // Our own encoding always parses; an error here would be a bug, so skip loudly.
            match parse_exposition(&encode_registry(registry)) {
                Ok(samples) => sources.push(Source::new(role.clone(), instance.clone(), samples)),
                Err(e) => tracing::error!("own registry {role}/{instance}: {e}"),
            }
        }
        let mut up = Vec::with_capacity(self.targets.len());
        let mut continuity = self.continuity.lock().unwrap_or_else(|e| e.into_inner());
        for (t, samples) in self.targets.iter().zip(scraped) {
            up.push(Sample {
                name: SCRAPE_UP.into(),
                labels: vec![("role".into(), t.role.clone()), ("instance".into(), t.instance.clone())],
                value: if samples.is_some() { 1.0 } else { 0.0 },
                family: SCRAPE_UP.into(),
                kind: MetricKind::Gauge,
            });
            let key = format!("{}/{}", t.role, t.instance);
            let samples = match samples {
                Some(samples) => continuity.observe(&key, t.restart, seq, samples),
                None => continuity.retained(&key),
            };
            sources.push(Source::new(t.role.clone(), t.instance.clone(), samples));
        }
        drop(continuity);
        sources.push(Source::new("orchestrator", "orchestrator", up));
        aggregate(&sources)
    }

    /// [`Endpoints`] serving the merged exposition on `/metrics`.
    pub fn endpoints(self) -> Endpoints {
        Endpoints::metrics_fn(move || {
            let view = self.clone();
            async move { encode_samples(&view.collect().await) }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::exposition::{Samples, encode_samples, parse_exposition};

    fn src(role: &str, instance: &str, text: &str) -> Source {
        Source::new(role, instance, parse_exposition(text).unwrap())
    }

    #[test]
    fn sums_counters_and_histograms_keeps_gauges_per_source() {
        let a0 = "# TYPE roam_env_steps_total counter\nroam_env_steps_total 100\n\
                  # TYPE roam_episodes_total counter\nroam_episodes_total{outcome=\"success\"} 2\n\
                  # TYPE roam_success_rate gauge\nroam_success_rate 0.5\n";
        let a1 = "# TYPE roam_env_steps_total counter\nroam_env_steps_total 50\n\
                  # TYPE roam_episodes_total counter\nroam_episodes_total{outcome=\"success\"} 1\n\
                  roam_episodes_total{outcome=\"collision\"} 4\n\
                  # TYPE roam_success_rate gauge\nroam_success_rate 0.25\n";
        let inf = "# TYPE lat histogram\nlat_bucket{le=\"0.1\"} 3\nlat_bucket{le=\"+Inf\"} 4\nlat_sum 1\nlat_count 4\n";
        let inf2 = "# TYPE lat histogram\nlat_bucket{le=\"+Inf\"} 6\nlat_bucket{le=\"0.1\"} 1\nlat_sum 2\nlat_count 6\n";
        let sup =
            "# TYPE roam_process_restarts_total counter\nroam_process_restarts_total{role=\"actor\"} 2\n";
        let merged = aggregate(&[
            src("actor", "actor-0", a0),
            src("actor", "actor-1", a1),
            src("inference", "inference-0", inf),
            src("inference", "inference-1", inf2),
            src("orchestrator", "orchestrator", sup),
        ]);
        let s = Samples::new(parse_exposition(&encode_samples(&merged)).unwrap());
        assert_eq!(s.get("roam_env_steps_total", &[]), Some(150.0));
        assert_eq!(s.get("roam_episodes_total", &[("outcome", "success")]), Some(3.0));
        assert_eq!(s.get("roam_episodes_total", &[("outcome", "collision")]), Some(4.0));
        assert_eq!(s.get("roam_success_rate", &[("instance", "actor-0")]), Some(0.5));
        assert_eq!(s.get("roam_success_rate", &[("instance", "actor-1"), ("role", "actor")]), Some(0.25));
        assert_eq!(s.get("lat_bucket", &[("le", "0.1")]), Some(4.0));
        assert_eq!(s.get("lat_bucket", &[("le", "+Inf")]), Some(10.0));
        assert_eq!(s.get("lat_count", &[]), Some(10.0));
        // A counter that already has a `role` label keeps its own.
        assert_eq!(s.get("roam_process_restarts_total", &[("role", "actor")]), Some(2.0));
        // One TYPE line per family even though four sources contributed.
        let text = encode_samples(&merged);
        assert_eq!(text.matches("# TYPE lat histogram").count(), 1);
    }

    #[test]
    fn summary_quantiles_stay_per_source() {
        let text = "# TYPE s summary\ns{quantile=\"0.5\"} 0.2\ns_sum 3\ns_count 10\n";
        let merged = aggregate(&[src("a", "a-0", text), src("a", "a-1", text)]);
        let s = Samples::new(merged);
        assert_eq!(s.get("s_count", &[]), Some(20.0));
        assert_eq!(s.get("s", &[("quantile", "0.5"), ("instance", "a-1")]), Some(0.2));
        assert_eq!(s.matching("s", &[]).count(), 2);
    }

    #[test]
    fn label_order_does_not_split_a_sum() {
        let a = src("a", "a", "# TYPE c counter\nc{x=\"1\",y=\"2\"} 1\n");
        let b = src("b", "b", "# TYPE c counter\nc{y=\"2\",x=\"1\"} 2\n");
        let merged = aggregate(&[a, b]);
        assert_eq!(merged.len(), 1);
        assert_eq!(merged[0].value, 3.0);
    }

    #[test]
    fn conflicting_types_keep_the_first() {
        let a = src("a", "a", "# TYPE m counter\nm 1\n");
        let b = src("b", "b", "# TYPE m gauge\nm 5\n");
        let merged = aggregate(&[a, b]);
        assert_eq!(merged.len(), 1);
        assert_eq!(merged[0].value, 1.0);
    }
}
