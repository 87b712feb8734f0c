//! The learner's gRPC links: `Push` (actors' transitions, client streaming, kept for
//! older actors), `PushAcked` (the same, acknowledged per batch: [`super::push`],
//! where roam's actor client lives) and `Weights` (server streaming to the inference
//! server), the server that carries them, and the Weights client.
//!
//! A learner that finished its run (its budget reached) ends every Push call with its
//! summary and every Weights stream cleanly, so an actor and the inference server can
//! tell that ([`TransportError::Finished`]) from a learner that vanished
//! ([`TransportError::Unavailable`]). When the learner stops, the Push handlers and
//! Weights streams hold until it says how its run ended
//! ([`TransitionSource::end_run`], after its final checkpoint): `Finished` answers
//! with the summary (a clean end), a failure, a stop before the budget (SIGTERM) or a
//! source dropped without saying with `UNAVAILABLE` naming the reason, which the
//! other side reads as a learner that will be restarted.

use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::mpsc as std_mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use futures::Stream;
use roam_telemetry::Token;
use tokio::runtime::Runtime;
use tokio::sync::{mpsc, watch};
use tokio_stream::wrappers::ReceiverStream;
use tonic::service::interceptor::InterceptedService;
use tonic::{Request, Response, Status, Streaming};

use super::caps::{MAX_STREAMS_PER_CONNECTION, MessageCaps};
use super::push::{AckStream, AckedIngest, serve_push_acked};
use super::{
    Access, KEEPALIVE, KeepAlive, MAX_MESSAGE_BYTES, bind, connect_channel, from_status, run_end, runtime,
};
use crate::pb::{self, learner_client::LearnerClient, learner_server::LearnerServer};
use crate::transport::acks::AckTable;
use crate::transport::auth::{RequireToken, SendToken};
use crate::transport::{
    CancellationToken, RunEnd, TransitionSource, TransportError, WeightsPublisher, WeightsSource,
    WeightsUpdate, tally, weights_message,
};
use crate::validate::{Gate, Limits, RejectCounters, WeightsGate};

/// HTTP/2 receive window of each Push stream of the learner's server, in bytes, by
/// default (`transport.push_window_kib`; see `serve_learner_service`).
pub const DEFAULT_PUSH_WINDOW: u32 = 128 * 1024;

/// What the learner's server takes in before the actors feel back-pressure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Intake {
    /// Validated batches waiting for the learner (`transport.transitions_queue`).
    pub queue: usize,
    /// HTTP/2 receive window of each Push stream, bytes (`transport.push_window_kib`).
    pub push_window: u32,
}

impl Intake {
    /// `queue` batches and the default window.
    pub fn queue(queue: usize) -> Intake {
        Intake { queue, push_window: DEFAULT_PUSH_WINDOW }
    }
}

/// How long [`TransitionSource::end_run`] lets the server deliver the answers before
/// its runtime goes (a graceful stop of connections whose calls all ended).
const DRAIN: Duration = Duration::from_secs(2);

// ---------------------------------------------------------------- server

struct LearnerSvc {
    to_learner: mpsc::Sender<pb::TransitionBatch>,
    weights: watch::Receiver<Option<Arc<pb::Weights>>>,
    limits: Limits,
    counters: Arc<RejectCounters>,
    stop: CancellationToken,
    /// How the run ended, set by [`TransitionSource::end_run`]; the sender dropped
    /// without a value means the learner failed.
    ended: watch::Receiver<Option<RunEnd>>,
    /// The highest seq taken per actor incarnation, shared by all `PushAcked` calls.
    table: Arc<Mutex<AckTable>>,
}

impl LearnerSvc {
    /// The answer to a Push call the learner stopped reading: waits until the learner
    /// says how its run ended, then the summary (on purpose) or UNAVAILABLE (failed).
    async fn outcome(&self, summary: pb::PushSummary) -> Result<Response<pb::PushSummary>, Status> {
        run_end(self.ended.clone()).await.map(|()| Response::new(summary))
    }
}

type WeightsStream = Pin<Box<dyn Stream<Item = Result<pb::Weights, Status>> + Send>>;

