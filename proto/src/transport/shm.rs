//! Shared-memory transport over iceoryx2 (roles on one host), no tokio anywhere.
//!
//! - observations → actions: one request/response service `roam/<run>/obs`
//!   (`[f32]` + [`ObsHeader`] requests, `[f32]` + [`ActHeader`] responses). The
//!   inference server holds the active requests of several actors at once, which is
//!   what lets it batch across actors; the actor spins on its pending response.
//! - transitions: publish/subscribe `roam/<run>/transitions` ([`TransitionHeader`]),
//!   one subscriber (the learner). Back-pressure: the subscriber's queue is bounded,
//!   overflow is off, and a publisher whose sample was not delivered retries until it
//!   is (or its timeout passes) instead of dropping data.
//! - weights: publish/subscribe `roam/<run>/weights` ([`WeightsHeader`]) with
//!   history 1 and safe overflow, so a late subscriber gets the latest version and a
//!   slow one only ever sees the newest.
//!
//! Every service is opened with the same settings by both sides ([`ShmLinks`]).
//! Dropping a port and its node removes the segments it created; the last one out
//! removes the service. [`ShmConfig::node`] also cleans up after dead nodes.
//!
//! Errors: an iceoryx2 call that fails is this side's own failure
//! ([`TransportError::Local`], through [`ice`]); a bad `[transport.shm]` is
//! [`TransportError::Config`] (the `From<ShmError>` below); a server that is absent or
//! went away is [`TransportError::Unavailable`]; a publisher whose samples nobody
//! takes in time is [`TransportError::Timeout`] (iceoryx2 cannot tell a busy
//! learner from an absent one).

use std::sync::Arc;
use std::time::{Duration, Instant};

use iceoryx2::active_request::ActiveRequest;
use iceoryx2::node::Node;
use iceoryx2::port::client::Client;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::server::Server;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PsFactory;
use iceoryx2::service::port_factory::request_response::PortFactory as RrFactory;

use super::{
    ActReply, ActionClient, ObsEndpoint, PendingSlots, Spin, Ticket, TransitionSink, TransitionSource,
    TransportError, WeightsPublisher, WeightsSource, WeightsUpdate,
};
use crate::pb;
use crate::shm::{
    ActHeader, EpisodeRecord, Ipc, MAX_EPISODES_PER_BATCH, ObsHeader, ShmConfig, ShmError, TransitionHeader,
    WeightsHeader, service_name, transition_payload_len, write_transition_payload,
};
use crate::validate::{Gate, Limits, RejectCounters, RejectReason, Rejection, WeightsGate};

type ActFactory = RrFactory<Ipc, [f32], ObsHeader, [f32], ActHeader>;
type ActServer = Server<Ipc, [f32], ObsHeader, [f32], ActHeader>;
type ActClient = Client<Ipc, [f32], ObsHeader, [f32], ActHeader>;
type ActRequest = ActiveRequest<Ipc, [f32], ObsHeader, [f32], ActHeader>;

/// Maps a failed iceoryx2 call to this side's own failure, naming what it was doing.
fn ice<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> TransportError + '_ {
    move |e| TransportError::from(ShmError::Iceoryx(format!("{what}: {e:?}")))
}

impl From<ShmError> for TransportError {
    fn from(e: ShmError) -> Self {
        match e {
            ShmError::Config(m) => TransportError::Config(m),
            ShmError::Iceoryx(m) => TransportError::Local(format!("iceoryx2: {m}")),
        }
    }
}

/// Opens (or creates) the services of one run with the settings both sides must share.
pub struct ShmLinks {
    pub cfg: ShmConfig,
    pub limits: Limits,
    /// Waiting strategy of every blocking call.
    pub spin: Spin,
    /// Most time a blocking call (act, push) waits for its peer before failing.
    pub timeout: Duration,
    /// Transition batches the learner's queue holds before publishers feel back-pressure.
    pub transitions_queue: usize,
}

