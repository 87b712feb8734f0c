//! In-process transport: the three flows over `std::sync::mpsc` channels, for
//! single-process runs and tests. Same validation and semantics as the other
//! transports; observation buffers travel back and forth so a round trip does not
//! allocate once warm.
//!
//! Errors: in one process a role drops its end of a link only when it stops, so a
//! closed channel is the one failure there is. The learner decides when a run ends:
//! a learner end that is gone is [`TransportError::Finished`] when the learner said
//! so ([`TransitionSource::end_run`] with [`RunEnd::Finished`]) and
//! [`TransportError::Unavailable`] when it failed or never said; an inference end
//! that is gone is [`TransportError::Unavailable`], as over the other transports
//! ([`gone`] is the one place that says so).

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender, SyncSender};
use std::time::Duration;

use std::sync::{Arc, OnceLock};

use super::{
    ActReply, ActionClient, ObsEndpoint, PendingSlots, RunEnd, Ticket, TransitionSink, TransitionSource,
    TransportError, WeightsPublisher, WeightsSource, WeightsUpdate,
};
use crate::pb;
use crate::validate::{Gate, Limits, RejectCounters, Rejection, WeightsGate};

/// The in-process peers, as errors name them.
const INFERENCE: &str = "the inference server (in-process)";
const LEARNER: &str = "the learner (in-process)";

/// The error for a link whose other end `peer` was dropped (see the module comment);
/// `end` is how the learner said its run ended, if it did.
fn gone(peer: &'static str, what: &str, end: Option<&RunEnd>) -> TransportError {
    let detail = format!("its end of the {what} link was dropped");
    match end {
        Some(RunEnd::Finished) if peer == LEARNER => TransportError::finished(peer, detail),
        Some(RunEnd::Failed(why)) => TransportError::unavailable(peer, format!("{detail}: it failed: {why}")),
        Some(RunEnd::Stopped) => {
            TransportError::unavailable(peer, format!("{detail}: it was stopped before its budget"))
        }
        _ if peer == LEARNER => TransportError::unavailable(peer, format!("{detail} without ending the run")),
        _ => TransportError::unavailable(peer, detail),
    }
}

/// How the learner said its run ended, shared by a transitions link's ends.
type Ended = Arc<OnceLock<RunEnd>>;

type Reply = Result<(ActReply, Vec<f32>), Rejection>;

struct Req {
    /// Unique per client, the stream key of the seq check.
    client: u64,
    actor_id: u32,
    seq: u64,
    batch: usize,
    /// Observations on the way in, actions on the way back.
    buf: Vec<f32>,
    reply: SyncSender<Reply>,
}

/// Creates the inference link: the server endpoint and a factory of actor clients.
pub fn inference_link(
    limits: Limits,
    counters: Arc<RejectCounters>,
) -> (InprocObsEndpoint, InprocActionConnector) {
    let (tx, rx) = mpsc::channel();
    let alive = Arc::new(AtomicBool::new(true));
    (
        InprocObsEndpoint {
            rx,
            peeked: None,
            pending: PendingSlots::default(),
            obs_dim: limits.obs_dim,
            gate: Gate::new(limits, counters),
            alive: alive.clone(),
        },
        InprocActionConnector { tx, alive },
    )
}

/// Makes [`InprocActionClient`]s for the link; cheap to clone.
#[derive(Clone)]
pub struct InprocActionConnector {
    tx: Sender<Req>,
    /// False once the endpoint is dropped.
    alive: Arc<AtomicBool>,
}

/// How often a client waiting for its answer checks that the endpoint still exists.
const LIVENESS_CHECK: Duration = Duration::from_millis(20);

impl InprocActionConnector {
    pub fn client(&self, actor_id: u32) -> InprocActionClient {
        let (reply_tx, reply_rx) = mpsc::sync_channel(1);
        static NEXT: AtomicU64 = AtomicU64::new(1);
        let client = NEXT.fetch_add(1, Ordering::Relaxed);
        InprocActionClient {
            client,
            actor_id,
            seq: 0,
            tx: self.tx.clone(),
            reply_tx,
            reply_rx,
            buf: Vec::new(),
            alive: self.alive.clone(),
        }
    }
}

