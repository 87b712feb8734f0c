//! The learner role (the paper's learner, docs/paper.md; docs/architecture.md
//! "roam-learner"): ingests validated transition batches from every actor into the
//! replay, runs TD3, DDPG or Double DQN continuously under the samples-per-insert
//! rate limiter, publishes the served network (`Agent::policy()`: the actor for
//! TD3/DDPG, the Q-network for Double DQN) with a strictly increasing version every
//! `publish_every` updates, writes checkpoints every `checkpoint_every` updates and
//! on shutdown, and stops by itself once `steps` transitions were ingested.
//!
//! Threads: one ingest thread ([`ingest`]) pulls from the [`TransitionSource`]
//! (which validated every message: a rejected batch never gets here) into a bounded
//! channel; the calling thread owns the replay and the agent ([`role::Learner`]) and
//! alternates "insert while the limiter allows" with "update while the limiter
//! allows". When updates lag, inserts stop, the channel fills, the transport queue
//! fills and the actors' `push` blocks: back-pressure end to end.
//!
//! Discrete actions (Double DQN): transitions carry the normalised continuous action
//! the env got, as for the other algorithms, and the replay stores it as the
//! single-process trainer does (the update maps it to its index with
//! `ActionGrid::index_of`). Only the learner knows the algorithm, so the ingest
//! thread checks every action against the agent's grid ([`check_on_grid`]): a batch
//! with an action that is not one of the discretised values is rejected as a whole,
//! counted as `roam_rejected_messages_total{reason="off_grid"}`, and never reaches
//! the replay.
//!
//! Observations arrive already reduced (the actor min-pools the laser before
//! sending, so every flow carries the reduced state); the learner never reduces.
//!
//! Everything on disk goes through `roam_run::RunDir`: `episodes.csv` and
//! `learner.csv` as typed rows, checkpoints with their metadata schema, `latest`,
//! pruning, the replay saved incrementally with every checkpoint.
//!
//! [`TransitionSource`]: roam_proto::transport::TransitionSource

pub mod config;
mod guard;
mod ingest;
mod interval;
mod replay_saver;
mod role;

pub use config::LearnerConfig;
pub use guard::MAX_CONSECUTIVE_RESTORES;
pub use ingest::check_on_grid;

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use roam_proto::transport::{CancellationToken, RunEnd, TransitionSource, WeightsPublisher};
use roam_proto::validate::RejectCounters;
use roam_rl::agent::Agent;
use roam_rl::rate_limiter::RateLimiterConfig;
use roam_run::{EnvSettings, ObservationLayout, RunDir};
use roam_telemetry::LearnerMetrics;

use role::Learner;

#[derive(Debug, thiserror::Error)]
pub enum LearnerError {
    #[error("learner configuration: {0}")]
    Config(String),
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Checkpoint(#[from] roam_rl::checkpoint::CheckpointError),
    #[error("run directory: {0}")]
    Run(#[from] roam_run::RunDirError),
    #[error("transport: {0}")]
    Transport(#[from] roam_proto::transport::TransportError),
    #[error("replay: {0}")]
    Replay(#[from] roam_rl::replay::ReplayError),
    #[error("learning diverged: {0}")]
    Diverged(String),
}

/// Everything the learner needs besides the agent and the transport.
#[derive(Debug, Clone)]
pub struct LearnerParams {
    pub learner: LearnerConfig,
    /// Stop after this many ingested transitions (`run.steps`).
    pub steps: u64,
    pub replay_capacity: usize,
    /// `[replay.priority]`: prioritized sampling when `alpha > 0` (priorities are
    /// not saved: a resumed replay starts them over, `roam_rl::priority`).
    pub replay_priority: roam_rl::priority::PriorityConfig,
    pub rate: RateLimiterConfig,
    pub seed: u64,
    pub run_dir: RunDir,
    /// Resume from this checkpoint (written by this learner earlier).
    pub resume_from: Option<PathBuf>,
    /// What the checkpoints record of the observation (`obs_dim` is the agent's).
    pub observation: ObservationLayout,
    /// What the checkpoints record of the environment.
    pub env: EnvSettings,
    /// Largest |Q| an update may reach before it counts as divergence, derived from
    /// the environment's reward range (`roam_rl::divergence::q_bound`);
    /// `f32::INFINITY` checks finiteness only.
    pub q_bound: f32,
    /// The flag behind the role's `/healthz`: cleared while the learner cannot
    /// publish finite weights (`MAX_CONSECUTIVE_RESTORES` restores in a row).
    pub health: Option<Arc<AtomicBool>>,
}

/// The learner's transport ends.
pub struct LearnerTransport {
    pub source: Box<dyn TransitionSource>,
    pub publisher: Box<dyn WeightsPublisher>,
    /// The counters the endpoints count rejections in (exported as
    /// `roam_rejected_messages_total{reason}`).
    pub rejected: Arc<RejectCounters>,
}

/// What a finished (or stopped) learner did.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnerReport {
    pub env_steps: u64,
    pub updates: u64,
    pub version: u64,
    pub episodes: u64,
    pub replay_size: usize,
    pub last_checkpoint: Option<PathBuf>,
    /// Replay saves that completed (one with each checkpoint, the final one included).
    pub replay_saves: u64,
    /// Ended because `steps` was reached (else: shutdown or transport loss).
    pub finished: bool,
}

/// Runs the learner until `params.steps` transitions were ingested (then writes the
/// final checkpoint and returns `finished = true`) or `shutdown` is cancelled (then
/// writes a checkpoint too). `agent` is TD3, DDPG (actions in `[-1, 1]`) or Double
/// DQN (actions on its `action_grid()`).
pub fn run(
    params: &LearnerParams,
    agent: Box<dyn Agent>,
    transport: LearnerTransport,
    metrics: LearnerMetrics,
    shutdown: CancellationToken,
) -> Result<LearnerReport, LearnerError> {
    let LearnerTransport { source, publisher, rejected } = transport;
    let mut learner = Learner::new(params, agent, publisher, rejected.clone(), metrics)?;
    if let Some(path) = &params.resume_from {
        learner.restore(path)?;
    }
    let stop = shutdown.child_token();
    let grid = learner.agent().action_grid();
    let (ingest_thread, rx) =
        ingest::spawn(source, params.learner.ingest_queue, stop.clone(), grid, rejected)
            .map_err(|source| LearnerError::Io { path: "learner-ingest thread".into(), source })?;
    // Version v of the weights: the initial weights (or the resumed ones) get v+1.
    let result = learner.publish().and_then(|()| {
        learner.show_counters();
        learner.run_loop(&rx, &shutdown)
    });
    stop.cancel();
    // The actors' streams stay open (held, not read) until the final checkpoint says
    // how the run ended: a learner that fails must never look finished to them.
    let source = ingest_thread.join();
    let report = learner.finish(result);
    if let Ok(mut source) = source {
        source.end_run(&match &report {
            Ok(r) if r.finished => RunEnd::Finished,
            Ok(_) => RunEnd::Stopped,
            Err(e) => RunEnd::Failed(e.to_string()),
        });
    }
    report
}