impl ShmLinks {
    pub fn new(cfg: ShmConfig, limits: Limits) -> Self {
        ShmLinks {
            cfg,
            limits,
            spin: Spin::default(),
            timeout: Duration::from_secs(10),
            transitions_queue: 16,
        }
    }

    fn act_service(&self, node: &Node<Ipc>) -> Result<ActFactory, TransportError> {
        let name = service_name(&self.cfg.service_name("obs"))?;
        node.service_builder(&name)
            .request_response::<[f32], [f32]>()
            .request_user_header::<ObsHeader>()
            .response_user_header::<ActHeader>()
            .max_clients(self.limits.max_actors as usize)
            .max_servers(1)
            .max_nodes(self.limits.max_actors as usize + 2)
            .max_active_requests_per_client(1)
            .max_response_buffer_size(1)
            .open_or_create()
            .map_err(ice("opening service roam/<run>/obs"))
    }

    fn transitions_service(
        &self,
        node: &Node<Ipc>,
    ) -> Result<PsFactory<Ipc, [f32], TransitionHeader>, TransportError> {
        let name = service_name(&self.cfg.service_name("transitions"))?;
        node.service_builder(&name)
            .publish_subscribe::<[f32]>()
            .user_header::<TransitionHeader>()
            .max_publishers(self.limits.max_actors as usize)
            .max_subscribers(1)
            .max_nodes(self.limits.max_actors as usize + 2)
            .history_size(0)
            .subscriber_max_buffer_size(self.transitions_queue)
            .enable_safe_overflow(false)
            .open_or_create()
            .map_err(ice("opening service roam/<run>/transitions"))
    }

    fn weights_service(
        &self,
        node: &Node<Ipc>,
    ) -> Result<PsFactory<Ipc, [f32], WeightsHeader>, TransportError> {
        let name = service_name(&self.cfg.service_name("weights"))?;
        node.service_builder(&name)
            .publish_subscribe::<[f32]>()
            .user_header::<WeightsHeader>()
            .max_publishers(1)
            .max_subscribers(8)
            .max_nodes(10)
            .history_size(1)
            .subscriber_max_buffer_size(1)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(ice("opening service roam/<run>/weights"))
    }

    /// The inference server's endpoint.
    pub fn obs_endpoint(&self, counters: Arc<RejectCounters>) -> Result<ShmObsEndpoint, TransportError> {
        let node = self.cfg.node("inference")?;
        let service = self.act_service(&node)?;
        let server = service
            .server_builder()
            .initial_max_slice_len(self.limits.max_obs_rows * self.limits.act_dim.max(1))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(ice("creating the inference server port"))?;
        Ok(ShmObsEndpoint {
            server,
            _service: service,
            _node: node,
            pending: PendingSlots::default(),
            gate: Gate::new(self.limits.clone(), counters),
            spin: self.spin,
        })
    }

    /// An actor's client.
    pub fn action_client(&self, actor_id: u32) -> Result<ShmActionClient, TransportError> {
        let node = self.cfg.node(&format!("actor{actor_id}"))?;
        let service = self.act_service(&node)?;
        let client = service
            .client_builder()
            .initial_max_slice_len(self.limits.max_obs_rows * self.limits.obs_dim)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(ice("creating the actor's client port"))?;
        Ok(ShmActionClient {
            client,
            _service: service,
            _node: node,
            actor_id,
            seq: 0,
            spin: self.spin,
            timeout: self.timeout,
            peer: format!("the inference server on {}", self.cfg.service_name("obs")),
        })
    }

    /// An actor's transition sink.
    pub fn transition_sink(&self, actor_id: u32) -> Result<ShmTransitionSink, TransportError> {
        let node = self.cfg.node(&format!("actor{actor_id}-tx"))?;
        let service = self.transitions_service(&node)?;
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(transition_payload_len(64, self.limits.obs_dim, self.limits.act_dim))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(ice("creating the transitions publisher"))?;
        Ok(ShmTransitionSink {
            publisher,
            _service: service,
            _node: node,
            spin: self.spin,
            timeout: self.timeout,
            summary: pb::PushSummary::default(),
            peer: format!("the learner on {}", self.cfg.service_name("transitions")),
        })
    }

