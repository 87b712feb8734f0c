//! roam's telemetry and operations plumbing, shared by every role and the
//! orchestrator (docs/architecture.md):
//!
//! - [`metrics`]: roam's Prometheus metrics (names in deploy/README.md) as one set per role
//!   ([`ActorMetrics`], [`LearnerMetrics`], [`InferenceMetrics`], [`SupervisorMetrics`]);
//! - [`success_rate`]: the paper's sliding 50-episode success-rate window;
//! - [`server`]: the `/metrics`, `/status`, `/healthz` HTTP server; [`health`]: the
//!   liveness checks of `/healthz` (the main loop's [`Heartbeat`], named checks);
//! - [`client`]: the GET client that polls health and scrapes metrics;
//! - [`exposition`] and [`aggregate`]: parse children's expositions and merge them
//!   into the orchestrator's aggregate view; [`continuity`] keeps its counters
//!   monotonic over missed scrapes and restarted children;
//! - [`auth`]: the shared bearer token for gRPC (tonic interceptors) and `/metrics`;
//! - [`tls`]: rustls server and client configurations from the `[tls]` files, the
//!   handshake failure reasons and their counter; [`tls_accept`]: handshakes on a
//!   listening socket (gRPC servers, the metrics server).
//!
//! Async code here runs on tokio; nothing in it is on a training hot path.

pub mod aggregate;
pub mod auth;
pub mod client;
pub mod continuity;
pub mod exposition;
pub mod health;
pub mod metrics;
pub mod server;
pub mod success_rate;
pub mod tls;
pub mod tls_accept;

pub use aggregate::{AggregateView, Source, Target, aggregate};
pub use auth::{ClientAuth, ServerAuth, Token};
pub use client::{http_get, scrape};
pub use exposition::{MetricKind, Sample, Samples, encode_samples, parse_exposition};
pub use health::{HealthChecks, Heartbeat};
pub use metrics::{
    ActorMetrics, InferenceMetrics, LearnerMetrics, RejectedMessages, SupervisorMetrics, TransitionsDropped,
    encode_registry, names,
};
pub use prometheus_client::registry::Registry;
pub use server::{Endpoints, MetricsServer, ServerConfig, ServerError};
pub use success_rate::SuccessWindow;
pub use tls::{FailureReason, TlsContext, TlsError, TlsFailures, TlsFiles};
pub use tokio_util::sync::CancellationToken;
