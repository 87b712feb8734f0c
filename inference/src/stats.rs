//! Counters and histograms of the inference role, as plain atomics readable at any
//! time (tests, `bench transport`, `/status`), and — when built `with_metrics` — fed
//! into the role's `roam_telemetry::metrics::InferenceMetrics` as they happen
//! (`roam_inference_batch_size`, `roam_inference_latency_seconds`,
//! `roam_policy_version`, `roam_rejected_messages_total{reason}`), which the role
//! serves with `roam_telemetry::server::MetricsServer`; this crate serves no HTTP.
//! Everything is `Relaxed`: the figures are monitoring, not control.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use roam_proto::validate::{RejectCounters, RejectReason};
use roam_telemetry::metrics::InferenceMetrics;

/// Upper bounds of the batch-size histogram buckets (rows), Prometheus `le` style.
pub const BATCH_BUCKETS: [u64; 10] = [1, 2, 4, 8, 16, 32, 64, 128, 256, 512];
/// Upper bounds of the latency histogram buckets, in µs.
pub const LATENCY_BUCKETS_US: [u64; 12] = [5, 10, 25, 50, 100, 250, 500, 1_000, 2_500, 5_000, 10_000, 50_000];

/// A fixed-bucket histogram: per-bucket counts (non-cumulative; the last slot is +Inf), sum and count.
#[derive(Debug)]
pub struct Histogram<const N: usize> {
    bounds: [u64; N],
    counts: [AtomicU64; N],
    overflow: AtomicU64,
    sum: AtomicU64,
    count: AtomicU64,
}

impl<const N: usize> Histogram<N> {
    pub fn new(bounds: [u64; N]) -> Self {
        Histogram {
            bounds,
            counts: std::array::from_fn(|_| AtomicU64::new(0)),
            overflow: AtomicU64::new(0),
            sum: AtomicU64::new(0),
            count: AtomicU64::new(0),
        }
    }

    pub fn observe(&self, v: u64) {
        match self.bounds.iter().position(|&b| v <= b) {
            Some(i) => self.counts[i].fetch_add(1, Ordering::Relaxed),
            None => self.overflow.fetch_add(1, Ordering::Relaxed),
        };
        self.sum.fetch_add(v, Ordering::Relaxed);
        self.count.fetch_add(1, Ordering::Relaxed);
    }

    pub fn bounds(&self) -> &[u64; N] {
        &self.bounds
    }

    /// Cumulative counts per bound (Prometheus `_bucket{le=…}`), then the +Inf count.
    pub fn cumulative(&self) -> ([u64; N], u64) {
        let mut acc = 0;
        let c = std::array::from_fn(|i| {
            acc += self.counts[i].load(Ordering::Relaxed);
            acc
        });
        (c, acc + self.overflow.load(Ordering::Relaxed))
    }

    pub fn sum(&self) -> u64 {
        self.sum.load(Ordering::Relaxed)
    }

    pub fn count(&self) -> u64 {
        self.count.load(Ordering::Relaxed)
    }
}

/// Everything the inference role measures.
#[derive(Debug)]
pub struct InferenceStats {
    /// Network forward passes (one per batch).
    pub batches: AtomicU64,
    /// Answered requests.
    pub requests: AtomicU64,
    /// Answered observation rows.
    pub rows: AtomicU64,
    /// Weight versions swapped in.
    pub weight_swaps: AtomicU64,
    /// Weight sets that failed to load (wrong length for the network).
    pub weight_load_errors: AtomicU64,
    /// The policy version currently answering (`roam_policy_version`).
    pub policy_version: AtomicU64,
    /// Rows per batch (`roam_inference_batch_size`).
    pub batch_size: Histogram<10>,
    /// Per request, from taking it off the transport to its answer being sent, in µs
    /// (`roam_inference_latency_seconds` after dividing by 1e6).
    pub latency_us: Histogram<12>,
    /// Rejected messages by reason, shared with the transport endpoints.
    pub rejected: Arc<RejectCounters>,
    /// The Prometheus metrics these figures also go to, if the role serves any.
    pub metrics: Option<InferenceMetrics>,
    /// Rejections already copied into `metrics` (the counters are synced as deltas).
    exported_rejections: [AtomicU64; RejectReason::COUNT],
}

impl InferenceStats {
    pub fn new(rejected: Arc<RejectCounters>) -> Self {
        InferenceStats {
            batches: AtomicU64::new(0),
            requests: AtomicU64::new(0),
            rows: AtomicU64::new(0),
            weight_swaps: AtomicU64::new(0),
            weight_load_errors: AtomicU64::new(0),
            policy_version: AtomicU64::new(0),
            batch_size: Histogram::new(BATCH_BUCKETS),
            latency_us: Histogram::new(LATENCY_BUCKETS_US),
            rejected,
            metrics: None,
            exported_rejections: std::array::from_fn(|_| AtomicU64::new(0)),
        }
    }

    /// Stats that also feed the role's Prometheus metrics.
    pub fn with_metrics(rejected: Arc<RejectCounters>, metrics: InferenceMetrics) -> Self {
        InferenceStats { metrics: Some(metrics), ..Self::new(rejected) }
    }

    /// One answered batch of `rows` rows.
    pub fn observe_batch(&self, rows: usize) {
        self.batch_size.observe(rows as u64);
        if let Some(m) = &self.metrics {
            m.batch_size.observe(rows as f64);
        }
    }

    /// One answered request, `us` after it was taken off the transport.
    pub fn observe_latency_us(&self, us: u64) {
        self.latency_us.observe(us);
        if let Some(m) = &self.metrics {
            m.latency_seconds.observe(us as f64 * 1e-6);
        }
    }

    /// The version now answering.
    pub fn set_policy_version(&self, v: u64) {
        self.policy_version.store(v, Ordering::Relaxed);
        if let Some(m) = &self.metrics {
            m.policy_version.set(v as i64);
        }
    }

    /// The batching loop made progress (its `/healthz` heartbeat).
    pub fn beat(&self) {
        if let Some(m) = &self.metrics {
            m.heartbeat.beat();
        }
    }

    /// Copies rejections counted by the transport since the last call into the metrics.
    pub fn sync_rejections(&self) {
        let Some(m) = &self.metrics else { return };
        for (i, r) in RejectReason::ALL.iter().enumerate() {
            let now = self.rejected.get(*r);
            let before = self.exported_rejections[i].swap(now, Ordering::Relaxed);
            if now > before {
                m.rejected.inc_by(r.as_str(), now - before);
            }
        }
    }

    pub fn get(c: &AtomicU64) -> u64 {
        c.load(Ordering::Relaxed)
    }
}

impl Default for InferenceStats {
    fn default() -> Self {
        Self::new(Arc::new(RejectCounters::default()))
    }
}
