//! What the learner's service tests share: a learner fed by hand over the in-process
//! transport (the test thread pushes batches, the learner ingests them), with its
//! rejection counters and metrics at hand; the parameters of a small test learner;
//! synthetic transition batches.

use std::path::Path;
use std::sync::Arc;

use roam_learner::{LearnerConfig, LearnerParams, LearnerTransport};
use roam_proto::pb;
use roam_proto::transport::InprocHub;
use roam_proto::transport::inproc::InprocTransitionSink;
use roam_proto::validate::{Limits, RejectCounters};
use roam_rl::rate_limiter::RateLimiterConfig;
use roam_run::RunDir;
use roam_telemetry::{LearnerMetrics, Registry};

/// The test's side of a hand-fed learner; `transport` goes to `roam_learner::run`.
#[allow(dead_code)]
pub struct HandFed {
    pub sink: InprocTransitionSink,
    pub counters: Arc<RejectCounters>,
    pub metrics: LearnerMetrics,
    pub registry: Registry,
    /// The hub's other ends (inference's, actors') stay open while the learner runs:
    /// kept, not read, by tests that run the learner on their own thread.
    #[allow(dead_code)]
    pub hub: InprocHub,
}

/// A hand-fed learner's two sides for `obs_dim` / `act_dim` and actor ids 0..2.
#[allow(dead_code)]
pub fn hand_fed(obs_dim: usize, act_dim: usize) -> (HandFed, LearnerTransport) {
    hand_fed_with(Limits { max_actors: 2, ..Limits::new(obs_dim, act_dim) })
}

/// A hand-fed learner's two sides whose gate checks against `limits`.
pub fn hand_fed_with(limits: Limits) -> (HandFed, LearnerTransport) {
    let counters = Arc::new(RejectCounters::default());
    let mut hub = InprocHub::new(limits, counters.clone(), 8);
    let mut registry = Registry::default();
    let metrics = LearnerMetrics::register(&mut registry);
    let transport = LearnerTransport {
        source: Box::new(hub.transition_source.take().unwrap()),
        publisher: Box::new(hub.weights_publisher.take().unwrap()),
        rejected: counters.clone(),
    };
    let sink = hub.transitions.sink();
    (HandFed { sink, counters, metrics, registry, hub }, transport)
}

/// A small learner's parameters over `dir` for `steps` updates: publishes every 10,
/// checkpoints every 50, logs every 25, trains from 100 transitions at half a sample
/// per insert, Scene 1's nav settings, no Q bound. Tests change the fields they are
/// about.
#[allow(dead_code)]
pub fn params(dir: &Path, steps: u64) -> LearnerParams {
    LearnerParams {
        learner: LearnerConfig {
            publish_every: 10,
            checkpoint_every: 50,
            log_every: 25,
            ..Default::default()
        },
        steps,
        replay_capacity: 10_000,
        replay_priority: roam_rl::priority::PriorityConfig::default(),
        rate: RateLimiterConfig { min_size: 100, samples_per_insert: 0.5, error_buffer: 100.0 },
        seed: 3,
        run_dir: RunDir::create_or_open(dir).unwrap(),
        resume_from: None,
        observation: Default::default(),
        env: roam_run::EnvSettings { kind: Some("nav".into()), scene: Some(1), ..Default::default() },
        q_bound: f32::INFINITY,
        health: None,
    }
}

/// `n` plausible transitions (finite, varied, observations in [0, 1], actions in
/// [-1, 1], rewards in [-0.5, 0.5]), numbered from `seq`.
#[allow(dead_code)]
pub fn batch(od: usize, ad: usize, n: usize, seq: u64) -> pb::TransitionBatch {
    let x = |i: usize| ((seq as usize * 31 + i * 7) % 97) as f32 / 97.0;
    pb::TransitionBatch {
        actor_id: 0,
        seq,
        obs_dim: od as u32,
        act_dim: ad as u32,
        count: n as u32,
        policy_version: 1,
        obs: (0..n * od).map(x).collect(),
        actions: (0..n * ad).map(|i| 2.0 * x(i + 3) - 1.0).collect(),
        rewards: (0..n).map(|i| x(i + 5) - 0.5).collect(),
        next_obs: (0..n * od).map(|i| x(i + 1)).collect(),
        terminated: vec![false; n],
        truncated: vec![false; n],
        episodes: vec![],
        incarnation: 0,
        steps: Vec::new(),
    }
}