pub struct InprocActionClient {
    client: u64,
    actor_id: u32,
    seq: u64,
    tx: Sender<Req>,
    reply_tx: SyncSender<Reply>,
    reply_rx: Receiver<Reply>,
    buf: Vec<f32>,
    alive: Arc<AtomicBool>,
}

impl InprocActionClient {
    /// The answer to the request in flight. The client's own reply sender keeps the
    /// reply channel open, and a request still queued when the endpoint is dropped
    /// is never answered, so a plain `recv` could wait forever at shutdown: the wait
    /// checks the endpoint's liveness every [`LIVENESS_CHECK`].
    fn wait_reply(&self) -> Result<Reply, TransportError> {
        loop {
            match self.reply_rx.recv_timeout(LIVENESS_CHECK) {
                Ok(r) => return Ok(r),
                Err(RecvTimeoutError::Timeout) if self.alive.load(Ordering::Acquire) => {}
                // Gone: an answer sent just before the drop still counts.
                Err(_) => return self.reply_rx.try_recv().map_err(|_| gone(INFERENCE, "act", None)),
            }
        }
    }
}

impl ActionClient for InprocActionClient {
    fn act(&mut self, obs: &[f32], batch: usize, actions: &mut [f32]) -> Result<ActReply, TransportError> {
        self.seq += 1;
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        buf.extend_from_slice(obs);
        let req = Req {
            client: self.client,
            actor_id: self.actor_id,
            seq: self.seq,
            batch,
            buf,
            reply: self.reply_tx.clone(),
        };
        self.tx.send(req).map_err(|_| gone(INFERENCE, "act", None))?;
        let (reply, buf) = self.wait_reply()??;
        super::check_answer_len(INFERENCE, buf.len(), actions.len())?;
        actions.copy_from_slice(&buf);
        self.buf = buf;
        Ok(reply)
    }
}

pub struct InprocObsEndpoint {
    rx: Receiver<Req>,
    peeked: Option<Req>,
    pending: PendingSlots<Req>,
    /// The request carries no dim of its own: its rows are this long.
    obs_dim: usize,
    gate: Gate,
    alive: Arc<AtomicBool>,
}

impl Drop for InprocObsEndpoint {
    fn drop(&mut self) {
        self.alive.store(false, Ordering::Release);
    }
}

impl InprocObsEndpoint {
    fn take(&mut self) -> Option<Req> {
        self.peeked.take().or_else(|| self.rx.try_recv().ok())
    }
}

impl ObsEndpoint for InprocObsEndpoint {
    fn try_next(&mut self, obs: &mut Vec<f32>) -> Result<Option<Ticket>, TransportError> {
        while let Some(req) = self.take() {
            let shape = (self.obs_dim, req.batch);
            if let Err(r) = self.gate.obs(req.client as u128, req.actor_id, req.seq, shape, &req.buf) {
                let _ = req.reply.send(Err(r));
                continue;
            }
            obs.extend_from_slice(&req.buf);
            let ticket = Ticket { slot: 0, actor_id: req.actor_id, seq: req.seq, batch: req.batch };
            let slot = self.pending.insert(req);
            return Ok(Some(Ticket { slot, ..ticket }));
        }
        Ok(None)
    }

    fn wait(&mut self, timeout: Duration) -> Result<(), TransportError> {
        if self.peeked.is_some() {
            return Ok(());
        }
        match super::recv_polling(&self.rx, timeout) {
            Ok(r) => self.peeked = Some(r),
            Err(RecvTimeoutError::Timeout) => {}
            // No connector left: nothing will ever come, but that is the caller's shutdown to decide.
            Err(RecvTimeoutError::Disconnected) => std::thread::sleep(timeout),
        }
        Ok(())
    }

    fn respond(
        &mut self,
        ticket: Ticket,
        actions: &[f32],
        policy_version: u64,
    ) -> Result<(), TransportError> {
        let mut req = self.pending.take(ticket.slot)?;
        req.buf.clear();
        req.buf.extend_from_slice(actions);
        // A client that went away is not an error of the server.
        let _ = req.reply.send(Ok((ActReply { seq: req.seq, policy_version }, req.buf)));
        Ok(())
    }
}

