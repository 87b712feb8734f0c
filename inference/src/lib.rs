//! The inference role (the paper's reasoner, SEED RL's central inference): batches
//! observations from all actors dynamically ([`batcher`]), runs the current actor
//! network ([`policy::Policy`]; for Double DQN the Q-network answered greedily over
//! its action grid, [`greedy_q::GreedyQPolicy`]), and swaps weights by version without dropping or
//! stalling requests ([`hot_swap`]). Role-level figures live in [`stats::InferenceStats`]
//! for the telemetry crate to export.
//!
//! Entry point: [`run`], with the transport injected as an [`InferenceTransport`]
//! (see [`InferenceTransport::connect`] for gRPC / shm from configuration; in-process
//! endpoints come from `roam_proto::transport::inproc`).

pub mod batcher;
pub mod config;
pub mod greedy_q;
pub mod hot_swap;
pub mod mlp_policy;
pub mod policy;
pub mod stats;

use std::sync::Arc;

use roam_config_core::{KeyPath, Validate};
use roam_proto::transport::grpc::{self, GrpcWeightsSource};
use roam_proto::transport::{
    CancellationToken, Link, ObsEndpoint, TransportConfig, TransportError, TransportKind, WeightsSource,
};
use roam_proto::validate::{Limits, RejectCounters};

pub use config::InferenceConfig;
pub use greedy_q::GreedyQPolicy;
pub use policy::{LinearPolicy, Policy, PolicyError};
pub use stats::InferenceStats;

#[derive(Debug, thiserror::Error)]
pub enum InferenceError {
    #[error(transparent)]
    Transport(#[from] TransportError),
    #[error("invalid configuration: {0}")]
    Config(String),
    #[error("policy: {0}")]
    Policy(String),
    #[error("starting the weights thread: {0}")]
    Thread(#[from] std::io::Error),
}

/// The transport ends the inference role uses.
pub struct InferenceTransport {
    /// Where observation batches arrive and actions leave.
    pub obs: Box<dyn ObsEndpoint>,
    /// Where new weights arrive; `None` serves the initial policy forever.
    pub weights: Option<Box<dyn WeightsSource>>,
}

impl InferenceTransport {
    /// Opens the inference role's ends from configuration: the Act link's server (gRPC
    /// listening on `inference_addr`, or the shm service) and the Weights link's source
    /// (gRPC stream from `learner_addr`, or the shm subscriber). Returns the bound gRPC
    /// address when the Act link is gRPC. `inproc` links are built by the process that
    /// hosts every role (`roam_proto::transport::inproc`), so they are an error here.
    pub fn connect(
        cfg: &TransportConfig,
        limits: Limits,
        counters: Arc<RejectCounters>,
        shutdown: &CancellationToken,
    ) -> Result<(Self, Option<std::net::SocketAddr>), InferenceError> {
        cfg.validate(&KeyPath::new("transport")).map_err(|e| InferenceError::Config(e.to_string()))?;
        let inproc = |link: &str| {
            InferenceError::Config(format!(
                "transport.{link} = inproc needs the single-process runner (roam_proto::transport::inproc)"
            ))
        };
        let (obs, addr): (Box<dyn ObsEndpoint>, _) = match cfg.kind_for(Link::Act) {
            TransportKind::Grpc => {
                let (ep, addr) = grpc::serve_inference_secured(
                    &cfg.inference_addr,
                    limits.clone(),
                    counters.clone(),
                    shutdown.clone(),
                    &cfg.access(),
                )?;
                (Box::new(ep), Some(addr))
            }
            TransportKind::Shm => {
                (Box::new(cfg.shm_links(limits.clone()).obs_endpoint(counters.clone())?), None)
            }
            TransportKind::Inproc => return Err(inproc("act")),
        };
        let weights: Box<dyn WeightsSource> = match cfg.kind_for(Link::Weights) {
            TransportKind::Grpc => Box::new(GrpcWeightsSource::connect_secured(
                &cfg.learner_addr,
                limits.clone(),
                counters,
                shutdown.clone(),
                &cfg.access(),
            )?),
            TransportKind::Shm => Box::new(cfg.shm_links(limits).weights_source(counters)?),
            TransportKind::Inproc => return Err(inproc("weights")),
        };
        Ok((InferenceTransport { obs, weights: Some(weights) }, addr))
    }
}

/// The two policy buffers of the double buffer (same architecture) and the version the active one holds.
pub struct Policies {
    pub active: Box<dyn Policy>,
    pub spare: Box<dyn Policy>,
    pub version: u64,
}

/// Serves until `shutdown` is cancelled, the transport fails, or the learner has
/// finished its run and the actors stopped asking ([`batcher::FINISHED_IDLE`]).
pub fn run(
    config: &InferenceConfig,
    policies: Policies,
    transport: InferenceTransport,
    stats: Arc<InferenceStats>,
    shutdown: CancellationToken,
) -> Result<(), InferenceError> {
    config.validate(&KeyPath::new("inference")).map_err(|e| InferenceError::Config(e.to_string()))?;
    let (od, ad) = (policies.active.obs_dim(), policies.active.act_dim());
    if (policies.spare.obs_dim(), policies.spare.act_dim(), policies.spare.params_len())
        != (od, ad, policies.active.params_len())
    {
        return Err(InferenceError::Policy("the spare policy's shape differs from the active one".into()));
    }
    stats.set_policy_version(policies.version);
    // The weights thread stops with the role, and also when serving fails.
    let shutdown = shutdown.child_token();
    let InferenceTransport { mut obs, weights } = transport;
    let (mut slot, weights_thread) = match weights {
        Some(src) => {
            let (slot, h) = hot_swap::start(
                policies.active,
                policies.spare,
                policies.version,
                src,
                stats.clone(),
                shutdown.clone(),
            )?;
            (slot, Some(h))
        }
        None => (hot_swap::ActiveSlot::fixed(policies.active, policies.version), None),
    };
    let mut batcher = batcher::Batcher::new(config.clone(), od, ad);
    tracing::info!(obs_dim = od, act_dim = ad, max_batch_rows = config.max_batch_rows, "inference serving");
    let res = batcher.run(obs.as_mut(), &mut slot, &stats, &shutdown);
    // Stop the weights thread on any exit path, then drop the endpoints (closing their ports).
    shutdown.cancel();
    if let Some(h) = weights_thread {
        let _ = h.join();
    }
    drop(obs);
    res.map_err(Into::into)
}
