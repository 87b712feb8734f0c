//! What the learner's service tests share: a learner fed by hand over the in-process
//! transport (the test thread pushes batches, the learner ingests them), with its
//! rejection counters and metrics at hand.

use std::sync::Arc;

use roam_learner::LearnerTransport;
use roam_proto::transport::InprocHub;
use roam_proto::transport::inproc::InprocTransitionSink;
use roam_proto::validate::{Limits, RejectCounters};
use roam_telemetry::{LearnerMetrics, Registry};

/// The test's side of a hand-fed learner; `transport` goes to `roam_learner::run`.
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