    /// The learner's transition source.
    pub fn transition_source(
        &self,
        counters: Arc<RejectCounters>,
    ) -> Result<ShmTransitionSource, TransportError> {
        let node = self.cfg.node("learner-rx")?;
        let service = self.transitions_service(&node)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(self.transitions_queue)
            .create()
            .map_err(ice("creating the transitions subscriber"))?;
        Ok(ShmTransitionSource {
            subscriber,
            _service: service,
            _node: node,
            gate: Gate::new(self.limits.clone(), counters),
            spin: self.spin,
            drained: std::collections::VecDeque::new(),
            drain_max: self.transitions_queue.max(1) * (self.limits.max_actors as usize).max(1),
        })
    }

    /// The learner's weights publisher.
    pub fn weights_publisher(&self) -> Result<ShmWeightsPublisher, TransportError> {
        let node = self.cfg.node("learner-weights")?;
        let service = self.weights_service(&node)?;
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(self.limits.weight_floats.max(1024))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(ice("creating the weights publisher"))?;
        Ok(ShmWeightsPublisher { publisher, _service: service, _node: node })
    }

    /// The inference server's weights source.
    pub fn weights_source(&self, counters: Arc<RejectCounters>) -> Result<ShmWeightsSource, TransportError> {
        let node = self.cfg.node("inference-weights")?;
        let service = self.weights_service(&node)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(1)
            .create()
            .map_err(ice("creating the weights subscriber"))?;
        Ok(ShmWeightsSource {
            subscriber,
            _service: service,
            _node: node,
            gate: WeightsGate::new(self.limits.clone(), counters),
            spin: self.spin,
        })
    }
}

// Field order matters for drop order: ports, then their service, then the node.

pub struct ShmActionClient {
    client: ActClient,
    _service: ActFactory,
    _node: Node<Ipc>,
    actor_id: u32,
    seq: u64,
    spin: Spin,
    timeout: Duration,
    /// `the inference server on roam/<run>/obs`, for errors.
    peer: String,
}

type PendingAct = iceoryx2::pending_response::PendingResponse<Ipc, [f32], ObsHeader, [f32], ActHeader>;
type ActResponse = iceoryx2::response::Response<Ipc, [f32], ActHeader>;

