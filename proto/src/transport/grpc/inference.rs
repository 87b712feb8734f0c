//! The Act link over gRPC: the inference server's `Act` handler and endpoint, and the
//! actor's client (one bidirectional stream, reopened when it breaks).

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::Arc;
use std::sync::mpsc as std_mpsc;
use std::time::Duration;

use futures::Stream;
use roam_telemetry::Token;
use tokio::runtime::Runtime;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::service::interceptor::InterceptedService;
use tonic::{Request, Response, Status, Streaming};

use super::caps::{MAX_STREAMS_PER_CONNECTION, MessageCaps};
use super::{Access, KEEPALIVE, KeepAlive, MAX_MESSAGE_BYTES, bind, connect_channel, from_status, runtime};
use crate::pb::{self, inference_client::InferenceClient, inference_server::InferenceServer};
use crate::transport::auth::{RequireToken, SendToken};
use crate::transport::{
    ActReply, ActionClient, CancellationToken, ObsEndpoint, PendingSlots, PipelinedActions, Ticket,
    TransportError,
};
use crate::validate::{Gate, Limits, RejectCounters};

// ---------------------------------------------------------------- server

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

/// Reads one actor's `Act` stream: validates each batch (seqs per stream) and hands it
/// to the batcher with the stream's answer channel. A rejection ends the stream.
async fn forward_obs(
    mut inbound: Streaming<pb::ObsBatch>,
    tx: mpsc::Sender<Result<pb::ActionBatch, Status>>,
    to_batcher: std_mpsc::Sender<ObsReq>,
    mut gate: Gate,
    counters: Arc<RejectCounters>,
) {
    loop {
        let msg = match inbound.message().await {
            Ok(Some(msg)) => msg,
            Ok(None) => break,
            Err(s) => {
                let _ = tx.send(Err(super::caps::oversize(s, &counters))).await;
                break;
            }
        };
        if let Err(r) = gate.obs_batch(0, &msg) {
            let _ = tx.send(Err(r.to_status())).await;
            break;
        }
        if to_batcher.send(ObsReq { msg, reply: tx.clone() }).is_err() {
            let _ = tx.send(Err(Status::unavailable("inference server is stopping"))).await;
            break;
        }
    }
}

#[tonic::async_trait]
impl pb::inference_server::Inference for InferenceSvc {
    type ActStream = ActStream;

