//! gRPC transport (tonic) between any hosts.
//!
//! Servers: [`serve_inference`] and [`serve_learner`] bind their address first (a port
//! in use is a [`TransportError::Bind`] at once, never a hang), start tonic with the
//! gRPC health service (`grpc.health.v1.Health`, SERVING for the role's service and
//! for `""`) on a small tokio runtime owned by the returned endpoint, and stop when the
//! shutdown token is cancelled or the endpoint is dropped. Handlers validate every
//! message and answer a bad one with `INVALID_ARGUMENT` (the reason label first),
//! which ends that stream; they hand good ones to the synchronous role through
//! channels.
//!
//! With a token (`TransportConfig::token`) the servers refuse calls to roam's services
//! that lack it (`UNAUTHENTICATED`, counted as `unauthenticated`; the health service
//! stays open for probes) and the clients send it ([`super::auth`]).
//!
//! Clients: [`GrpcActionClient`] drives its stream on a current-thread runtime inside
//! `act` (no cross-thread wake-up on the round trip); [`GrpcTransitionSink`] and
//! [`GrpcWeightsSource`] keep a one-worker runtime so their streams progress in the
//! background.

use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::Arc;
use std::sync::mpsc as std_mpsc;
use std::time::Duration;

use futures::Stream;
use tokio::runtime::Runtime;
use tokio::sync::{mpsc, watch};
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status, Streaming};

use super::auth::{RequireToken, SendToken};
use super::{
    ActReply, ActionClient, CancellationToken, ObsEndpoint, PendingSlots, Ticket, TransitionSink,
    TransitionSource, TransportError, WeightsPublisher, WeightsSource, WeightsUpdate, weights_message,
};
use crate::pb::{self, inference_client::InferenceClient, learner_client::LearnerClient};
use crate::pb::{inference_server::InferenceServer, learner_server::LearnerServer};
use crate::validate::{self, Limits, RejectCounters, RejectReason, Rejection};
use roam_telemetry::Token;
use tonic::service::interceptor::InterceptedService;

/// Largest gRPC message accepted (weights of large networks; validation caps further).
pub const MAX_MESSAGE_BYTES: usize = 256 << 20;

fn runtime(workers: usize, name: &str) -> Result<Runtime, TransportError> {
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
        .map_err(|e| TransportError::Other(format!("starting the {name} runtime: {e}")))
}

/// Binds `addr` (e.g. `127.0.0.1:0` for an ephemeral port) inside `rt`.
fn bind(rt: &Runtime, addr: &str) -> Result<(tokio::net::TcpListener, SocketAddr), TransportError> {
    let std_listener = std::net::TcpListener::bind(addr)
        .map_err(|source| TransportError::Bind { addr: addr.into(), source })?;
    std_listener
        .set_nonblocking(true)
        .map_err(|source| TransportError::Bind { addr: addr.into(), source })?;
    let local =
        std_listener.local_addr().map_err(|source| TransportError::Bind { addr: addr.into(), source })?;
    let _guard = rt.enter();
    let l = tokio::net::TcpListener::from_std(std_listener)
        .map_err(|source| TransportError::Bind { addr: addr.into(), source })?;
    Ok((l, local))
}

/// Accepted connections with TCP_NODELAY: without it Nagle's algorithm and delayed ACKs
/// hold small answers back for ~40 ms.
fn incoming(l: tokio::net::TcpListener) -> tonic::transport::server::TcpIncoming {
    tonic::transport::server::TcpIncoming::from(l).with_nodelay(Some(true))
}

/// Turns a status back into a transport error; `INVALID_ARGUMENT` becomes a [`Rejection`].
fn from_status(s: Status) -> TransportError {
    if s.code() == tonic::Code::InvalidArgument {
        let label = s.message().split(':').next().unwrap_or("");
        if let Some(reason) = RejectReason::ALL.iter().copied().find(|r| r.as_str() == label) {
            return Rejection::new(reason, s.message().to_string()).into();
        }
    }
    if s.code() == tonic::Code::Unauthenticated {
        let why = format!("the server refused the call: {} (set the run's token: [auth])", s.message());
        return Rejection::new(RejectReason::Unauthenticated, why).into();
    }
    if s.code() == tonic::Code::Unavailable || s.code() == tonic::Code::Cancelled {
        return TransportError::Disconnected(s.message().to_string());
    }
    TransportError::Status(s)
}

