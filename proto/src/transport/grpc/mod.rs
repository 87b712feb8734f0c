//! gRPC transport (tonic) between any hosts: what both gRPC links share.
//!
//! Servers: [`serve_inference`] and [`serve_learner`] bind their address first (a port
//! in use is a [`TransportError::Bind`] at once, never a hang), start tonic with the
//! gRPC health service (`grpc.health.v1.Health`, SERVING for the role's service and
//! for `""`) on a small tokio runtime owned by the returned endpoint, and stop when the
//! shutdown token is cancelled or the endpoint is dropped. Handlers validate every
//! message ([`crate::validate::Gate`]) and answer a bad one with `INVALID_ARGUMENT`
//! (the reason label first), which ends that stream; they hand good ones to the
//! synchronous role through channels.
//!
//! With a token (`TransportConfig::token`) the servers refuse calls to roam's services
//! that lack it (`UNAUTHENTICATED`, counted as `unauthenticated`; the health service
//! stays open for probes) and the clients send it ([`super::auth`]).
//!
//! Clients: [`GrpcActionClient`] drives its stream on a current-thread runtime inside
//! `act` (no cross-thread wake-up on the round trip); [`GrpcTransitionSink`] and
//! [`GrpcWeightsSource`] keep a one-worker runtime so their streams progress in the
//! background.
//!
//! Liveness: every connection, client and server side, runs HTTP/2 keepalive
//! ([`KEEPALIVE`]), so a peer that goes silent without closing (a frozen process, a
//! dropped network path) is noticed within `interval + timeout` and its calls fail as
//! [`TransportError::Unavailable`] instead of waiting forever.
//!
//! Errors: [`from_status`] and [`connect_error`] are the one place where a gRPC status
//! or a tonic transport error becomes a [`TransportError`].
//!
//! Limits: each server caps a message at about twice the largest legitimate one of
//! the configured dimensions and a connection at a few concurrent streams
//! ([`caps`]); an oversize message is refused before its body is read and counted
//! as `too_large`.
//!
//! TLS: with a [`TlsContext`](roam_telemetry::TlsContext) in the [`Access`] the
//! servers handshake every connection and the clients dial through a TLS connector
//! ([`secure`]); a refused certificate is counted
//! (`roam_tls_handshake_failures_total{reason}`) and a client's error names the reason.
//! A server refuses to listen beyond loopback without TLS and a token
//! ([`Access::check_bind`]) unless `tls.allow_insecure_remote`.
//!
//! Files: this module (runtime, binding, channels, keepalive, error mapping),
//! [`caps`] (message and stream limits), [`inference`] (the Act link), [`learner`]
//! (the learner's server and the Weights link), [`push`] (the acknowledged
//! transitions link, `PushAcked`, both ends), [`secure`] (TLS on both sides).

pub mod caps;
mod inference;
#[cfg(test)]
mod keepalive_tests;
mod learner;
mod push;
mod secure;

use std::net::SocketAddr;
use std::time::Duration;

use tokio::runtime::Runtime;
use tokio::sync::watch;
use tonic::{Code, Status};

pub use super::tls::Access;
use super::{RunEnd, TransportError};
use crate::validate::{RejectReason, Rejection};

pub use inference::{GrpcActionClient, GrpcObsEndpoint, serve_inference, serve_inference_secured};
pub use learner::{
    DEFAULT_PUSH_WINDOW, GrpcTransitionSource, GrpcWeightsPublisher, GrpcWeightsSource, Intake,
    serve_learner, serve_learner_secured,
};
pub use push::GrpcTransitionSink;

/// Largest gRPC message a roam *client* sends or accepts (its own data, or its
/// server's answers); servers cap what they accept by the configured dimensions
/// ([`caps::MessageCaps`]).
pub const MAX_MESSAGE_BYTES: usize = 256 << 20;

/// HTTP/2 keepalive of a connection: after `interval` without receiving anything, send
/// a PING; no answer within `timeout` closes the connection and fails its calls.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KeepAlive {
    pub interval: Duration,
    pub timeout: Duration,
}