impl ShmActionClient {
    /// Sends the request; with no server yet (starting, or restarting under the
    /// supervisor) it sends again until one is connected or the timeout passes.
    fn send_request(&self, header: ObsHeader, obs: &[f32]) -> Result<PendingAct, TransportError> {
        let start = Instant::now();
        loop {
            let mut req = self.client.loan_slice_uninit(obs.len()).map_err(ice("loaning a request"))?;
            *req.user_header_mut() = header;
            let req = req.write_from_slice(obs);
            let pending = req.send().map_err(ice("sending a request"))?;
            if pending.number_of_server_connections() > 0 {
                return Ok(pending);
            }
            if start.elapsed() >= self.timeout {
                let why = format!("no server connected within {:?}", self.timeout);
                return Err(TransportError::unavailable(&self.peer, why));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Waits (spinning, see [`Spin`]) for the answer to `pending`.
    fn await_response(&self, pending: &PendingAct) -> Result<ActResponse, TransportError> {
        let mut got = Err(TransportError::timeout(&self.peer, self.timeout));
        self.spin.wait_until(self.timeout, || match pending.receive() {
            Ok(Some(r)) => {
                got = Ok(r);
                true
            }
            // The server answers, then drops its end: look once more before calling it gone.
            Ok(None) if !pending.is_connected() => {
                got = match pending.receive() {
                    Ok(Some(r)) => Ok(r),
                    _ => Err(TransportError::unavailable(&self.peer, "the server went away")),
                };
                true
            }
            Ok(None) => false,
            Err(e) => {
                got = Err(ice("receiving a response")(e));
                true
            }
        });
        got
    }
}

impl ActionClient for ShmActionClient {
    fn act(&mut self, obs: &[f32], batch: usize, actions: &mut [f32]) -> Result<ActReply, TransportError> {
        self.seq += 1;
        let header = ObsHeader {
            seq: self.seq,
            actor_id: self.actor_id,
            dim: obs.len().checked_div(batch).unwrap_or(0) as u32,
            batch: batch as u32,
            _pad: 0,
        };
        let pending = self.send_request(header, obs)?;
        let resp = self.await_response(&pending)?;
        let h = *resp.user_header();
        if h.status != 0 {
            return Err(match RejectReason::from_code(h.status) {
                Some(reason) => Rejection::new(reason, "rejected by the inference server").into(),
                None => TransportError::protocol(&self.peer, format!("unknown rejection code {}", h.status)),
            });
        }
        super::check_answer_len(&self.peer, resp.payload().len(), actions.len())?;
        actions.copy_from_slice(resp.payload());
        Ok(ActReply { seq: h.seq, policy_version: h.policy_version })
    }
}

pub struct ShmObsEndpoint {
    server: ActServer,
    _service: ActFactory,
    _node: Node<Ipc>,
    pending: PendingSlots<ActRequest>,
    gate: Gate,
    spin: Spin,
}

impl ShmObsEndpoint {
    fn reject(&self, req: ActRequest, r: Rejection) -> Result<(), TransportError> {
        let h = *req.user_header();
        let mut resp = req.loan_slice_uninit(0).map_err(ice("loaning a rejection"))?;
        *resp.user_header_mut() =
            ActHeader { seq: h.seq, policy_version: 0, dim: 0, batch: 0, status: r.reason.code(), _pad: 0 };
        let resp = resp.write_from_slice(&[]);
        resp.send().map_err(ice("sending a rejection"))?;
        Ok(())
    }
}

impl ObsEndpoint for ShmObsEndpoint {
    fn try_next(&mut self, obs: &mut Vec<f32>) -> Result<Option<Ticket>, TransportError> {
        while let Some(req) = self.server.receive().map_err(ice("receiving a request"))? {
            let h = *req.user_header();
            let shape = (h.dim as usize, h.batch as usize);
            let check = self.gate.obs(req.origin().value(), h.actor_id, h.seq, shape, req.payload());
            if let Err(r) = check {
                self.reject(req, r)?;
                continue;
            }
            obs.extend_from_slice(req.payload());
            let slot = self.pending.insert(req);
            return Ok(Some(Ticket { slot, actor_id: h.actor_id, seq: h.seq, batch: h.batch as usize }));
        }
        Ok(None)
    }

    fn wait(&mut self, timeout: Duration) -> Result<(), TransportError> {
        let server = &self.server;
        self.spin.wait_until(timeout, || server.has_requests().unwrap_or(true));
        Ok(())
    }

    fn respond(
        &mut self,
        ticket: Ticket,
        actions: &[f32],
        policy_version: u64,
    ) -> Result<(), TransportError> {
        let req = self.pending.take(ticket.slot)?;
        let mut resp = req.loan_slice_uninit(actions.len()).map_err(ice("loaning a response"))?;
        *resp.user_header_mut() = ActHeader {
            seq: ticket.seq,
            policy_version,
            dim: (actions.len() / ticket.batch.max(1)) as u32,
            batch: ticket.batch as u32,
            status: 0,
            _pad: 0,
        };
        let resp = resp.write_from_slice(actions);
        // A client that died meanwhile makes send fail; that is not the server's failure.
        if let Err(e) = resp.send() {
            tracing::debug!(actor = ticket.actor_id, "response not delivered: {e:?}");
        }
        Ok(())
    }
}

pub struct ShmTransitionSink {
    publisher: Publisher<Ipc, [f32], TransitionHeader>,
    _service: PsFactory<Ipc, [f32], TransitionHeader>,
    _node: Node<Ipc>,
    spin: Spin,
    timeout: Duration,
    summary: pb::PushSummary,
    /// `the learner on roam/<run>/transitions`, for errors.
    peer: String,
}

/// The fixed header of a transitions sample (episode reports included).
fn transition_header(m: &pb::TransitionBatch) -> TransitionHeader {
    let mut h = TransitionHeader {
        seq: m.seq,
        policy_version: m.policy_version,
        actor_id: m.actor_id,
        obs_dim: m.obs_dim,
        act_dim: m.act_dim,
        count: m.count,
        n_episodes: m.episodes.len() as u32,
        _pad: 0,
        episodes: [EpisodeRecord::default(); MAX_EPISODES_PER_BATCH],
    };
    for (slot, e) in h.episodes.iter_mut().zip(&m.episodes) {
        *slot = EpisodeRecord {
            episode_return: e.episode_return,
            policy_version: e.policy_version,
            actor_id: e.actor_id,
            env_index: e.env_index,
            length: e.length,
            outcome: e.outcome,
        };
    }
    h
}

/// What the fixed layout can carry: every column as long as `count` says, and no more
/// episode reports than the header holds. The learner checks the rest on arrival.
fn fits_layout(m: &pb::TransitionBatch, len: usize) -> Result<(), Rejection> {
    if m.episodes.len() > MAX_EPISODES_PER_BATCH {
        return Err(Rejection::new(
            RejectReason::TooLarge,
            format!("{} episode reports exceed {MAX_EPISODES_PER_BATCH} per batch", m.episodes.len()),
        ));
    }
    let n = m.count as usize;
    // terminated, truncated and steps: one float each per row (no step counts: all 1).
    let floats = m.obs.len() + m.actions.len() + m.rewards.len() + m.next_obs.len() + 3 * n;
    let steps_fit = m.steps.is_empty() || m.steps.len() == n;
    if floats != len || m.terminated.len() != n || m.truncated.len() != n || !steps_fit {
        return Err(Rejection::new(RejectReason::Dimension, "transition columns disagree with count"));
    }
    Ok(())
}

impl ShmTransitionSink {
    /// Publishes one sample; returns whether a subscriber took it.
    fn publish_once(&self, m: &pb::TransitionBatch, len: usize) -> Result<bool, TransportError> {
        let mut sample =
            self.publisher.loan_slice_uninit(len).map_err(ice("loaning a transitions sample"))?;
        *sample.user_header_mut() = transition_header(m);
        let mut sample = sample.write_from_fn(|_| 0.0);
        write_transition_payload(m, sample.payload_mut());
        Ok(sample.send().map_err(ice("sending transitions"))? > 0)
    }
}

impl TransitionSink for ShmTransitionSink {
    fn push(&mut self, m: &pb::TransitionBatch) -> Result<(), TransportError> {
        let len = transition_payload_len(m.count as usize, m.obs_dim as usize, m.act_dim as usize);
        fits_layout(m, len)?;
        let start = Instant::now();
        while !self.publish_once(m, len)? {
            // The learner's queue is full (or it is not up yet): back-pressure, wait and retry.
            if start.elapsed() >= self.timeout {
                return Err(TransportError::timeout(&self.peer, self.timeout));
            }
            std::thread::sleep(self.spin.sleep.max(Duration::from_micros(100)));
        }
        super::tally(&mut self.summary, m);
        Ok(())
    }

    fn finish(&mut self) -> Result<pb::PushSummary, TransportError> {
        Ok(self.summary)
    }
}

/// The learner's end of the transitions service.
///
/// Fairness: iceoryx2's `Subscriber::receive` scans its publisher connections in a
/// fixed order and returns the first sample it finds, so when the learner is the
/// bottleneck a fast first actor always has a sample ready and the others are never
/// read (measured: over `up --transport shm` every episode came from actor 0 while
/// actor 1 sat in back-pressure). The source therefore takes *every* sample that is
/// waiting, from every connection, in one sweep (bounded by `drain_max` = queue ×
/// actors) and hands them out in that order before it looks again: each actor gets
/// its queued batches through once per sweep.
pub struct ShmTransitionSource {
    subscriber: Subscriber<Ipc, [f32], TransitionHeader>,
    _service: PsFactory<Ipc, [f32], TransitionHeader>,
    _node: Node<Ipc>,
    gate: Gate,
    spin: Spin,
    /// Validated batches of the last sweep, not yet handed out.
    drained: std::collections::VecDeque<pb::TransitionBatch>,
    drain_max: usize,
}

impl ShmTransitionSource {
    /// Receives every waiting sample (at most `drain_max`), validating each; the
    /// good ones go to `drained`, the bad ones are counted and dropped.
    fn sweep(&mut self) -> Result<(), TransportError> {
        for _ in 0..self.drain_max {
            let Some(s) = self.subscriber.receive().map_err(ice("receiving transitions"))? else {
                break;
            };
            let m = crate::shm::read_transition(s.user_header(), s.payload());
            let expect = transition_payload_len(m.count as usize, m.obs_dim as usize, m.act_dim as usize);
            // A rejected batch is counted by the gate and dropped.
            let check = if s.payload().len() != expect {
                let why = format!("payload has {} floats, header implies {expect}", s.payload().len());
                Err(self.gate.reject(Rejection::new(RejectReason::Dimension, why)))
            } else {
                self.gate.transitions(Some(s.origin().value()), &m)
            };
            if check.is_ok() {
                self.drained.push_back(m);
            }
        }
        Ok(())
    }
}

impl TransitionSource for ShmTransitionSource {
    fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<pb::TransitionBatch>, TransportError> {
        let start = Instant::now();
        loop {
            if let Some(m) = self.drained.pop_front() {
                return Ok(Some(m));
            }
            self.sweep()?;
            if let Some(m) = self.drained.pop_front() {
                return Ok(Some(m));
            }
            let left = timeout.saturating_sub(start.elapsed());
            if left.is_zero() {
                return Ok(None);
            }
            let sub = &self.subscriber;
            self.spin.wait_until(left, || sub.has_samples().unwrap_or(true));
        }
    }
}

pub struct ShmWeightsPublisher {
    publisher: Publisher<Ipc, [f32], WeightsHeader>,
    _service: PsFactory<Ipc, [f32], WeightsHeader>,
    _node: Node<Ipc>,
}

impl WeightsPublisher for ShmWeightsPublisher {
    fn publish(&mut self, version: u64, flat: &[f32]) -> Result<(), TransportError> {
        let mut sample =
            self.publisher.loan_slice_uninit(flat.len()).map_err(ice("loaning a weights sample"))?;
        *sample.user_header_mut() = WeightsHeader { version, len: flat.len() as u64 };
        let sample = sample.write_from_slice(flat);
        sample.send().map_err(ice("sending weights"))?;
        Ok(())
    }

    fn tick(&mut self) -> Result<(), TransportError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.publisher.update_connections().map_err(ice("updating weights subscribers"))
    }
}

pub struct ShmWeightsSource {
    subscriber: Subscriber<Ipc, [f32], WeightsHeader>,
    _service: PsFactory<Ipc, [f32], WeightsHeader>,
    _node: Node<Ipc>,
    gate: WeightsGate,
    spin: Spin,
}

impl WeightsSource for ShmWeightsSource {
    fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<WeightsUpdate>, TransportError> {
        let sub = &self.subscriber;
        if !self.spin.wait_until(timeout, || sub.has_samples().unwrap_or(true)) {
            return Ok(None);
        }
        let mut newest = None;
        while let Some(s) = self.subscriber.receive().map_err(ice("receiving weights"))? {
            newest = Some(s);
        }
        let Some(s) = newest else { return Ok(None) };
        let h = *s.user_header();
        if h.len as usize != s.payload().len() {
            let why = format!("weights header says {} floats, payload has {}", h.len, s.payload().len());
            return Err(self.gate.reject(Rejection::new(RejectReason::Dimension, why)).into());
        }
        self.gate.admit(h.version, s.payload())?;
        Ok(Some(WeightsUpdate { version: h.version, flat: s.payload().to_vec() }))
    }
}