    async fn act(&self, req: Request<Streaming<pb::ObsBatch>>) -> Result<Response<ActStream>, Status> {
        // Room for every answer an actor may have outstanding: one per env group
        // (`actor.inflight_groups` <= MAX_IN_FLIGHT).
        let (tx, rx) = mpsc::channel(crate::transport::MAX_IN_FLIGHT);
        let gate = Gate::new(self.limits.clone(), self.counters.clone());
        tokio::spawn(forward_obs(req.into_inner(), tx, self.to_batcher.clone(), gate, self.counters.clone()));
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
    serve_inference_secured(addr, limits, counters, shutdown, &Access::token(token))
}

/// [`serve_inference`] guarded by `access` (token, TLS, the non-loopback rule).
pub fn serve_inference_secured(
    addr: &str,
    limits: Limits,
    counters: Arc<RejectCounters>,
    shutdown: CancellationToken,
    access: &Access,
) -> Result<(GrpcObsEndpoint, SocketAddr), TransportError> {
    access.check_bind("transport.inference_addr", addr)?;
    let tls = super::secure::server_tls(access.tls.as_ref())?;
    let token = access.token.clone();
    let rt = runtime(1, "roam-grpc-inference")?;
    let (listener, local) = bind(&rt, addr)?;
    let (tx, rx) = std_mpsc::channel();
    let auth = RequireToken::new(token, counters.clone());
    let caps = MessageCaps::for_limits(&limits);
    let svc = InferenceServer::new(InferenceSvc { to_batcher: tx, limits, counters })
        .max_decoding_message_size(caps.obs)
        .max_encoding_message_size(caps.actions);
    let svc = InterceptedService::new(svc, auth);
    let stop = shutdown.child_token();
    let stop2 = stop.clone();
    rt.spawn(async move {
        let (reporter, health) = tonic_health::server::health_reporter();
        reporter.set_serving::<InferenceServer<InferenceSvc>>().await;
        reporter.set_service_status("", tonic_health::ServingStatus::Serving).await;
        let router = super::server_builder(KEEPALIVE)
            .max_concurrent_streams(MAX_STREAMS_PER_CONNECTION)
            .add_service(health)
            .add_service(svc);
        let res = super::secure::serve(router, listener, tls, stop2).await;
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
            match crate::transport::recv_polling(&self.rx, timeout) {
                Ok(r) => self.peeked = Some(r),
                Err(std_mpsc::RecvTimeoutError::Timeout) => {}
                // Stopping on purpose: nothing more will come, which is not a failure.
                Err(std_mpsc::RecvTimeoutError::Disconnected) if self.stop.is_cancelled() => {}
                Err(std_mpsc::RecvTimeoutError::Disconnected) => {
                    return Err(TransportError::Local("the inference gRPC server stopped by itself".into()));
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

// ---------------------------------------------------------------- client

/// An actor's gRPC client: one bidirectional `Act` stream, reopened when it breaks.
pub struct GrpcActionClient {
    rt: Runtime,
    tx: mpsc::Sender<pb::ObsBatch>,
    inbound: Streaming<pb::ActionBatch>,
    addr: String,
    /// `the inference server at <addr> (Act)`, for errors.
    peer: String,
    actor_id: u32,
    seq: u64,
    timeout: Duration,
    auth: SendToken,
    tls: Option<Arc<roam_telemetry::TlsContext>>,
    /// Requests sent and not yet answered, oldest first (pipelined use), kept to be
    /// sent again on a reopened stream.
    outstanding: VecDeque<pb::ObsBatch>,
    /// Answers that arrived before an older request's.
    early: Vec<pb::ActionBatch>,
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
        Self::connect_secured(addr, actor_id, timeout, &Access::token(token.cloned()))
    }

    /// [`GrpcActionClient::connect`] guarded by `access` (its token, over TLS if set).
    ///
    /// The stream's I/O runs on the actor's own thread, inside its calls: a blocking
    /// [`ActionClient::act`] costs no hop to another thread. For pipelined use see
    /// [`GrpcActionClient::connect_pipelined`].
    pub fn connect_secured(
        addr: &str,
        actor_id: u32,
        timeout: Duration,
        access: &Access,
    ) -> Result<Self, TransportError> {
        Self::connect_on(runtime(0, "roam-grpc-act")?, addr, actor_id, timeout, access)
    }

    /// [`GrpcActionClient::connect_secured`] for an actor that keeps several requests in
    /// flight (`actor.inflight_groups` > 1): the stream's I/O runs on a thread of its
    /// own, so a submitted request goes out, and answers come in, while the actor
    /// steps its other env groups. (On the actor's thread a request would wait in the
    /// client until the actor next blocked on an answer, and the groups' round trips
    /// would not overlap the stepping.)
    pub fn connect_pipelined(
        addr: &str,
        actor_id: u32,
        timeout: Duration,
        access: &Access,
    ) -> Result<Self, TransportError> {
        Self::connect_on(runtime(1, "roam-grpc-act")?, addr, actor_id, timeout, access)
    }

    fn connect_on(
        rt: Runtime,
        addr: &str,
        actor_id: u32,
        timeout: Duration,
        access: &Access,
    ) -> Result<Self, TransportError> {
        let auth = SendToken::new(access.token.as_ref());
        let tls = access.tls.clone();
        let peer = super::peer("inference server", addr, "Act");
        let open = open_act_stream(&peer, addr, timeout, auth.clone(), tls.as_ref(), KEEPALIVE);
        let (tx, inbound) = rt.block_on(open)?;
        Ok(GrpcActionClient {
            rt,
            tx,
            inbound,
            addr: addr.to_string(),
            peer,
            actor_id,
            seq: 0,
            timeout,
            auth,
            tls,
            outstanding: VecDeque::new(),
            early: Vec::new(),
        })
    }

    /// One round trip on the current stream.
    fn round_trip(&mut self, msg: pb::ObsBatch) -> Result<pb::ActionBatch, TransportError> {
        let (tx, inbound, timeout, peer) = (&self.tx, &mut self.inbound, self.timeout, &self.peer);
        self.rt.block_on(async {
            tx.send(msg).await.map_err(|_| TransportError::unavailable(peer, "the Act stream closed"))?;
            match tokio::time::timeout(timeout, inbound.message()).await {
                Err(_) => Err(TransportError::timeout(peer, timeout)),
                Ok(Err(s)) => Err(from_status(peer, s)),
                Ok(Ok(None)) => Err(TransportError::unavailable(peer, "the server ended the Act stream")),
                Ok(Ok(Some(m))) => Ok(m),
            }
        })
    }

    /// Opens a new stream, retrying with back-off until `timeout` has passed (a
    /// restarted inference server takes a moment to listen again).
    fn reconnect(&mut self) -> Result<(), TransportError> {
        let (rt, peer, addr, auth, tls) = (&self.rt, &self.peer, &self.addr, &self.auth, self.tls.as_ref());
        let (tx, inbound) = super::retry_until(self.timeout, Duration::from_millis(20), |wait| {
            rt.block_on(open_act_stream(peer, addr, wait, auth.clone(), tls, KEEPALIVE))
        })?;
        (self.tx, self.inbound) = (tx, inbound);
        tracing::info!(addr = %self.addr, actor = self.actor_id, "Act stream reopened");
        Ok(())
    }
}

async fn open_act_stream(
    peer: &str,
    addr: &str,
    timeout: Duration,
    auth: SendToken,
    tls: Option<&Arc<roam_telemetry::TlsContext>>,
    keepalive: KeepAlive,
) -> Result<(mpsc::Sender<pb::ObsBatch>, Streaming<pb::ActionBatch>), TransportError> {
    let (tx, rx) = mpsc::channel(2);
    let ch = connect_channel(peer, addr, timeout, keepalive, tls).await?;
    let mut client = InferenceClient::with_interceptor(ch, auth)
        .max_decoding_message_size(MAX_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_MESSAGE_BYTES);
    let resp = tokio::time::timeout(timeout, client.act(ReceiverStream::new(rx)))
        .await
        .map_err(|_| TransportError::timeout(peer, timeout))?
        .map_err(|s| from_status(peer, s))?;
    Ok((tx, resp.into_inner()))
}

impl GrpcActionClient {
    /// The next request of this actor: `batch` rows of `obs`, numbered in order.
    fn next_request(&mut self, obs: &[f32], batch: usize) -> pb::ObsBatch {
        self.seq += 1;
        pb::ObsBatch {
            actor_id: self.actor_id,
            seq: self.seq,
            dim: obs.len().checked_div(batch).unwrap_or(0) as u32,
            batch: batch as u32,
            obs: obs.to_vec(),
        }
    }
}

impl ActionClient for GrpcActionClient {
    fn act(&mut self, obs: &[f32], batch: usize, actions: &mut [f32]) -> Result<ActReply, TransportError> {
        let msg = self.next_request(obs, batch);
        // A broken stream (inference server restarted) is reopened once and the batch
        // resent: inference is stateless, so a resend cannot double-count anything.
        let reply = match self.round_trip(msg.clone()) {
            Err(e @ TransportError::Unavailable { .. }) => {
                tracing::warn!(actor = self.actor_id, "{e}; reconnecting");
                self.reconnect()?;
                self.round_trip(msg)?
            }
            other => other?,
        };
        super::super::check_answer_len(&self.peer, reply.actions.len(), actions.len())?;
        actions.copy_from_slice(&reply.actions);
        Ok(ActReply { seq: reply.seq, policy_version: reply.policy_version })
    }

    fn pipelined(&mut self) -> Option<&mut dyn PipelinedActions> {
        Some(self)
    }
}

impl GrpcActionClient {
    /// Sends one request on the current stream without waiting for its answer.
    fn send_request(&mut self, msg: pb::ObsBatch) -> Result<(), TransportError> {
        let (tx, timeout, peer) = (&self.tx, self.timeout, &self.peer);
        // The timer must be made inside the runtime: hence the async block.
        match self.rt.block_on(async { tokio::time::timeout(timeout, tx.send(msg)).await }) {
            Err(_) => Err(TransportError::timeout(peer, timeout)),
            Ok(Err(_)) => Err(TransportError::unavailable(peer, "the Act stream closed")),
            Ok(Ok(())) => Ok(()),
        }
    }

    /// The next answer on the current stream.
    fn next_answer(&mut self) -> Result<pb::ActionBatch, TransportError> {
        let (inbound, timeout, peer) = (&mut self.inbound, self.timeout, &self.peer);
        self.rt.block_on(async {
            match tokio::time::timeout(timeout, inbound.message()).await {
                Err(_) => Err(TransportError::timeout(peer, timeout)),
                Ok(Err(s)) => Err(from_status(peer, s)),
                Ok(Ok(None)) => Err(TransportError::unavailable(peer, "the server ended the Act stream")),
                Ok(Ok(Some(m))) => Ok(m),
            }
        })
    }

    /// Reopens a broken stream and sends every unanswered request again, in order
    /// (inference is stateless, so a resend cannot double-count anything).
    fn reopen_and_resend(&mut self, e: TransportError) -> Result<(), TransportError> {
        tracing::warn!(actor = self.actor_id, in_flight = self.outstanding.len(), "{e}; reconnecting");
        self.reconnect()?;
        self.early.clear();
        for msg in self.outstanding.clone() {
            self.send_request(msg)?;
        }
        Ok(())
    }

    /// The answer to request `seq`: stashed early, or read off the stream.
    fn answer_to(&mut self, seq: u64) -> Result<pb::ActionBatch, TransportError> {
        loop {
            if let Some(i) = self.early.iter().position(|a| a.seq == seq) {
                return Ok(self.early.swap_remove(i));
            }
            match self.next_answer() {
                Ok(a) if a.seq == seq => return Ok(a),
                Ok(a) if self.outstanding.iter().any(|m| m.seq == a.seq) => self.early.push(a),
                Ok(a) => {
                    let why = format!("answer to request {} that is not outstanding", a.seq);
                    return Err(TransportError::protocol(&self.peer, why));
                }
                Err(e @ TransportError::Unavailable { .. }) => self.reopen_and_resend(e)?,
                Err(e) => return Err(e),
            }
        }
    }
}

impl PipelinedActions for GrpcActionClient {
    fn submit(&mut self, obs: &[f32], batch: usize) -> Result<u64, TransportError> {
        let msg = self.next_request(obs, batch);
        self.outstanding.push_back(msg.clone());
        match self.send_request(msg) {
            // The stream broke: reopen it, which sends this request again with the others.
            Err(e @ TransportError::Unavailable { .. }) => self.reopen_and_resend(e)?,
            other => other?,
        }
        Ok(self.seq)
    }

    fn receive(&mut self, seq: u64, actions: &mut [f32]) -> Result<ActReply, TransportError> {
        let Some(at) = self.outstanding.iter().position(|m| m.seq == seq) else {
            return Err(TransportError::Local(format!("receive of request {seq}, which is not outstanding")));
        };
        let reply = self.answer_to(seq)?;
        self.outstanding.remove(at);
        super::super::check_answer_len(&self.peer, reply.actions.len(), actions.len())?;
        actions.copy_from_slice(&reply.actions);
        Ok(ActReply { seq: reply.seq, policy_version: reply.policy_version })
    }

    fn in_flight(&self) -> usize {
        self.outstanding.len()
    }
}