/// The keepalive of every roam gRPC link, both sides: a silent peer is noticed within
/// 15 s. The interval is short enough to notice in seconds and long enough to cost
/// nothing (one 8-byte PING per idle connection every 5 s; a busy connection sends
/// none, hyper pings only after `interval` without reading). The 10 s timeout leaves a
/// loaded peer (the learner on a shared 2-core machine, a large weights message in
/// flight) ample time to answer: a PING is answered by the connection task, not by
/// the role's compute thread. Both ends are tonic/hyper, which accept client PINGs
/// at this rate (no `too_many_pings` policy as in grpc-go servers).
pub const KEEPALIVE: KeepAlive =
    KeepAlive { interval: Duration::from_secs(5), timeout: Duration::from_secs(10) };

/// `what` at `addr` on `link`, as errors name a peer: `the learner at 127.0.0.1:9462 (Push)`.
pub(crate) fn peer(what: &str, addr: &str, link: &str) -> String {
    format!("the {what} at {addr} ({link})")
}

/// Waits until the learner says how its run ended: `Ok` when it finished on purpose,
/// else the `UNAVAILABLE` status that names the failure.
async fn run_end(mut ended: watch::Receiver<Option<RunEnd>>) -> Result<(), Status> {
    let end = ended.wait_for(Option::is_some).await.map(|e| e.clone()).ok().flatten();
    match end {
        Some(RunEnd::Finished) => Ok(()),
        Some(RunEnd::Failed(why)) => Err(Status::unavailable(format!("the learner failed: {why}"))),
        Some(RunEnd::Stopped) => {
            Err(Status::unavailable("the learner was stopped before the end of its run"))
        }
        None => Err(Status::unavailable("the learner stopped without ending the run")),
    }
}

/// Maps a gRPC status from `peer` to the variant of its meaning.
///
/// - `INVALID_ARGUMENT` led by a reason label: the peer rejected our message.
/// - `UNAUTHENTICATED`, `PERMISSION_DENIED`: our token was refused.
/// - `UNAVAILABLE`, `CANCELLED`, `ABORTED`, `DEADLINE_EXCEEDED`, `UNKNOWN`, `INTERNAL`:
///   the peer failed or the connection broke. tonic reports a reset or closed
///   connection, an h2 stream error and an expired keepalive with these codes.
/// - anything else (`UNIMPLEMENTED`, `NOT_FOUND`, an unlabelled `INVALID_ARGUMENT`,
///   `RESOURCE_EXHAUSTED` for an oversized message, ...): not what a roam peer
///   sends, a protocol violation.
pub(crate) fn from_status(peer: &str, s: Status) -> TransportError {
    let detail = format!("{:?}: {}", s.code(), s.message());
    match s.code() {
        Code::InvalidArgument => {
            let label = s.message().split(':').next().unwrap_or("");
            match RejectReason::ALL.iter().copied().find(|r| r.as_str() == label) {
                Some(reason) => Rejection::new(reason, format!("by {peer}: {}", s.message())).into(),
                None => TransportError::protocol(peer, detail),
            }
        }
        Code::Unauthenticated | Code::PermissionDenied => TransportError::Unauthenticated {
            peer: peer.into(),
            detail: format!("{} (set the run's token: [auth])", s.message()),
        },
        Code::Unavailable
        | Code::Cancelled
        | Code::Aborted
        | Code::DeadlineExceeded
        | Code::Unknown
        | Code::Internal => TransportError::unavailable(peer, detail),
        // A server without the call: most often a roam of another release (one
        // without `Learner.PushAcked`, say) on the other host.
        Code::Unimplemented => TransportError::protocol(
            peer,
            format!("{detail} (the peer does not serve this call: run the same roam release on every host)"),
        ),
        _ => TransportError::protocol(peer, detail),
    }
}

/// Maps a failure to connect to `peer` (refused, unreachable, timed out): the peer is
/// unavailable. The full error chain is kept (tonic's top-level message alone says
/// only "transport error").
pub(crate) fn connect_error(peer: &str, e: tonic::transport::Error) -> TransportError {
    TransportError::unavailable(peer, format!("cannot connect: {e:?}"))
}