/// Creates the transitions link with room for `capacity` batches in flight (back-pressure beyond).
pub fn transitions_link(
    capacity: usize,
    limits: Limits,
    counters: Arc<RejectCounters>,
) -> (InprocTransitionConnector, InprocTransitionSource) {
    let (tx, rx) = mpsc::sync_channel(capacity.max(1));
    let ended = Ended::default();
    let source = InprocTransitionSource { rx, gate: Gate::new(limits, counters), ended: ended.clone() };
    (InprocTransitionConnector { tx, ended }, source)
}

#[derive(Clone)]
pub struct InprocTransitionConnector {
    tx: SyncSender<pb::TransitionBatch>,
    ended: Ended,
}

impl InprocTransitionConnector {
    pub fn sink(&self) -> InprocTransitionSink {
        InprocTransitionSink {
            tx: Some(self.tx.clone()),
            summary: pb::PushSummary::default(),
            ended: self.ended.clone(),
        }
    }
}

pub struct InprocTransitionSink {
    tx: Option<SyncSender<pb::TransitionBatch>>,
    summary: pb::PushSummary,
    ended: Ended,
}

impl TransitionSink for InprocTransitionSink {
    fn push(&mut self, batch: &pb::TransitionBatch) -> Result<(), TransportError> {
        let tx = self.tx.as_ref().ok_or_else(|| TransportError::Local("push after finish".into()))?;
        tx.send(batch.clone()).map_err(|_| gone(LEARNER, "transitions", self.ended.get()))?;
        super::tally(&mut self.summary, batch);
        Ok(())
    }

    fn finish(&mut self) -> Result<pb::PushSummary, TransportError> {
        self.tx = None;
        Ok(self.summary)
    }
}

pub struct InprocTransitionSource {
    rx: Receiver<pb::TransitionBatch>,
    gate: Gate,
    ended: Ended,
}

impl TransitionSource for InprocTransitionSource {
    fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<pb::TransitionBatch>, TransportError> {
        loop {
            let b = match self.rx.recv_timeout(timeout) {
                Ok(b) => b,
                Err(RecvTimeoutError::Timeout) => return Ok(None),
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(TransportError::finished(
                        "every actor (in-process)",
                        "every sink was dropped",
                    ));
                }
            };
            // A rejected batch is counted by the gate and dropped.
            if self.gate.transitions(None, &b).is_ok() {
                return Ok(Some(b));
            }
        }
    }

    fn end_run(&mut self, end: &RunEnd) {
        let _ = self.ended.set(end.clone());
    }
}

/// Creates the weights link (learner publisher, inference source).
pub fn weights_link(
    limits: Limits,
    counters: Arc<RejectCounters>,
) -> (InprocWeightsPublisher, InprocWeightsSource) {
    let (tx, rx) = mpsc::channel();
    (
        InprocWeightsPublisher { tx },
        InprocWeightsSource { rx, gate: WeightsGate::new(limits, counters), backlog: VecDeque::new() },
    )
}

pub struct InprocWeightsPublisher {
    tx: Sender<WeightsUpdate>,
}

impl WeightsPublisher for InprocWeightsPublisher {
    fn publish(&mut self, version: u64, flat: &[f32]) -> Result<(), TransportError> {
        self.tx
            .send(WeightsUpdate { version, flat: flat.to_vec() })
            .map_err(|_| gone(INFERENCE, "weights", None))
    }
}

pub struct InprocWeightsSource {
    rx: Receiver<WeightsUpdate>,
    gate: WeightsGate,
    backlog: VecDeque<WeightsUpdate>,
}

impl WeightsSource for InprocWeightsSource {
    fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<WeightsUpdate>, TransportError> {
        if self.backlog.is_empty() {
            match self.rx.recv_timeout(timeout) {
                Ok(w) => self.backlog.push_back(w),
                Err(RecvTimeoutError::Timeout) => return Ok(None),
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(gone(LEARNER, "weights", Some(&RunEnd::Finished)));
                }
            }
        }
        while let Ok(w) = self.rx.try_recv() {
            self.backlog.push_back(w);
        }
        // Only the newest counts; older ones in the backlog are superseded.
        let newest = self.backlog.pop_back();
        self.backlog.clear();
        let Some(w) = newest else { return Ok(None) };
        self.gate.admit(w.version, &w.flat)?;
        Ok(Some(w))
    }
}