/// Sends every weights version newer than `have` down one `Weights` stream until the
/// learner stops, then ends the stream with how its run ended: a clean end when it
/// finished on purpose (the inference side reads it as [`TransportError::Finished`]),
/// `UNAVAILABLE` when it failed (the inference server keeps serving and reconnects
/// to the restarted learner).
async fn stream_weights(
    mut have: u64,
    mut rx: watch::Receiver<Option<Arc<pb::Weights>>>,
    tx: mpsc::Sender<Result<pb::Weights, Status>>,
    stop: CancellationToken,
    ended: watch::Receiver<Option<RunEnd>>,
) {
    loop {
        let latest = rx.borrow_and_update().clone();
        if let Some(w) = latest
            && w.version > have
        {
            have = w.version;
            if tx.send(Ok((*w).clone())).await.is_err() {
                return; // nobody reads the stream any more
            }
        }
        tokio::select! {
            _ = stop.cancelled() => break,
            changed = rx.changed() => if changed.is_err() { break },
        }
    }
    if let Err(status) = run_end(ended).await {
        let _ = tx.send(Err(status)).await;
    }
}

#[tonic::async_trait]
impl pb::learner_server::Learner for LearnerSvc {
    async fn push(
        &self,
        req: Request<Streaming<pb::TransitionBatch>>,
    ) -> Result<Response<pb::PushSummary>, Status> {
        let mut inbound = req.into_inner();
        let mut summary = pb::PushSummary::default();
        let mut gate = Gate::new(self.limits.clone(), self.counters.clone());
        loop {
            let next = tokio::select! {
                _ = self.stop.cancelled() => break,
                m = inbound.message() => m.map_err(|s| super::caps::oversize(s, &self.counters))?,
            };
            // The actor ended its stream: the call's normal end.
            let Some(m) = next else { return Ok(Response::new(summary)) };
            gate.transitions(Some(0), &m).map_err(|r| r.to_status())?;
            tally(&mut summary, &m);
            // Awaiting the bounded queue is the back-pressure: HTTP/2 flow control stops the actor.
            let sent = tokio::select! {
                _ = self.stop.cancelled() => false,
                r = self.to_learner.send(m) => r.is_ok(),
            };
            if !sent {
                break; // the learner stopped ingesting
            }
        }
        self.outcome(summary).await
    }

    type PushAckedStream = AckStream;

    async fn push_acked(
        &self,
        req: Request<Streaming<pb::TransitionBatch>>,
    ) -> Result<Response<AckStream>, Status> {
        let ctx = AckedIngest {
            to_learner: self.to_learner.clone(),
            limits: self.limits.clone(),
            counters: self.counters.clone(),
            stop: self.stop.clone(),
            ended: self.ended.clone(),
            table: self.table.clone(),
        };
        Ok(Response::new(serve_push_acked(ctx, req.into_inner())))
    }

    type WeightsStream = WeightsStream;

    async fn weights(&self, req: Request<pb::WeightsRequest>) -> Result<Response<WeightsStream>, Status> {
        let (tx, out) = mpsc::channel(2);
        let have = req.into_inner().have_version;
        tokio::spawn(stream_weights(have, self.weights.clone(), tx, self.stop.clone(), self.ended.clone()));
        Ok(Response::new(Box::pin(ReceiverStream::new(out))))
    }
}

/// Starts the gRPC learner server (Push + Weights + health) on `addr`. `queue` is how
/// many validated transition batches wait for the learner before actors feel back-pressure.
pub fn serve_learner(
    addr: &str,
    limits: Limits,
    counters: Arc<RejectCounters>,
    queue: usize,
    shutdown: CancellationToken,
    token: Option<Token>,
) -> Result<(GrpcTransitionSource, GrpcWeightsPublisher, SocketAddr), TransportError> {
    let intake = Intake::queue(queue);
    serve_learner_with(addr, limits, counters, intake, shutdown, &Access::token(token), KEEPALIVE)
}