fn endpoint_url(addr: &str) -> String {
    if addr.starts_with("http://") || addr.starts_with("https://") {
        addr.to_string()
    } else {
        format!("http://{addr}")
    }
}

async fn connect_channel(addr: &str, timeout: Duration) -> Result<tonic::transport::Channel, TransportError> {
    let ep = tonic::transport::Endpoint::from_shared(endpoint_url(addr))
        .map_err(|e| TransportError::Connect { addr: addr.into(), detail: e.to_string() })?
        .connect_timeout(timeout)
        .tcp_nodelay(true);
    ep.connect().await.map_err(|e| TransportError::Connect { addr: addr.into(), detail: format!("{e:?}") })
}

/// HTTP/2 stream receive window of the learner's server, in bytes (see `serve_learner`).
const LEARNER_STREAM_WINDOW: u32 = 128 * 1024;

// ---------------------------------------------------------------- inference server

struct ObsReq {
    msg: pb::ObsBatch,
    reply: mpsc::Sender<Result<pb::ActionBatch, Status>>,
}

struct InferenceSvc {
    to_batcher: std_mpsc::Sender<ObsReq>,
    limits: Limits,
    counters: Arc<RejectCounters>,
}

type ActStream = Pin<Box<dyn Stream<Item = Result<pb::ActionBatch, Status>> + Send>>;

#[tonic::async_trait]
impl pb::inference_server::Inference for InferenceSvc {
    type ActStream = ActStream;

    async fn act(&self, req: Request<Streaming<pb::ObsBatch>>) -> Result<Response<ActStream>, Status> {
        let mut inbound = req.into_inner();
        // Room for every answer an actor may have outstanding; actors send one at a time.
        let (tx, rx) = mpsc::channel(8);
        let to_batcher = self.to_batcher.clone();
        let limits = self.limits;
        let counters = self.counters.clone();
        tokio::spawn(async move {
            let mut last_seq: Option<u64> = None;
            loop {
                let msg = match inbound.message().await {
                    Ok(Some(m)) => m,
                    Ok(None) | Err(_) => break,
                };
                let check = validate::check_obs_batch(&msg, &limits).and_then(|_| match last_seq {
                    Some(l) if msg.seq <= l => Err(Rejection::new(
                        RejectReason::Version,
                        format!("actor {}: seq {} does not follow the last seq {l}", msg.actor_id, msg.seq),
                    )),
                    _ => Ok(()),
                });
                if let Err(r) = check {
                    let _ = tx.send(Err(counters.reject(r).to_status())).await;
                    break;
                }
                last_seq = Some(msg.seq);
                if to_batcher.send(ObsReq { msg, reply: tx.clone() }).is_err() {
                    let _ = tx.send(Err(Status::unavailable("inference server is stopping"))).await;
                    break;
                }
            }
        });
        Ok(Response::new(Box::pin(ReceiverStream::new(rx))))
    }
}

