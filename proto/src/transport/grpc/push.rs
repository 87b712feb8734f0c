//! The acknowledged transitions link, `Learner.PushAcked`, both ends: the learner's
//! handler and the actor's [`GrpcTransitionSink`].
//!
//! Every batch carries the actor's (id, incarnation, seq). The learner validates it
//! (the same [`Gate`] as `Push`: a bad batch is rejected and counted before anything
//! else), takes it into its ingest queue unless its [`AckTable`] says it was taken
//! before (a duplicate: dropped, counted in [`RejectCounters::count_duplicate`]),
//! and answers with a [`pb::PushAck`] of the highest seq it has taken from that
//! incarnation. The actor keeps each batch in its [`ResendBuffer`] until it is
//! acknowledged; when the link under the call breaks (a partition noticed by the
//! keepalive, a reset) it opens a new call and sends every unacknowledged batch
//! again, oldest first. So a broken link loses nothing the actor pushed, and nothing
//! reaches the replay twice. What is still lost is what an actor holds when its
//! process ends (it gave up reconnecting, it was stopped): [`TransitionSink::unacknowledged`].

use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use futures::Stream;
use roam_telemetry::Token;
use tokio::runtime::Runtime;
use tokio::sync::{mpsc, watch};
use tokio::task::JoinHandle;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Status, Streaming};

use super::{Access, KEEPALIVE, KeepAlive, MAX_MESSAGE_BYTES, connect_channel, from_status, runtime};
use crate::pb::{self, learner_client::LearnerClient};
use crate::transport::acks::{AckTable, Admit, RESEND_CAPACITY, ResendBuffer, draw_incarnation};
use crate::transport::auth::SendToken;
use crate::transport::{CancellationToken, RunEnd, TransitionSink, TransportError, tally};
use crate::validate::{Gate, Limits, RejectCounters};

// ---------------------------------------------------------------- server

/// What a `PushAcked` handler shares with the learner's server.
#[derive(Clone)]
pub(super) struct AckedIngest {
    pub to_learner: mpsc::Sender<pb::TransitionBatch>,
    pub limits: Limits,
    pub counters: Arc<RejectCounters>,
    pub stop: CancellationToken,
    pub ended: watch::Receiver<Option<RunEnd>>,
    pub table: Arc<Mutex<AckTable>>,
}

pub(super) type AckStream = Pin<Box<dyn Stream<Item = Result<pb::PushAck, Status>> + Send>>;

/// How a stream's batches stopped coming: (this call's summary, the last acknowledgement).
enum Ended {
    /// The actor ended its stream: the call's normal end.
    ByActor(pb::PushSummary, u64),
    /// The learner stopped ingesting: the answer waits for how its run ended.
    ByLearner(pb::PushSummary, u64),
    /// Nobody reads the acknowledgements any more.
    Gone,
}

/// Answers one `PushAcked` call: a task takes its batches and acknowledges them.
pub(super) fn serve_push_acked(ctx: AckedIngest, inbound: Streaming<pb::TransitionBatch>) -> AckStream {
    let (out, rx) = mpsc::channel(16);
    tokio::spawn(async move {
        let last = match take_batches(&ctx, inbound, &out).await {
            Ok(Ended::ByActor(summary, next_seq)) => Ok(pb::PushAck { next_seq, summary: Some(summary) }),
            Ok(Ended::ByLearner(summary, next_seq)) => {
                let end = super::run_end(ctx.ended.clone()).await;
                end.map(|()| pb::PushAck { next_seq, summary: Some(summary) })
            }
            Ok(Ended::Gone) => return,
            Err(status) => Err(status),
        };
        let _ = out.send(last).await;
    });
    Box::pin(ReceiverStream::new(rx))
}

