//! Building each role's transport ends from a [`TransportConfig`], so role code never
//! names a transport. gRPC and shm ends are built here; in-process ends come from one
//! [`InprocHub`] that the single-process runner creates and hands to every role.

use std::net::SocketAddr;
use std::sync::Arc;

use roam_config_core::{KeyPath, Validate};

use super::config::{Link, TransportConfig};
use super::grpc::{self, GrpcActionClient, GrpcTransitionSink};
use super::{
    ActionClient, CancellationToken, TransitionSink, TransitionSource, TransportError, TransportKind,
    WeightsPublisher, inproc,
};
use crate::validate::{Limits, RejectCounters};

/// An actor's ends: inference client and transition sink.
pub type ActorEnds = (Box<dyn ActionClient>, Box<dyn TransitionSink>);
/// The learner's ends: transition source, weights publisher, bound gRPC address if any.
pub type LearnerEnds = (Box<dyn TransitionSource>, Box<dyn WeightsPublisher>, Option<SocketAddr>);

fn needs_hub(link: &str) -> TransportError {
    TransportError::Config(format!(
        "transport.{link} = inproc: in-process links are built by the single-process runner (InprocHub)"
    ))
}

/// An actor's two ends: its inference client and its transition sink. `pipelined`:
/// the actor keeps several Act requests in flight (`actor.inflight_groups` > 1), so a
/// gRPC client drives its stream on a thread of its own
/// ([`GrpcActionClient::connect_pipelined`]).
pub fn actor_ends(
    cfg: &TransportConfig,
    actor_id: u32,
    limits: Limits,
    pipelined: bool,
) -> Result<ActorEnds, TransportError> {
    cfg.validate(&KeyPath::new("transport")).map_err(|e| TransportError::Config(e.to_string()))?;
    let access = cfg.access();
    let (addr, timeout) = (&cfg.inference_addr, cfg.timeout());
    let act: Box<dyn ActionClient> = match cfg.kind_for(Link::Act) {
        TransportKind::Grpc if pipelined => {
            Box::new(GrpcActionClient::connect_pipelined(addr, actor_id, timeout, &access)?)
        }
        TransportKind::Grpc => Box::new(GrpcActionClient::connect_secured(addr, actor_id, timeout, &access)?),
        TransportKind::Shm => Box::new(cfg.shm_links(limits.clone()).action_client(actor_id)?),
        TransportKind::Inproc => return Err(needs_hub("act")),
    };
    let sink: Box<dyn TransitionSink> = match cfg.kind_for(Link::Transitions) {
        TransportKind::Grpc => {
            Box::new(GrpcTransitionSink::connect_secured(&cfg.learner_addr, cfg.timeout(), &access)?)
        }
        TransportKind::Shm => Box::new(cfg.shm_links(limits).transition_sink(actor_id)?),
        TransportKind::Inproc => return Err(needs_hub("transitions")),
    };
    Ok((act, sink))
}

/// The learner's two ends: where transitions arrive and where weights leave
/// (`cfg.transitions_queue` batches wait before actors feel back-pressure). Returns the
/// bound gRPC address when a link is gRPC.
pub fn learner_ends(
    cfg: &TransportConfig,
    limits: Limits,
    counters: Arc<RejectCounters>,
    shutdown: &CancellationToken,
) -> Result<LearnerEnds, TransportError> {
    cfg.validate(&KeyPath::new("transport")).map_err(|e| TransportError::Config(e.to_string()))?;
    let (tk, wk) = (cfg.kind_for(Link::Transitions), cfg.kind_for(Link::Weights));
    if tk == TransportKind::Inproc {
        return Err(needs_hub("transitions"));
    }
    if wk == TransportKind::Inproc {
        return Err(needs_hub("weights"));
    }
    // One gRPC server carries both learner services when either link is gRPC.
    let grpc_ends = if tk == TransportKind::Grpc || wk == TransportKind::Grpc {
        Some(grpc::serve_learner_secured(
            &cfg.learner_addr,
            limits.clone(),
            counters.clone(),
            grpc::Intake { queue: cfg.transitions_queue, push_window: cfg.push_window_kib * 1024 },
            shutdown.clone(),
            &cfg.access(),
        )?)
    } else {
        None
    };
    let links = cfg.shm_links(limits);
    let addr = grpc_ends.as_ref().map(|e| e.2);
    let (grpc_src, grpc_pub) = match grpc_ends {
        Some((s, p, _)) => (Some(s), Some(p)),
        None => (None, None),
    };
    let source: Box<dyn TransitionSource> = match (tk, grpc_src) {
        (TransportKind::Grpc, Some(s)) => Box::new(s),
        _ => Box::new(links.transition_source(counters)?),
    };
    let publisher: Box<dyn WeightsPublisher> = match (wk, grpc_pub) {
        (TransportKind::Grpc, Some(p)) => Box::new(p),
        _ => Box::new(links.weights_publisher()?),
    };
    Ok((source, publisher, addr))
}

/// Every in-process link of a single-process run, created together.
pub struct InprocHub {
    pub obs_endpoint: Option<inproc::InprocObsEndpoint>,
    pub actions: inproc::InprocActionConnector,
    pub transitions: inproc::InprocTransitionConnector,
    pub transition_source: Option<inproc::InprocTransitionSource>,
    pub weights_publisher: Option<inproc::InprocWeightsPublisher>,
    pub weights_source: Option<inproc::InprocWeightsSource>,
}

impl InprocHub {
    /// `queue`: transition batches in flight before actors block.
    pub fn new(limits: Limits, counters: Arc<RejectCounters>, queue: usize) -> Self {
        let (ep, actions) = inproc::inference_link(limits.clone(), counters.clone());
        let (transitions, src) = inproc::transitions_link(queue, limits.clone(), counters.clone());
        let (wp, ws) = inproc::weights_link(limits, counters);
        InprocHub {
            obs_endpoint: Some(ep),
            actions,
            transitions,
            transition_source: Some(src),
            weights_publisher: Some(wp),
            weights_source: Some(ws),
        }
    }

    /// An actor's ends on this hub.
    pub fn actor_ends(&self, actor_id: u32) -> ActorEnds {
        (Box::new(self.actions.client(actor_id)), Box::new(self.transitions.sink()))
    }
}
