//! In-process transport: the three flows over `std::sync::mpsc` channels, for
//! single-process runs and tests. Same validation and semantics as the other
//! transports; observation buffers travel back and forth so a round trip does not
//! allocate once warm.

use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender, SyncSender};
use std::time::Duration;

use super::{
    ActReply, ActionClient, ObsEndpoint, PendingSlots, Ticket, TransitionSink, TransitionSource,
    TransportError, WeightsPublisher, WeightsSource, WeightsUpdate,
};
use crate::pb;
use crate::validate::{self, Limits, RejectCounters, Rejection, SeqTracker};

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
            limits,
            counters,
            seqs: SeqTracker::default(),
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
        let gone = || TransportError::Disconnected("inference server stopped".into());
        loop {
            match self.reply_rx.recv_timeout(LIVENESS_CHECK) {
                Ok(r) => return Ok(r),
                Err(RecvTimeoutError::Timeout) if self.alive.load(Ordering::Acquire) => {}
                // Gone: an answer sent just before the drop still counts.
                Err(_) => return self.reply_rx.try_recv().map_err(|_| gone()),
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
        self.tx.send(req).map_err(|_| TransportError::Disconnected("inference server stopped".into()))?;
        let (reply, buf) = self.wait_reply()??;
        if buf.len() != actions.len() {
            return Err(TransportError::Other(format!(
                "{} action floats returned, caller expects {}",
                buf.len(),
                actions.len()
            )));
        }
        actions.copy_from_slice(&buf);
        self.buf = buf;
        Ok(reply)
    }
}

pub struct InprocObsEndpoint {
    rx: Receiver<Req>,
    peeked: Option<Req>,
    pending: PendingSlots<Req>,
    limits: Limits,
    counters: Arc<RejectCounters>,
    seqs: SeqTracker,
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
            let check =
                validate::check_obs(req.actor_id, self.limits.obs_dim, req.batch, &req.buf, &self.limits)
                    .and_then(|_| self.seqs.check(req.client as u128, req.actor_id, req.seq));
            if let Err(r) = check {
                let _ = req.reply.send(Err(self.counters.reject(r)));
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
    (InprocTransitionConnector { tx }, InprocTransitionSource { rx, limits, counters })
}

#[derive(Clone)]
pub struct InprocTransitionConnector {
    tx: SyncSender<pb::TransitionBatch>,
}

impl InprocTransitionConnector {
    pub fn sink(&self) -> InprocTransitionSink {
        InprocTransitionSink { tx: Some(self.tx.clone()), summary: pb::PushSummary::default() }
    }
}

pub struct InprocTransitionSink {
    tx: Option<SyncSender<pb::TransitionBatch>>,
    summary: pb::PushSummary,
}

impl TransitionSink for InprocTransitionSink {
    fn push(&mut self, batch: &pb::TransitionBatch) -> Result<(), TransportError> {
        let tx = self.tx.as_ref().ok_or_else(|| TransportError::Disconnected("sink finished".into()))?;
        tx.send(batch.clone()).map_err(|_| TransportError::Disconnected("learner stopped".into()))?;
        self.summary.batches += 1;
        self.summary.transitions += batch.count as u64;
        self.summary.episodes += batch.episodes.len() as u64;
        Ok(())
    }

    fn finish(&mut self) -> Result<pb::PushSummary, TransportError> {
        self.tx = None;
        Ok(self.summary)
    }
}

pub struct InprocTransitionSource {
    rx: Receiver<pb::TransitionBatch>,
    limits: Limits,
    counters: Arc<RejectCounters>,
}

impl TransitionSource for InprocTransitionSource {
    fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<pb::TransitionBatch>, TransportError> {
        loop {
            let b = match self.rx.recv_timeout(timeout) {
                Ok(b) => b,
                Err(RecvTimeoutError::Timeout) => return Ok(None),
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(TransportError::Disconnected("every actor's sink is gone".into()));
                }
            };
            match validate::check_transition_batch(&b, &self.limits) {
                Ok(()) => return Ok(Some(b)),
                Err(r) => {
                    self.counters.reject(r);
                }
            }
        }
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
        InprocWeightsSource { rx, have: None, limits, counters, backlog: VecDeque::new() },
    )
}

pub struct InprocWeightsPublisher {
    tx: Sender<WeightsUpdate>,
}

impl WeightsPublisher for InprocWeightsPublisher {
    fn publish(&mut self, version: u64, flat: &[f32]) -> Result<(), TransportError> {
        self.tx
            .send(WeightsUpdate { version, flat: flat.to_vec() })
            .map_err(|_| TransportError::Disconnected("inference server stopped".into()))
    }
}

pub struct InprocWeightsSource {
    rx: Receiver<WeightsUpdate>,
    have: Option<u64>,
    limits: Limits,
    counters: Arc<RejectCounters>,
    backlog: VecDeque<WeightsUpdate>,
}

impl WeightsSource for InprocWeightsSource {
    fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<WeightsUpdate>, TransportError> {
        if self.backlog.is_empty() {
            match self.rx.recv_timeout(timeout) {
                Ok(w) => self.backlog.push_back(w),
                Err(RecvTimeoutError::Timeout) => return Ok(None),
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(TransportError::Disconnected("learner stopped".into()));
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
        match validate::check_weights(w.version, self.have, &w.flat, &self.limits) {
            Ok(()) => {
                self.have = Some(w.version);
                Ok(Some(w))
            }
            Err(r) => Err(self.counters.reject(r).into()),
        }
    }
}
