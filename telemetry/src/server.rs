//! The HTTP endpoint every roam process serves: `/metrics` (Prometheus text
//! exposition), `/status` (JSON from a callback) and `/healthz` (liveness and
//! readiness for the supervisor and Kubernetes).
//!
//! An axum router on a tokio listener, bound to 127.0.0.1 by default. Binding happens
//! in [`MetricsServer::bind`], before serving, so a port already in use is an
//! immediate, clear error instead of a silent background failure. Serving stops
//! gracefully when the [`CancellationToken`] is cancelled. With a [`Token`]
//! configured, `/metrics` and `/status` require `authorization: Bearer <token>`;
//! `/healthz` never does (probes carry no secrets). `/healthz` answers 503
//! `starting` until the process is ready, then 503 naming the first failing
//! liveness check ([`crate::health`]: the main loop's heartbeat, …), else 200.

use std::future::Future;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use axum::Router;
use axum::extract::State;
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use prometheus_client::registry::Registry;
use tokio_util::sync::CancellationToken;

use crate::auth::Token;
use crate::health::{HealthChecks, Heartbeat};
use crate::metrics::{CONTENT_TYPE, encode_registry};
use crate::tls::{ALPN_HTTP1, TlsContext};
use crate::tls_accept::TlsListener;

/// Where a metrics server listens unless configured otherwise (the port of the
/// OpenTelemetry Prometheus exporter convention; loopback only).
pub const DEFAULT_ADDR: &str = "127.0.0.1:9464";

pub type BoxFuture<T> = Pin<Box<dyn Future<Output = T> + Send>>;
type MetricsFn = Arc<dyn Fn() -> BoxFuture<String> + Send + Sync>;
type StatusFn = Arc<dyn Fn() -> BoxFuture<serde_json::Value> + Send + Sync>;

#[derive(Debug, Clone)]
pub struct ServerConfig {
    pub addr: SocketAddr,
    /// Bearer token required on `/metrics` and `/status`; `None` serves them openly.
    pub token: Option<Token>,
    /// Serve over TLS with this context's certificate (`tls.metrics_tls`); `None`: plain HTTP.
    pub tls: Option<TlsContext>,
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self { addr: DEFAULT_ADDR.parse().expect("valid default address"), token: None, tls: None }
    }
}

impl ServerConfig {
    pub fn new(addr: SocketAddr) -> Self {
        Self { addr, token: None, tls: None }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    #[error(
        "cannot serve metrics on {addr}: the port is already in use (another process holds it; \
         choose another address, e.g. port 0 for any free port)"
    )]
    AddrInUse { addr: SocketAddr },
    #[error("cannot serve metrics on {addr}: {source}")]
    Bind { addr: SocketAddr, source: std::io::Error },
    #[error("metrics server on {addr} failed: {source}")]
    Serve { addr: SocketAddr, source: std::io::Error },
    #[error("metrics over TLS (tls.metrics_tls): {0}")]
    Tls(String),
}

/// What the server answers with.
#[derive(Clone)]
pub struct Endpoints {
    metrics: MetricsFn,
    status: Option<StatusFn>,
    ready: Option<Arc<AtomicBool>>,
    checks: HealthChecks,
}

impl Endpoints {
    /// `/metrics` encodes `registry` on every scrape.
    pub fn registry(registry: Arc<Registry>) -> Self {
        Self::metrics_fn(move || {
            let registry = registry.clone();
            async move { encode_registry(&registry) }
        })
    }

    /// `/metrics` answers with whatever `f` produces (the orchestrator's aggregate
    /// view scrapes its children here).
    pub fn metrics_fn<F, Fut>(f: F) -> Self
    where
        F: Fn() -> Fut + Send + Sync + 'static,
        Fut: Future<Output = String> + Send + 'static,
    {
        Self {
            metrics: Arc::new(move || Box::pin(f())),
            status: None,
            ready: None,
            checks: HealthChecks::default(),
        }
    }

    /// `/status` answers with the JSON `f` produces (404 without one).
    pub fn with_status<F, Fut>(mut self, f: F) -> Self
    where
        F: Fn() -> Fut + Send + Sync + 'static,
        Fut: Future<Output = serde_json::Value> + Send + 'static,
    {
        self.status = Some(Arc::new(move || Box::pin(f())));
        self
    }

    /// `/healthz` answers 503 until `ready` is true (e.g. the learner after loading
    /// its checkpoint); without it, 200 as soon as the server runs.
    pub fn with_ready(mut self, ready: Arc<AtomicBool>) -> Self {
        self.ready = Some(ready);
        self
    }

    /// `/healthz` also fails (503 naming it) while `check` answers `Err(reason)`.
    pub fn with_check(
        mut self,
        name: impl Into<String>,
        check: impl Fn() -> Result<(), String> + Send + Sync + 'static,
    ) -> Self {
        self.checks.add(name, check);
        self
    }