/// [`serve_learner`] guarded by `access` (token, TLS, the non-loopback rule), taking
/// in what `intake` says.
pub fn serve_learner_secured(
    addr: &str,
    limits: Limits,
    counters: Arc<RejectCounters>,
    intake: Intake,
    shutdown: CancellationToken,
    access: &Access,
) -> Result<(GrpcTransitionSource, GrpcWeightsPublisher, SocketAddr), TransportError> {
    serve_learner_with(addr, limits, counters, intake, shutdown, access, KEEPALIVE)
}

/// [`serve_learner_secured`] with a given keepalive (tests use a short one).
pub(super) fn serve_learner_with(
    addr: &str,
    limits: Limits,
    counters: Arc<RejectCounters>,
    intake: Intake,
    shutdown: CancellationToken,
    access: &Access,
    keepalive: KeepAlive,
) -> Result<(GrpcTransitionSource, GrpcWeightsPublisher, SocketAddr), TransportError> {
    access.check_bind("transport.learner_addr", addr)?;
    let tls = super::secure::server_tls(access.tls.as_ref())?;
    let token = access.token.clone();
    let rt = Arc::new(runtime(1, "roam-grpc-learner")?);
    let (listener, local) = bind(&rt, addr)?;
    let (to_learner, from_actors) = mpsc::channel(intake.queue.max(1));
    let (wtx, wrx) = watch::channel(None);
    let (end_tx, ended) = watch::channel(None);
    let stop = shutdown.child_token();
    let auth = RequireToken::new(token, counters.clone());
    let caps = MessageCaps::for_limits(&limits);
    let svc = LearnerServer::new(LearnerSvc {
        to_learner,
        weights: wrx,
        limits,
        counters,
        stop: stop.clone(),
        ended,
        table: Arc::default(),
    })
    .max_decoding_message_size(caps.transitions)
    .max_encoding_message_size(caps.weights);
    let svc = InterceptedService::new(svc, auth);
    let server =
        rt.spawn(serve_learner_service(svc, listener, tls, keepalive, intake.push_window, stop.clone()));
    tracing::info!(%local, "learner gRPC server listening");
    let guard = Arc::new(StopOnDrop(stop));
    let source = GrpcTransitionSource {
        rx: from_actors,
        rt: rt.clone(),
        end_tx,
        server: Some(server),
        guard: guard.clone(),
    };
    Ok((source, GrpcWeightsPublisher { tx: wtx, _rt: rt, _guard: guard }, local))
}

/// The learner's gRPC server with grpc.health until `stop`.
async fn serve_learner_service(
    svc: InterceptedService<LearnerServer<LearnerSvc>, RequireToken>,
    listener: tokio::net::TcpListener,
    tls: super::secure::ServerTls,
    keepalive: KeepAlive,
    push_window: u32,
    stop: CancellationToken,
) {
    let (reporter, health) = tonic_health::server::health_reporter();
    reporter.set_serving::<LearnerServer<LearnerSvc>>().await;
    reporter.set_service_status("", tonic_health::ServingStatus::Serving).await;
    // Small HTTP/2 receive windows: every transition buffered between an actor and
    // the learner is policy lag. hyper's default 1 MiB stream window holds ~5,000
    // transitions per actor, which let the lag grow without bound; the default
    // 128 KiB keeps a few push batches in flight, and flow control stops the actor
    // beyond that. A window also caps a stream at window / RTT bytes per second, so
    // links with a long round trip need a larger one (`transport.push_window_kib`).
    let router = super::server_builder(keepalive)
        .initial_stream_window_size(push_window)
        .initial_connection_window_size(push_window.saturating_mul(4))
        .max_concurrent_streams(MAX_STREAMS_PER_CONNECTION)
        .add_service(health)
        .add_service(svc);
    if let Err(e) = super::secure::serve(router, listener, tls, stop).await {
        tracing::error!("learner gRPC server failed: {e}");
    }
}

struct StopOnDrop(CancellationToken);
impl Drop for StopOnDrop {
    fn drop(&mut self) {
        self.0.cancel();
    }
}