/// Starts the gRPC inference server on `addr`; returns its endpoint and the bound address.
pub fn serve_inference(
    addr: &str,
    limits: Limits,
    counters: Arc<RejectCounters>,
    shutdown: CancellationToken,
    token: Option<Token>,
) -> Result<(GrpcObsEndpoint, SocketAddr), TransportError> {
    let rt = runtime(1, "roam-grpc-inference")?;
    let (listener, local) = bind(&rt, addr)?;
    let (tx, rx) = std_mpsc::channel();
    let auth = RequireToken::new(token, counters.clone());
    let svc = InferenceServer::new(InferenceSvc { to_batcher: tx, limits, counters })
        .max_decoding_message_size(MAX_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_MESSAGE_BYTES);
    let svc = InterceptedService::new(svc, auth);
    let stop = shutdown.child_token();
    let stop2 = stop.clone();
    rt.spawn(async move {
        let (reporter, health) = tonic_health::server::health_reporter();
        reporter.set_serving::<InferenceServer<InferenceSvc>>().await;
        reporter.set_service_status("", tonic_health::ServingStatus::Serving).await;
        let res = tonic::transport::Server::builder()
            .tcp_nodelay(true)
            .add_service(health)
            .add_service(svc)
            .serve_with_incoming_shutdown(incoming(listener), stop2.cancelled())
            .await;
        if let Err(e) = res {
            tracing::error!("inference gRPC server failed: {e}");
        }
    });
    tracing::info!(%local, "inference gRPC server listening");
    Ok((GrpcObsEndpoint { rx, peeked: None, pending: PendingSlots::default(), stop, rt: Some(rt) }, local))
}

/// The inference server's side of the gRPC inference flow.
pub struct GrpcObsEndpoint {
    rx: std_mpsc::Receiver<ObsReq>,
    peeked: Option<ObsReq>,
    pending: PendingSlots<mpsc::Sender<Result<pb::ActionBatch, Status>>>,
    stop: CancellationToken,
    rt: Option<Runtime>,
}

impl Drop for GrpcObsEndpoint {
    fn drop(&mut self) {
        self.stop.cancel();
        // Give answers already handed to streams a moment to reach their actors.
        if let Some(rt) = self.rt.take() {
            rt.shutdown_timeout(Duration::from_millis(100));
        }
    }
}

impl ObsEndpoint for GrpcObsEndpoint {
    fn try_next(&mut self, obs: &mut Vec<f32>) -> Result<Option<Ticket>, TransportError> {
        let Some(req) = self.peeked.take().or_else(|| self.rx.try_recv().ok()) else { return Ok(None) };
        obs.extend_from_slice(&req.msg.obs);
        let slot = self.pending.insert(req.reply);
        Ok(Some(Ticket { slot, actor_id: req.msg.actor_id, seq: req.msg.seq, batch: req.msg.batch as usize }))
    }

    fn wait(&mut self, timeout: Duration) -> Result<(), TransportError> {
        if self.peeked.is_none() {
            match super::recv_polling(&self.rx, timeout) {
                Ok(r) => self.peeked = Some(r),
                Err(std_mpsc::RecvTimeoutError::Timeout) => {}
                // Stopping on purpose: nothing more will come, which is not a failure.
                Err(std_mpsc::RecvTimeoutError::Disconnected) if self.stop.is_cancelled() => {}
                Err(std_mpsc::RecvTimeoutError::Disconnected) => {
                    return Err(TransportError::Disconnected("inference gRPC server stopped".into()));
                }
            }
        }
        Ok(())
    }

    fn respond(
        &mut self,
        ticket: Ticket,
        actions: &[f32],
        policy_version: u64,
    ) -> Result<(), TransportError> {
        let reply = self.pending.take(ticket.slot)?;
        let msg = pb::ActionBatch {
            seq: ticket.seq,
            policy_version,
            dim: (actions.len() / ticket.batch.max(1)) as u32,
            batch: ticket.batch as u32,
            actions: actions.to_vec(),
        };
        // A stream that ended meanwhile (actor gone) is not the server's failure.
        if reply.try_send(Ok(msg)).is_err() {
            tracing::debug!(actor = ticket.actor_id, "action batch not delivered: stream closed or full");
        }
        Ok(())
    }
}

// ---------------------------------------------------------------- inference client

/// An actor's gRPC client: one bidirectional `Act` stream, reopened when it breaks.
pub struct GrpcActionClient {
    rt: Runtime,
    tx: mpsc::Sender<pb::ObsBatch>,
    inbound: Streaming<pb::ActionBatch>,
    addr: String,
    actor_id: u32,
    seq: u64,
    timeout: Duration,
    auth: SendToken,
}