/// Calls `attempt` until it succeeds or `timeout` has passed, with back-off between
/// tries (doubling from `first`, at most 0.5 s); returns the last error. Each try is
/// given at most 5 s (and at least 0.1 s): one made while a partition lasts would
/// otherwise wait out its SYN retries long after the link healed. How both actor
/// links reopen a broken stream (Act, Push).
pub(crate) fn retry_until<T>(
    timeout: Duration,
    first: Duration,
    mut attempt: impl FnMut(Duration) -> Result<T, TransportError>,
) -> Result<T, TransportError> {
    let deadline = std::time::Instant::now() + timeout;
    let mut backoff = first;
    loop {
        let left = deadline.saturating_duration_since(std::time::Instant::now());
        match attempt(left.clamp(Duration::from_millis(100), Duration::from_secs(5))) {
            Ok(v) => return Ok(v),
            Err(e) if std::time::Instant::now() >= deadline => return Err(e),
            Err(_) => std::thread::sleep(backoff.min(left)),
        }
        backoff = (backoff * 2).min(Duration::from_millis(500));
    }
}

pub(crate) fn runtime(workers: usize, name: &str) -> Result<Runtime, TransportError> {
    let mut b = if workers == 0 {
        tokio::runtime::Builder::new_current_thread()
    } else {
        let mut b = tokio::runtime::Builder::new_multi_thread();
        b.worker_threads(workers);
        b
    };
    b.enable_all()
        .thread_name(name)
        .build()
        .map_err(|e| TransportError::Local(format!("starting the {name} runtime: {e}")))
}

/// Binds `addr` (e.g. `127.0.0.1:0` for an ephemeral port) inside `rt`.
pub(crate) fn bind(
    rt: &Runtime,
    addr: &str,
) -> Result<(tokio::net::TcpListener, SocketAddr), TransportError> {
    let err = |source| TransportError::Bind { addr: addr.into(), source };
    let std_listener = std::net::TcpListener::bind(addr).map_err(err)?;
    std_listener.set_nonblocking(true).map_err(err)?;
    let local = std_listener.local_addr().map_err(err)?;
    let _guard = rt.enter();
    let l = tokio::net::TcpListener::from_std(std_listener).map_err(err)?;
    Ok((l, local))
}

/// Accepted connections with TCP_NODELAY: without it Nagle's algorithm and delayed ACKs
/// hold small answers back for ~40 ms.
pub(crate) fn incoming(l: tokio::net::TcpListener) -> tonic::transport::server::TcpIncoming {
    tonic::transport::server::TcpIncoming::from(l).with_nodelay(Some(true))
}

/// A server builder with roam's settings: TCP_NODELAY and server-side keepalive, so a
/// client that goes silent is dropped and its stream handlers end.
pub(crate) fn server_builder(keepalive: KeepAlive) -> tonic::transport::Server {
    tonic::transport::Server::builder()
        .tcp_nodelay(true)
        .http2_keepalive_interval(Some(keepalive.interval))
        .http2_keepalive_timeout(Some(keepalive.timeout))
}

/// The URI tonic dials: `http://` also under TLS, which roam's own connector does
/// (tonic would refuse `https://` without its TLS config).
fn endpoint_url(addr: &str) -> String {
    let bare = addr.strip_prefix("https://").or_else(|| addr.strip_prefix("http://")).unwrap_or(addr);
    format!("http://{bare}")
}

/// Connects a channel to `peer` at `addr` with client-side keepalive (PINGs also while
/// no call is open, so a silent server is noticed before the next call hangs), over
/// TLS when `tls` is set.
pub(crate) async fn connect_channel(
    peer: &str,
    addr: &str,
    timeout: Duration,
    keepalive: KeepAlive,
    tls: Option<&std::sync::Arc<roam_telemetry::TlsContext>>,
) -> Result<tonic::transport::Channel, TransportError> {
    let ep = tonic::transport::Endpoint::from_shared(endpoint_url(addr))
        .map_err(|e| TransportError::Config(format!("{addr:?} is not a gRPC address: {e}")))?
        .connect_timeout(timeout)
        .tcp_nodelay(true)
        .http2_keep_alive_interval(keepalive.interval)
        .keep_alive_timeout(keepalive.timeout)
        .keep_alive_while_idle(true);
    secure::connect(ep, peer, tls).await
}
