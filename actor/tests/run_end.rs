//! How an actor's run ends, decided on the transport error's variant: the learner
//! ending the run (`Finished`) is a clean stop; a learner that vanished
//! (`Unavailable`) fails the actor only under `learner_may_restart`; back-pressure
//! (`Timeout`) is retried; an inference server that stays unavailable is an error,
//! and so is one that serves actions outside the normalised action space.
//! Fake transport ends around real Pendulum envs.

use std::collections::VecDeque;

use roam_actor::{ActorConfig, ActorError, ActorParams};
use roam_proto::pb;
use roam_proto::transport::{ActReply, ActionClient, CancellationToken, TransitionSink, TransportError};
use roam_proto::validate::RejectReason;
use roam_sim::Pendulum;
use roam_telemetry::{ActorMetrics, Registry};

/// Answers every request with actions all equal to `fill`, or fails with `fail` from
/// its first call.
struct Served {
    fill: f32,
    fail: Option<fn() -> TransportError>,
}

impl Served {
    fn zeros() -> Self {
        Served { fill: 0.0, fail: None }
    }

    fn failing(fail: fn() -> TransportError) -> Self {
        Served { fill: 0.0, fail: Some(fail) }
    }
}

impl ActionClient for Served {
    fn act(&mut self, _obs: &[f32], _batch: usize, actions: &mut [f32]) -> Result<ActReply, TransportError> {
        if let Some(f) = self.fail {
            return Err(f());
        }
        actions.fill(self.fill);
        Ok(ActReply { seq: 0, policy_version: 3 })
    }
}

/// Accepts batches, then answers each push with the next scripted error, if any.
struct Scripted {
    accepted: usize,
    accept_first: usize,
    errors: VecDeque<TransportError>,
}

impl TransitionSink for Scripted {
    fn push(&mut self, _batch: &pb::TransitionBatch) -> Result<(), TransportError> {
        if self.accepted >= self.accept_first
            && let Some(e) = self.errors.pop_front()
        {
            return Err(e);
        }
        self.accepted += 1;
        Ok(())
    }

    fn finish(&mut self) -> Result<pb::PushSummary, TransportError> {
        Ok(pb::PushSummary { batches: self.accepted as u64, ..Default::default() })
    }
}

fn learner(e: fn(String, String) -> TransportError) -> TransportError {
    e("the learner at 127.0.0.1:1 (Push)".into(), "test".into())
}

fn finished(peer: String, detail: String) -> TransportError {
    TransportError::Finished { peer, detail }
}

fn unavailable(peer: String, detail: String) -> TransportError {
    TransportError::Unavailable { peer, detail }
}

fn run(
    client: Served,
    errors: Vec<TransportError>,
    learner_may_restart: bool,
    max_steps: u64,
) -> Result<roam_actor::ActorReport, ActorError> {
    let params = ActorParams {
        actor: ActorConfig { envs: 2, push_batch: 8, ..Default::default() },
        id: 0,
        actors: 1,
        random_steps: 0,
        seed: 5,
        max_steps,
        exploration: Default::default(),
        start_episodes: 0,
        learner_may_restart,
        n_step: 1,
        gamma: 0.99,
    };
    let envs = (0..2).map(|_| Pendulum::default()).collect();
    let sink = Scripted { accepted: 0, accept_first: 2, errors: errors.into() };
    let metrics = ActorMetrics::register(&mut Registry::default());
    roam_actor::run(&params, envs, None, Box::new(client), Box::new(sink), metrics, CancellationToken::new())
}

#[test]
fn the_learner_ending_the_run_is_a_clean_stop() {
    for may_restart in [false, true] {
        let r = run(Served::zeros(), vec![learner(finished)], may_restart, 0);
        let r = r.unwrap();
        assert_eq!(r.batches, 2, "{r:?}");
        assert_eq!(r.last_policy_version, 3);
    }
}

#[test]
fn a_vanished_learner_fails_the_actor_only_when_learners_restart() {
    let r = run(Served::zeros(), vec![learner(unavailable)], true, 0);
    assert!(matches!(r, Err(ActorError::LearnerLost(TransportError::Unavailable { .. }))), "{r:?}");
    let r = run(Served::zeros(), vec![learner(unavailable)], false, 0);
    assert_eq!(r.unwrap().batches, 2);
}

#[test]
fn back_pressure_is_retried_and_max_steps_ends_the_run() {
    let busy = || TransportError::Timeout { peer: "the learner".into(), after: std::time::Duration::ZERO };
    let r = run(Served::zeros(), vec![busy(), busy()], false, 40);
    let r = r.unwrap();
    assert_eq!(r.env_steps, 40);
    assert!(r.batches >= 4, "{r:?}");
}

#[test]
fn an_inference_server_that_stays_unavailable_is_an_error() {
    let gone = || TransportError::Unavailable { peer: "the inference server".into(), detail: "test".into() };
    let r = run(Served::failing(gone), vec![], false, 0);
    assert!(matches!(r, Err(ActorError::Transport(TransportError::Unavailable { .. }))), "{r:?}");
    let refused =
        || TransportError::Unauthenticated { peer: "the inference server".into(), detail: "test".into() };
    let r = run(Served::failing(refused), vec![], true, 0);
    assert!(matches!(r, Err(ActorError::Transport(TransportError::Unauthenticated { .. }))), "{r:?}");
}

#[test]
fn actions_served_outside_the_action_space_fail_the_actor() {
    // Actions cross the wire normalised to [-1, 1]; a NaN or a huge one would reach
    // the envs (and, as transitions, the learner), so the actor refuses it loudly.
    for (fill, reason) in [(f32::NAN, RejectReason::NonFinite), (5.0, RejectReason::OutOfRange)] {
        let r = run(Served { fill, fail: None }, vec![], false, 40);
        match r {
            Err(ActorError::Transport(TransportError::Rejected(rej))) => {
                assert_eq!(rej.reason, reason, "{rej}");
                assert!(rej.detail.contains("actions"), "{rej}");
            }
            other => panic!("served {fill}: {other:?}"),
        }
    }
    // The edges of the space are fine.
    let r = run(Served { fill: -1.0, fail: None }, vec![], false, 40);
    assert_eq!(r.unwrap().env_steps, 40);
}