impl GrpcActionClient {
    /// Connects to the inference server at `addr` (`host:port`), waiting at most `timeout`
    /// for the connection and later for each answer; sends `token` with every call.
    pub fn connect(
        addr: &str,
        actor_id: u32,
        timeout: Duration,
        token: Option<&Token>,
    ) -> Result<Self, TransportError> {
        let rt = runtime(0, "roam-grpc-act")?;
        let auth = SendToken::new(token);
        let (tx, inbound) = rt.block_on(open_act_stream(addr, timeout, auth.clone()))?;
        Ok(GrpcActionClient { rt, tx, inbound, addr: addr.to_string(), actor_id, seq: 0, timeout, auth })
    }

    /// One round trip on the current stream.
    fn round_trip(&mut self, msg: pb::ObsBatch) -> Result<pb::ActionBatch, TransportError> {
        let (tx, inbound, timeout) = (&self.tx, &mut self.inbound, self.timeout);
        self.rt.block_on(async {
            tx.send(msg).await.map_err(|_| TransportError::Disconnected("Act stream closed".into()))?;
            match tokio::time::timeout(timeout, inbound.message()).await {
                Err(_) => Err(TransportError::Timeout(timeout)),
                Ok(Err(s)) => Err(from_status(s)),
                Ok(Ok(None)) => {
                    Err(TransportError::Disconnected("inference server ended the Act stream".into()))
                }
                Ok(Ok(Some(m))) => Ok(m),
            }
        })
    }

    /// Opens a new stream, retrying with back-off until `timeout` has passed (a
    /// restarted inference server takes a moment to listen again).
    fn reconnect(&mut self) -> Result<(), TransportError> {
        let deadline = std::time::Instant::now() + self.timeout;
        let mut backoff = Duration::from_millis(20);
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            let open = open_act_stream(&self.addr, left.max(Duration::from_millis(100)), self.auth.clone());
            match self.rt.block_on(open) {
                Ok((tx, inbound)) => {
                    (self.tx, self.inbound) = (tx, inbound);
                    tracing::info!(addr = %self.addr, actor = self.actor_id, "Act stream reopened");
                    return Ok(());
                }
                Err(e) if std::time::Instant::now() >= deadline => return Err(e),
                Err(_) => std::thread::sleep(backoff.min(left)),
            }
            backoff = (backoff * 2).min(Duration::from_millis(500));
        }
    }
}

async fn open_act_stream(
    addr: &str,
    timeout: Duration,
    auth: SendToken,
) -> Result<(mpsc::Sender<pb::ObsBatch>, Streaming<pb::ActionBatch>), TransportError> {
    let (tx, rx) = mpsc::channel(2);
    let ch = connect_channel(addr, timeout).await?;
    let mut client = InferenceClient::with_interceptor(ch, auth)
        .max_decoding_message_size(MAX_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_MESSAGE_BYTES);
    let resp = tokio::time::timeout(timeout, client.act(ReceiverStream::new(rx)))
        .await
        .map_err(|_| TransportError::Timeout(timeout))?
        .map_err(from_status)?;
    Ok((tx, resp.into_inner()))
}

impl ActionClient for GrpcActionClient {
    fn act(&mut self, obs: &[f32], batch: usize, actions: &mut [f32]) -> Result<ActReply, TransportError> {
        self.seq += 1;
        let msg = pb::ObsBatch {
            actor_id: self.actor_id,
            seq: self.seq,
            dim: obs.len().checked_div(batch).unwrap_or(0) as u32,
            batch: batch as u32,
            obs: obs.to_vec(),
        };
        // A broken stream (inference server restarted) is reopened once and the batch
        // resent: inference is stateless, so a resend cannot double-count anything.
        let reply = match self.round_trip(msg.clone()) {
            Err(e @ (TransportError::Disconnected(_) | TransportError::Status(_))) => {
                tracing::warn!(actor = self.actor_id, "Act stream lost ({e}); reconnecting");
                self.reconnect()?;
                self.round_trip(msg)?
            }
            other => other?,
        };
        if reply.actions.len() != actions.len() {
            return Err(TransportError::Other(format!(
                "{} action floats returned, caller expects {}",
                reply.actions.len(),
                actions.len()
            )));
        }
        actions.copy_from_slice(&reply.actions);
        Ok(ActReply { seq: reply.seq, policy_version: reply.policy_version })
    }
}