/// Validates, deduplicates, queues and acknowledges batches until the stream ends.
async fn take_batches(
    ctx: &AckedIngest,
    mut inbound: Streaming<pb::TransitionBatch>,
    out: &mpsc::Sender<Result<pb::PushAck, Status>>,
) -> Result<Ended, Status> {
    let mut summary = pb::PushSummary::default();
    let mut gate = Gate::new(ctx.limits.clone(), ctx.counters.clone());
    let mut acked = 0; // PushAck.next_seq: every lower seq taken
    loop {
        let next = tokio::select! {
            _ = ctx.stop.cancelled() => return Ok(Ended::ByLearner(summary, acked)),
            m = inbound.message() => m.map_err(|s| super::caps::oversize(s, &ctx.counters))?,
        };
        let Some(m) = next else { return Ok(Ended::ByActor(summary, acked)) };
        gate.transitions(Some(0), &m).map_err(|r| r.to_status())?;
        let (actor, incarnation, seq) = (m.actor_id, m.incarnation, m.seq);
        let admit = ctx.table.lock().unwrap_or_else(|e| e.into_inner()).admit(actor, incarnation, seq);
        match admit {
            Admit::Duplicate => ctx.counters.count_duplicate(),
            Admit::Take => {
                tally(&mut summary, &m);
                // Awaiting the bounded queue is the back-pressure: no ack, and HTTP/2
                // flow control stops the actor.
                let sent = tokio::select! {
                    _ = ctx.stop.cancelled() => false,
                    r = ctx.to_learner.send(m) => r.is_ok(),
                };
                if !sent {
                    return Ok(Ended::ByLearner(summary, acked));
                }
            }
        }
        // The table's, not this batch's: another stream of the actor (a resend racing
        // its predecessor) may have taken later ones.
        let next = match incarnation {
            0 => seq + 1,
            _ => ctx.table.lock().unwrap_or_else(|e| e.into_inner()).next_seq(actor, incarnation),
        };
        acked = next.max(seq + 1);
        if out.send(Ok(pb::PushAck { next_seq: acked, summary: None })).await.is_err() {
            return Ok(Ended::Gone);
        }
    }
}

// ---------------------------------------------------------------- client

/// One open `PushAcked` call: the batches go into `tx`; a task reads the
/// acknowledgements (`next_seq`) into `acks` and ends with the learner's summary or the status.
struct AckedCall {
    tx: mpsc::Sender<pb::TransitionBatch>,
    acks: watch::Receiver<u64>,
    reader: JoinHandle<Result<Option<pb::PushSummary>, Status>>,
}

/// Connects to the learner and opens one `PushAcked` call.
fn open_call(
    rt: &Runtime,
    peer: &str,
    addr: &str,
    timeout: Duration,
    auth: SendToken,
    keepalive: KeepAlive,
    tls: Option<&Arc<roam_telemetry::TlsContext>>,
) -> Result<AckedCall, TransportError> {
    let ch = rt.block_on(connect_channel(peer, addr, timeout, keepalive, tls))?;
    let (tx, rx) = mpsc::channel(2);
    let (ack_tx, acks) = watch::channel(0u64);
    let reader = rt.spawn(async move {
        let mut client = LearnerClient::with_interceptor(ch, auth)
            .max_decoding_message_size(MAX_MESSAGE_BYTES)
            .max_encoding_message_size(MAX_MESSAGE_BYTES);
        let mut answers = client.push_acked(ReceiverStream::new(rx)).await?.into_inner();
        while let Some(a) = answers.message().await? {
            ack_tx.send_modify(|v| *v = (*v).max(a.next_seq));
            if a.summary.is_some() {
                return Ok(a.summary);
            }
        }
        Ok(None)
    });
    Ok(AckedCall { tx, acks, reader })
}

/// Whether a call ended because the connection under it broke (the status comes from
/// a transport error: keepalive timeout, reset, EOF) rather than from the learner.
fn link_broke(s: &Status) -> bool {
    std::error::Error::source(s).is_some()
}

/// An actor's gRPC transition sink: one `PushAcked` call, opened again when the link
/// under it broke, fed from the [`ResendBuffer`] of unacknowledged batches. A call the
/// learner ended itself, with its summary or a status, is never reopened.
pub struct GrpcTransitionSink {
    rt: Runtime,
    call: Option<AckedCall>,
    buffer: ResendBuffer,
    /// Stamped on every batch: the learner's duplicate check is per incarnation.
    incarnation: u64,
    timeout: Duration,
    /// `the learner at <addr> (Push)`, for errors.
    peer: String,
    addr: String,
    auth: SendToken,
    keepalive: KeepAlive,
    tls: Option<Arc<roam_telemetry::TlsContext>>,
    /// Calls that ended because the link under them broke (each one reopened).
    pub(super) broken_links: u64,
    /// Batches sent again on reopened calls.
    pub(super) resent: u64,
}