/// The learner's side of the gRPC transitions flow (already validated by the handler).
pub struct GrpcTransitionSource {
    rx: mpsc::Receiver<pb::TransitionBatch>,
    rt: Arc<Runtime>,
    /// How the run ended, for the Push handlers (dropped unset: the learner failed).
    end_tx: watch::Sender<Option<RunEnd>>,
    server: Option<tokio::task::JoinHandle<()>>,
    guard: Arc<StopOnDrop>,
}

impl TransitionSource for GrpcTransitionSource {
    fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<pb::TransitionBatch>, TransportError> {
        if let Ok(m) = self.rx.try_recv() {
            return Ok(Some(m));
        }
        let rx = &mut self.rx;
        match self.rt.block_on(async { tokio::time::timeout(timeout, rx.recv()).await }) {
            Err(_) => Ok(None),
            Ok(Some(m)) => Ok(Some(m)),
            Ok(None) => Err(TransportError::Local("the learner gRPC server stopped".into())),
        }
    }

    /// Answers every held Push call with `end`, stops the server and gives it
    /// [`DRAIN`] to deliver the answers before the runtime goes with this source.
    fn end_run(&mut self, end: &RunEnd) {
        self.end_tx.send_replace(Some(end.clone()));
        self.guard.0.cancel();
        if let Some(server) = self.server.take() {
            let _ = self.rt.block_on(async { tokio::time::timeout(DRAIN, server).await });
        }
    }
}

/// The learner's side of the gRPC weights flow: every `Weights` stream sends the newest version.
pub struct GrpcWeightsPublisher {
    tx: watch::Sender<Option<Arc<pb::Weights>>>,
    _rt: Arc<Runtime>,
    _guard: Arc<StopOnDrop>,
}

impl WeightsPublisher for GrpcWeightsPublisher {
    fn publish(&mut self, version: u64, flat: &[f32]) -> Result<(), TransportError> {
        self.tx.send_replace(Some(Arc::new(weights_message(version, flat))));
        Ok(())
    }
}

// ---------------------------------------------------------------- Weights client

/// The inference server's gRPC weights source: a `Weights` stream kept open (reconnecting
/// with back-off) by a background task, validated on arrival.
pub struct GrpcWeightsSource {
    /// Weights as they arrive; an `Err` (the learner finished its run) is the last item.
    rx: std_mpsc::Receiver<Result<pb::Weights, TransportError>>,
    /// Set (peer, detail) once the learner said its run finished: every later call says so.
    finished: Option<(String, String)>,
    gate: WeightsGate,
    stop: CancellationToken,
    _rt: Runtime,
}

impl Drop for GrpcWeightsSource {
    fn drop(&mut self) {
        self.stop.cancel();
    }
}

/// Follows one `Weights` stream until it ends (`Ok(true)`: the learner finished its
/// run, which it says by ending the stream cleanly; `Ok(false)`: nobody reads any
/// more) or fails (a learner that failed ends it with `UNAVAILABLE`); `have` tracks
/// the newest version received.
async fn follow_weights(
    peer: &str,
    addr: &str,
    auth: SendToken,
    tls: Option<&Arc<roam_telemetry::TlsContext>>,
    have: &mut u64,
    tx: &std_mpsc::Sender<Result<pb::Weights, TransportError>>,
) -> Result<bool, TransportError> {
    let ch = connect_channel(peer, addr, Duration::from_secs(2), KEEPALIVE, tls).await?;
    let mut client = LearnerClient::with_interceptor(ch, auth).max_decoding_message_size(MAX_MESSAGE_BYTES);
    let request = pb::WeightsRequest { have_version: *have };
    let mut stream = client.weights(request).await.map_err(|s| from_status(peer, s))?.into_inner();
    while let Some(w) = stream.message().await.map_err(|s| from_status(peer, s))? {
        *have = (*have).max(w.version);
        if tx.send(Ok(w)).is_err() {
            return Ok(false);
        }
    }
    Ok(true)
}