// ---------------------------------------------------------------- learner server

struct LearnerSvc {
    to_learner: mpsc::Sender<pb::TransitionBatch>,
    weights: watch::Receiver<Option<Arc<pb::Weights>>>,
    limits: Limits,
    counters: Arc<RejectCounters>,
    stop: CancellationToken,
}

type WeightsStream = Pin<Box<dyn Stream<Item = Result<pb::Weights, Status>> + Send>>;

#[tonic::async_trait]
impl pb::learner_server::Learner for LearnerSvc {
    async fn push(
        &self,
        req: Request<Streaming<pb::TransitionBatch>>,
    ) -> Result<Response<pb::PushSummary>, Status> {
        let mut inbound = req.into_inner();
        let mut summary = pb::PushSummary::default();
        let mut last_seq: Option<u64> = None;
        // A learner that stops on purpose (its budget reached, SIGTERM) ends every Push
        // stream with its summary, so actors can tell that from a learner that vanished
        // (a broken connection): see `TransportError::Finished`.
        loop {
            let next = tokio::select! {
                _ = self.stop.cancelled() => return Ok(Response::new(summary)),
                m = inbound.message() => m?,
            };
            let Some(m) = next else { break };
            let check = validate::check_transition_batch(&m, &self.limits).and_then(|_| match last_seq {
                Some(l) if m.seq <= l => Err(Rejection::new(
                    RejectReason::Version,
                    format!("actor {}: seq {} does not follow the last seq {l}", m.actor_id, m.seq),
                )),
                _ => Ok(()),
            });
            if let Err(r) = check {
                return Err(self.counters.reject(r).to_status());
            }
            last_seq = Some(m.seq);
            summary.batches += 1;
            summary.transitions += m.count as u64;
            summary.episodes += m.episodes.len() as u64;
            // Awaiting the bounded queue is the back-pressure: HTTP/2 flow control stops the actor.
            if self.to_learner.send(m).await.is_err() {
                return Ok(Response::new(summary)); // the learner stopped ingesting
            }
        }
        Ok(Response::new(summary))
    }

    type WeightsStream = WeightsStream;