    /// `/healthz` fails once `heartbeat` (the main loop's) is older than `limit`.
    pub fn with_heartbeat(mut self, heartbeat: Heartbeat, limit: std::time::Duration) -> Self {
        self.checks.add_heartbeat(heartbeat, limit);
        self
    }
}

#[derive(Clone)]
struct AppState {
    endpoints: Endpoints,
    token: Option<Token>,
}

impl AppState {
    fn authorized(&self, headers: &HeaderMap) -> bool {
        match &self.token {
            None => true,
            Some(t) => headers.get(header::AUTHORIZATION).is_some_and(|v| t.check_header(v.as_bytes())),
        }
    }
}

fn unauthorized() -> Response {
    (StatusCode::UNAUTHORIZED, [(header::WWW_AUTHENTICATE, "Bearer")], "missing or wrong bearer token\n")
        .into_response()
}

async fn metrics(State(state): State<AppState>, headers: HeaderMap) -> Response {
    if !state.authorized(&headers) {
        return unauthorized();
    }
    let body = (state.endpoints.metrics)().await;
    ([(header::CONTENT_TYPE, CONTENT_TYPE)], body).into_response()
}

async fn status(State(state): State<AppState>, headers: HeaderMap) -> Response {
    if !state.authorized(&headers) {
        return unauthorized();
    }
    match &state.endpoints.status {
        None => (StatusCode::NOT_FOUND, "no status on this endpoint\n").into_response(),
        Some(f) => {
            let value = f().await;
            let body = serde_json::to_string_pretty(&value).unwrap_or_else(|_| "{}".into());
            ([(header::CONTENT_TYPE, "application/json")], body + "\n").into_response()
        }
    }
}

async fn healthz(State(state): State<AppState>) -> Response {
    match &state.endpoints.ready {
        Some(r) if !r.load(Ordering::Acquire) => {
            (StatusCode::SERVICE_UNAVAILABLE, "starting\n").into_response()
        }
        _ => match state.endpoints.checks.run() {
            Ok(()) => (StatusCode::OK, "ok\n").into_response(),
            Err(reason) => {
                (StatusCode::SERVICE_UNAVAILABLE, format!("unhealthy: {reason}\n")).into_response()
            }
        },
    }
}

/// A bound, not yet serving, metrics server.
pub struct MetricsServer {
    listener: tokio::net::TcpListener,
    addr: SocketAddr,
    router: Router,
    tls: Option<(TlsContext, tokio_rustls::TlsAcceptor)>,
}

impl MetricsServer {
    /// Binds `config.addr` (port 0 picks a free port; see [`Self::local_addr`]).
    pub async fn bind(config: &ServerConfig, endpoints: Endpoints) -> Result<Self, ServerError> {
        let listener = tokio::net::TcpListener::bind(config.addr).await.map_err(|source| {
            if source.kind() == std::io::ErrorKind::AddrInUse {
                ServerError::AddrInUse { addr: config.addr }
            } else {
                ServerError::Bind { addr: config.addr, source }
            }
        })?;
        let addr = listener.local_addr().map_err(|source| ServerError::Bind { addr: config.addr, source })?;
        let tls = match &config.tls {
            Some(ctx) => {
                let acceptor = ctx.acceptor(ALPN_HTTP1).map_err(|e| ServerError::Tls(e.to_string()))?;
                Some((ctx.clone(), acceptor))
            }
            None => None,
        };
        let state = AppState { endpoints, token: config.token.clone() };
        let router = Router::new()
            .route("/metrics", get(metrics))
            .route("/status", get(status))
            .route("/healthz", get(healthz))
            .with_state(state);
        Ok(Self { listener, addr, router, tls })
    }

    /// The address actually bound.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Serves until `shutdown` is cancelled, then finishes in-flight requests.
    pub async fn serve(self, shutdown: CancellationToken) -> Result<(), ServerError> {
        let addr = self.addr;
        tracing::debug!(%addr, tls = self.tls.is_some(), "metrics server listening");
        let done = shutdown.clone().cancelled_owned();
        let r = match self.tls {
            Some((ctx, acceptor)) => {
                let l = TlsListener::new(self.listener, ctx, acceptor, shutdown);
                axum::serve(l, self.router).with_graceful_shutdown(done).await
            }
            None => axum::serve(self.listener, self.router).with_graceful_shutdown(done).await,
        };
        r.map_err(|source| ServerError::Serve { addr, source })
    }

    /// [`Self::serve`] on a tokio task.
    pub fn spawn(self, shutdown: CancellationToken) -> tokio::task::JoinHandle<Result<(), ServerError>> {
        tokio::spawn(self.serve(shutdown))
    }
}