/// What waiting on a call gave.
enum Waited {
    Done,
    TimedOut,
    /// The call ended: [`GrpcTransitionSink::call_ended`] says how.
    Ended,
}

impl GrpcTransitionSink {
    pub fn connect(addr: &str, timeout: Duration, token: Option<&Token>) -> Result<Self, TransportError> {
        Self::connect_with(addr, timeout, &Access::token(token.cloned()), KEEPALIVE)
    }

    /// [`GrpcTransitionSink::connect`] guarded by `access` (its token, over TLS if set).
    pub fn connect_secured(addr: &str, timeout: Duration, access: &Access) -> Result<Self, TransportError> {
        Self::connect_with(addr, timeout, access, KEEPALIVE)
    }

    /// [`GrpcTransitionSink::connect_secured`] with a given keepalive (tests use a short one).
    pub(super) fn connect_with(
        addr: &str,
        timeout: Duration,
        access: &Access,
        keepalive: KeepAlive,
    ) -> Result<Self, TransportError> {
        let rt = runtime(1, "roam-grpc-push")?;
        let peer = super::peer("learner", addr, "Push");
        let auth = SendToken::new(access.token.as_ref());
        let tls = access.tls.clone();
        let call = open_call(&rt, &peer, addr, timeout, auth.clone(), keepalive, tls.as_ref())?;
        Ok(GrpcTransitionSink {
            rt,
            call: Some(call),
            buffer: ResendBuffer::new(RESEND_CAPACITY),
            incarnation: draw_incarnation(),
            timeout,
            peer,
            addr: addr.to_string(),
            auth,
            keepalive,
            tls,
            broken_links: 0,
            resent: 0,
        })
    }

    fn call(&mut self) -> Result<&mut AckedCall, TransportError> {
        self.call.as_mut().ok_or_else(|| TransportError::Local("push after the Push call ended".into()))
    }

    /// Forgets what the learner acknowledged.
    fn absorb_acks(&mut self) {
        if let Some(c) = &self.call {
            let seq = *c.acks.borrow();
            self.buffer.ack(seq);
        }
    }

    /// The call ended: `Ok` when the link under it broke and a new call is open (every
    /// unacknowledged batch to be sent again); else why it ended (the run finished,
    /// a rejection, the learner gone).
    fn call_ended(&mut self) -> Result<(), TransportError> {
        let call =
            self.call.take().ok_or_else(|| TransportError::Local("the Push call already ended".into()))?;
        self.buffer.ack(*call.acks.borrow());
        let ended = self
            .rt
            .block_on(call.reader)
            .map_err(|e| TransportError::Local(format!("the Push task: {e}")))?;
        match ended {
            Ok(Some(summary)) => {
                let why = format!("it closed the Push stream after {} batches", summary.batches);
                Err(TransportError::finished(&self.peer, why))
            }
            Ok(None) => Err(TransportError::protocol(&self.peer, "the Push stream ended without a summary")),
            Err(s) if link_broke(&s) => {
                tracing::warn!("{}: the link broke ({s}); reconnecting", self.peer);
                self.broken_links += 1;
                self.reopen()
            }
            Err(s) => Err(from_status(&self.peer, s)),
        }
    }

    /// Opens a new call, retrying with back-off for up to `timeout` (a partition may
    /// still be healing), and rewinds the buffer onto it.
    fn reopen(&mut self) -> Result<(), TransportError> {
        let (rt, peer, addr, keepalive) = (&self.rt, &self.peer, &self.addr, self.keepalive);
        let (auth, tls) = (&self.auth, self.tls.as_ref());
        let call = super::retry_until(self.timeout, Duration::from_millis(50), |wait| {
            open_call(rt, peer, addr, wait, auth.clone(), keepalive, tls)
        })?;
        self.call = Some(call);
        let again = self.buffer.rewind();
        self.resent += again as u64;
        tracing::info!(addr = %self.addr, resend = again, "Push stream reopened");
        Ok(())
    }