/// Keeps a `Weights` stream open until `stop`, reconnecting with back-off.
async fn keep_following(
    addr: String,
    auth: SendToken,
    tls: Option<Arc<roam_telemetry::TlsContext>>,
    tx: std_mpsc::Sender<Result<pb::Weights, TransportError>>,
    stop: CancellationToken,
) {
    let peer = super::peer("learner", &addr, "Weights");
    let mut have = 0u64;
    let mut backoff = Duration::from_millis(50);
    let mut last_refusal: Option<Instant> = None;
    while !stop.is_cancelled() {
        tokio::select! {
            _ = stop.cancelled() => break,
            r = follow_weights(&peer, &addr, auth.clone(), tls.as_ref(), &mut have, &tx) => match r {
                // Refused credentials (token, certificate) do not heal by retrying: say so (every 30 s),
                // or the server would serve its initial weights in silence.
                Err(e @ TransportError::Unauthenticated { .. }) => {
                    if last_refusal.is_none_or(|t| t.elapsed() >= Duration::from_secs(30)) {
                        last_refusal = Some(Instant::now());
                        tracing::warn!("weights stream: {e}");
                    }
                }
                Err(e) => tracing::debug!("weights stream: {e}"),
                Ok(true) => {
                    let _ = tx.send(Err(TransportError::finished(&peer, "the learner finished its run")));
                    break;
                }
                Ok(false) => break,
            },
        }
        tokio::select! {
            _ = stop.cancelled() => break,
            _ = tokio::time::sleep(backoff) => {},
        }
        backoff = (backoff * 2).min(Duration::from_secs(2));
    }
}

impl GrpcWeightsSource {
    /// Subscribes to the learner at `addr`. Does not wait for the learner to be up.
    pub fn connect(
        addr: &str,
        limits: Limits,
        counters: Arc<RejectCounters>,
        shutdown: CancellationToken,
        token: Option<&Token>,
    ) -> Result<Self, TransportError> {
        Self::connect_secured(addr, limits, counters, shutdown, &Access::token(token.cloned()))
    }

    /// [`GrpcWeightsSource::connect`] guarded by `access` (its token, over TLS if set).
    pub fn connect_secured(
        addr: &str,
        limits: Limits,
        counters: Arc<RejectCounters>,
        shutdown: CancellationToken,
        access: &Access,
    ) -> Result<Self, TransportError> {
        let rt = runtime(1, "roam-grpc-weights")?;
        let (tx, rx) = std_mpsc::channel();
        let stop = shutdown.child_token();
        let auth = SendToken::new(access.token.as_ref());
        rt.spawn(keep_following(addr.to_string(), auth, access.tls.clone(), tx, stop.clone()));
        Ok(GrpcWeightsSource { rx, finished: None, gate: WeightsGate::new(limits, counters), stop, _rt: rt })
    }
}

/// The peer and detail of a `Finished` error, kept to repeat it.
fn finished_parts(e: &TransportError) -> Option<(String, String)> {
    match e {
        TransportError::Finished { peer, detail } => Some((peer.clone(), detail.clone())),
        _ => None,
    }
}

impl WeightsSource for GrpcWeightsSource {
    fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<WeightsUpdate>, TransportError> {
        if let Some((peer, detail)) = &self.finished {
            std::thread::sleep(timeout);
            return Err(TransportError::finished(peer.as_str(), detail.as_str()));
        }
        let mut newest = match self.rx.recv_timeout(timeout) {
            Ok(Ok(w)) => w,
            Ok(Err(e)) => {
                self.finished = finished_parts(&e);
                return Err(e);
            }
            Err(std_mpsc::RecvTimeoutError::Timeout) => return Ok(None),
            // The task stops only when this source is shut down: nothing more comes,
            // and that is no failure (a warning here was logged at every clean stop).
            Err(std_mpsc::RecvTimeoutError::Disconnected) if self.stop.is_cancelled() => return Ok(None),
            Err(std_mpsc::RecvTimeoutError::Disconnected) => {
                return Err(TransportError::Local("the weights stream task stopped".into()));
            }
        };
        while let Ok(next) = self.rx.try_recv() {
            match next {
                Ok(w) => newest = w,
                // Finished after this version: load it, say so on the next call.
                Err(e) => self.finished = finished_parts(&e),
            }
        }
        let flat = self.gate.admit_message(&newest)?;
        Ok(Some(WeightsUpdate { version: newest.version, flat }))
    }
}