    async fn weights(&self, req: Request<pb::WeightsRequest>) -> Result<Response<WeightsStream>, Status> {
        let mut have = req.into_inner().have_version;
        let mut rx = self.weights.clone();
        let stop = self.stop.clone();
        let (tx, out) = mpsc::channel(2);
        tokio::spawn(async move {
            loop {
                let latest = rx.borrow_and_update().clone();
                if let Some(w) = latest
                    && w.version > have
                {
                    have = w.version;
                    if tx.send(Ok((*w).clone())).await.is_err() {
                        break;
                    }
                }
                tokio::select! {
                    _ = stop.cancelled() => break,
                    changed = rx.changed() => if changed.is_err() { break },
                }
            }
        });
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
    let rt = Arc::new(runtime(1, "roam-grpc-learner")?);
    let (listener, local) = bind(&rt, addr)?;
    let (to_learner, from_actors) = mpsc::channel(queue.max(1));
    let (wtx, wrx) = watch::channel(None);
    let stop = shutdown.child_token();
    let auth = RequireToken::new(token, counters.clone());
    let svc =
        LearnerServer::new(LearnerSvc { to_learner, weights: wrx, limits, counters, stop: stop.clone() })
            .max_decoding_message_size(MAX_MESSAGE_BYTES)
            .max_encoding_message_size(MAX_MESSAGE_BYTES);
    let svc = InterceptedService::new(svc, auth);
    let stop2 = stop.clone();
    rt.spawn(async move {
        let (reporter, health) = tonic_health::server::health_reporter();
        reporter.set_serving::<LearnerServer<LearnerSvc>>().await;
        reporter.set_service_status("", tonic_health::ServingStatus::Serving).await;
        // Small HTTP/2 receive windows: every transition buffered between an actor and
        // the learner is policy lag. hyper's default 1 MiB stream window holds ~5,000
        // transitions per actor, which let the lag grow without bound; 128 KiB keeps
        // a few push batches in flight, and flow control stops the actor beyond that.
        let res = tonic::transport::Server::builder()
            .tcp_nodelay(true)
            .initial_stream_window_size(LEARNER_STREAM_WINDOW)
            .initial_connection_window_size(LEARNER_STREAM_WINDOW * 4)
            .add_service(health)
            .add_service(svc)
            .serve_with_incoming_shutdown(incoming(listener), stop2.cancelled())
            .await;
        if let Err(e) = res {
            tracing::error!("learner gRPC server failed: {e}");
        }
    });
    tracing::info!(%local, "learner gRPC server listening");
    let guard = Arc::new(StopOnDrop(stop));
    Ok((
        GrpcTransitionSource { rx: from_actors, rt: rt.clone(), _guard: guard.clone() },
        GrpcWeightsPublisher { tx: wtx, _rt: rt, _guard: guard },
        local,
    ))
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
    _guard: Arc<StopOnDrop>,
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
            Ok(None) => Err(TransportError::Disconnected("learner gRPC server stopped".into())),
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

// ---------------------------------------------------------------- learner clients

/// An actor's gRPC transition sink: one client-streaming `Push` call.
pub struct GrpcTransitionSink {
    rt: Runtime,
    tx: Option<mpsc::Sender<pb::TransitionBatch>>,
    call: Option<tokio::task::JoinHandle<Result<pb::PushSummary, Status>>>,
    timeout: Duration,
}

impl GrpcTransitionSink {
    pub fn connect(addr: &str, timeout: Duration, token: Option<&Token>) -> Result<Self, TransportError> {
        let rt = runtime(1, "roam-grpc-push")?;
        let ch = rt.block_on(connect_channel(addr, timeout))?;
        let (tx, rx) = mpsc::channel(2);
        let auth = SendToken::new(token);
        let call = rt.spawn(async move {
            let mut client = LearnerClient::with_interceptor(ch, auth)
                .max_decoding_message_size(MAX_MESSAGE_BYTES)
                .max_encoding_message_size(MAX_MESSAGE_BYTES);
            client.push(ReceiverStream::new(rx)).await.map(Response::into_inner)
        });
        Ok(GrpcTransitionSink { rt, tx: Some(tx), call: Some(call), timeout })
    }

    fn call_error(&mut self) -> TransportError {
        match self.call.take() {
            Some(call) => match self.rt.block_on(call) {
                Ok(Err(s)) => from_status(s),
                Ok(Ok(_)) => TransportError::Finished("the learner ended the Push stream".into()),
                Err(e) => TransportError::Other(format!("Push task: {e}")),
            },
            None => TransportError::Disconnected("Push stream already finished".into()),
        }
    }
}

impl TransitionSink for GrpcTransitionSink {
    fn push(&mut self, batch: &pb::TransitionBatch) -> Result<(), TransportError> {
        let Some(tx) = self.tx.clone() else {
            return Err(TransportError::Disconnected("sink finished".into()));
        };
        let timeout = self.timeout;
        let sent = self.rt.block_on(async { tokio::time::timeout(timeout, tx.send(batch.clone())).await });
        match sent {
            Ok(Ok(())) => Ok(()),
            Ok(Err(_)) => {
                // The call ended: its status says why (a rejection, the learner gone).
                self.tx = None;
                Err(self.call_error())
            }
            Err(_) => Err(TransportError::Timeout(timeout)),
        }
    }

    fn finish(&mut self) -> Result<pb::PushSummary, TransportError> {
        self.tx = None;
        let call = self.call.take().ok_or_else(|| TransportError::Disconnected("already finished".into()))?;
        match self.rt.block_on(call) {
            Ok(r) => r.map_err(from_status),
            Err(e) => Err(TransportError::Other(format!("Push task: {e}"))),
        }
    }
}

/// The inference server's gRPC weights source: a `Weights` stream kept open (reconnecting
/// with back-off) by a background task, validated on arrival.
pub struct GrpcWeightsSource {
    rx: std_mpsc::Receiver<pb::Weights>,
    have: Option<u64>,
    limits: Limits,
    counters: Arc<RejectCounters>,
    stop: CancellationToken,
    _rt: Runtime,
}

impl Drop for GrpcWeightsSource {
    fn drop(&mut self) {
        self.stop.cancel();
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
        let rt = runtime(1, "roam-grpc-weights")?;
        let auth = SendToken::new(token);
        let (tx, rx) = std_mpsc::channel();
        let stop = shutdown.child_token();
        let (addr, stop2) = (addr.to_string(), stop.clone());
        rt.spawn(async move {
            let mut have = 0u64;
            let mut backoff = Duration::from_millis(50);
            let mut last_refusal = None;
            while !stop2.is_cancelled() {
                let run = async {
                    let ch = connect_channel(&addr, Duration::from_secs(2)).await?;
                    let mut client = LearnerClient::with_interceptor(ch, auth.clone())
                        .max_decoding_message_size(MAX_MESSAGE_BYTES);
                    let mut stream = client
                        .weights(pb::WeightsRequest { have_version: have })
                        .await
                        .map_err(from_status)?
                        .into_inner();
                    while let Some(w) = stream.message().await.map_err(from_status)? {
                        have = have.max(w.version);
                        if tx.send(w).is_err() {
                            return Ok(());
                        }
                    }
                    Ok::<_, TransportError>(())
                };
                tokio::select! {
                    _ = stop2.cancelled() => break,
                    r = run => match r {
                        // A refused token does not heal by retrying: say so (every 30 s),
                        // or the server would serve its initial weights in silence.
                        Err(TransportError::Rejected(ref why)) if why.reason == RejectReason::Unauthenticated => {
                            if last_refusal.is_none_or(|t: std::time::Instant| t.elapsed() >= Duration::from_secs(30)) {
                                last_refusal = Some(std::time::Instant::now());
                                tracing::warn!(addr = %addr, "weights stream refused by the learner: {why}");
                            }
                        }
                        Err(e) => tracing::debug!("weights stream: {e}"),
                        Ok(()) => {}
                    },
                }
                tokio::select! {
                    _ = stop2.cancelled() => break,
                    _ = tokio::time::sleep(backoff) => {},
                }
                backoff = (backoff * 2).min(Duration::from_secs(2));
            }
        });
        Ok(GrpcWeightsSource { rx, have: None, limits, counters, stop, _rt: rt })
    }
}

impl WeightsSource for GrpcWeightsSource {
    fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<WeightsUpdate>, TransportError> {
        let mut newest = match self.rx.recv_timeout(timeout) {
            Ok(w) => w,
            Err(std_mpsc::RecvTimeoutError::Timeout) => return Ok(None),
            Err(std_mpsc::RecvTimeoutError::Disconnected) => {
                return Err(TransportError::Disconnected("weights stream task stopped".into()));
            }
        };
        while let Ok(w) = self.rx.try_recv() {
            newest = w;
        }
        let n = validate::weights_len(&newest, &self.limits).map_err(|r| self.counters.reject(r))?;
        let mut flat = Vec::with_capacity(n);
        for t in &newest.tensors {
            flat.extend_from_slice(&t.data);
        }
        validate::check_weights(newest.version, self.have, &flat, &self.limits)
            .map_err(|r| self.counters.reject(r))?;
        self.have = Some(newest.version);
        Ok(Some(WeightsUpdate { version: newest.version, flat }))
    }
}