    /// Sends the next unsent batch on the current call.
    fn send_next(&mut self) -> Result<Waited, TransportError> {
        let Some(batch) = self.buffer.next_unsent().cloned() else { return Ok(Waited::Done) };
        let (timeout, tx) = (self.timeout, self.call()?.tx.clone());
        let sent = self.rt.block_on(async { tokio::time::timeout(timeout, tx.send(batch)).await });
        Ok(match sent {
            Ok(Ok(())) => {
                self.buffer.mark_sent();
                Waited::Done
            }
            Ok(Err(_)) => Waited::Ended,
            Err(_) => Waited::TimedOut,
        })
    }

    /// Sends every unsent batch, on a new call when the current one broke.
    fn deliver(&mut self) -> Result<(), TransportError> {
        let mut reopened = 0;
        while self.buffer.next_unsent().is_some() {
            match self.send_next()? {
                Waited::Done => {}
                Waited::TimedOut => return Err(TransportError::timeout(&self.peer, self.timeout)),
                Waited::Ended if reopened < 3 => {
                    self.call_ended()?;
                    reopened += 1;
                }
                Waited::Ended => {
                    return Err(TransportError::unavailable(
                        &self.peer,
                        "the reopened Push stream broke at once",
                    ));
                }
            }
        }
        Ok(())
    }

    /// Waits until the buffer has room: an acknowledgement of its oldest batch.
    fn wait_room(&mut self) -> Result<(), TransportError> {
        let deadline = Instant::now() + self.timeout;
        loop {
            self.absorb_acks();
            let Some(oldest) = self.buffer.oldest().filter(|_| self.buffer.is_full()) else { return Ok(()) };
            let left = deadline.saturating_duration_since(Instant::now());
            let mut acks = self.call()?.acks.clone();
            let waited =
                self.rt.block_on(async { tokio::time::timeout(left, acks.wait_for(|&v| v > oldest)).await });
            match waited {
                Ok(Ok(_)) => {}
                Ok(Err(_)) => {
                    self.call_ended()?;
                    self.deliver()?;
                }
                Err(_) => return Err(TransportError::timeout(&self.peer, self.timeout)),
            }
        }
    }
}

impl TransitionSink for GrpcTransitionSink {
    fn push(&mut self, batch: &pb::TransitionBatch) -> Result<(), TransportError> {
        self.absorb_acks();
        if !self.buffer.holds(batch.seq) {
            self.wait_room()?;
            let mut kept = batch.clone();
            kept.incarnation = self.incarnation;
            self.buffer.offer(kept);
        }
        self.deliver()
    }

    /// Ends the stream; the learner's last answer acknowledges the rest. A link that
    /// broke meanwhile is reopened (and the unacknowledged batches sent again) once.
    fn finish(&mut self) -> Result<pb::PushSummary, TransportError> {
        for _ in 0..2 {
            let call = self
                .call
                .take()
                .ok_or_else(|| TransportError::Local("the Push call already ended".into()))?;
            drop(call.tx);
            let ended = self
                .rt
                .block_on(call.reader)
                .map_err(|e| TransportError::Local(format!("the Push task: {e}")))?;
            self.buffer.ack(*call.acks.borrow());
            match ended {
                Ok(Some(summary)) => return Ok(summary),
                Ok(None) => {
                    return Err(TransportError::protocol(
                        &self.peer,
                        "the Push stream ended without a summary",
                    ));
                }
                Err(s) if link_broke(&s) && !self.buffer.is_empty() => {
                    self.broken_links += 1;
                    self.reopen()?;
                    self.deliver()?;
                }
                Err(s) => return Err(from_status(&self.peer, s)),
            }
        }
        Err(TransportError::unavailable(&self.peer, "the reopened Push stream broke again"))
    }

    fn unacknowledged(&self) -> u64 {
        let arrived = self.call.as_ref().map_or(0, |c| *c.acks.borrow());
        self.buffer.unacknowledged_after(arrived)
    }
}
