//! In-process transport: round trips from several actors, rejections, transitions and weights.

mod common;

use std::sync::Arc;
use std::time::Duration;

use common::*;
use roam_proto::transport::TransportError;
use roam_proto::transport::{
    ActionClient, TransitionSink, TransitionSource, WeightsPublisher, WeightsSource, inproc,
};
use roam_proto::validate::{RejectCounters, RejectReason};

#[test]
fn act_round_trip_from_three_actors() {
    let counters = Arc::new(RejectCounters::default());
    let (mut ep, conn) = inproc::inference_link(limits(), counters.clone());
    let server = std::thread::spawn(move || echo(&mut ep, 3 * 20));
    let actors: Vec<_> = (0..3)
        .map(|id| {
            let mut c = conn.client(id);
            std::thread::spawn(move || {
                for k in 0..20 {
                    let batch = 1 + (k % 3);
                    let obs = obs_rows(batch, (id * 100 + k as u32) as f32);
                    let mut a = vec![0.0; batch * ACT_DIM];
                    let r = c.act(&obs, batch, &mut a).unwrap();
                    assert_eq!(r.policy_version, 7);
                    assert_eq!(a, expected_actions(&obs, batch));
                }
            })
        })
        .collect();
    for a in actors {
        a.join().unwrap();
    }
    server.join().unwrap();
    assert_eq!(counters.total(), 0);
}

#[test]
fn bad_observations_are_rejected_and_counted() {
    let counters = Arc::new(RejectCounters::default());
    let (mut ep, conn) = inproc::inference_link(limits(), counters.clone());
    let mut c = conn.client(0);
    let server = std::thread::spawn(move || echo(&mut ep, 1));
    let mut obs = obs_rows(2, 0.0);
    obs[1] = f32::NAN;
    let mut a = vec![0.0; 2 * ACT_DIM];
    match c.act(&obs, 2, &mut a) {
        Err(TransportError::Rejected(r)) => assert_eq!(r.reason, RejectReason::NonFinite),
        other => panic!("expected a rejection, got {other:?}"),
    }
    // Wrong length: 2 rows announced, 7 floats sent.
    match c.act(&obs_rows(2, 0.0)[..7], 2, &mut a) {
        Err(TransportError::Rejected(r)) => assert_eq!(r.reason, RejectReason::Dimension),
        other => panic!("expected a rejection, got {other:?}"),
    }
    // The stream still works after rejections.
    let obs = obs_rows(2, 5.0);
    c.act(&obs, 2, &mut a).unwrap();
    assert_eq!(a, expected_actions(&obs, 2));
    server.join().unwrap();
    assert_eq!(counters.get(RejectReason::NonFinite), 1);
    assert_eq!(counters.get(RejectReason::Dimension), 1);
}

#[test]
fn transitions_pass_validation_and_bad_ones_never_arrive() {
    let counters = Arc::new(RejectCounters::default());
    let (conn, mut src) = inproc::transitions_link(4, limits(), counters.clone());
    let mut sink = conn.sink();
    sink.push(&transition_batch(0, 1, 3)).unwrap();
    let mut bad = transition_batch(0, 2, 3);
    bad.rewards[0] = f32::NAN;
    sink.push(&bad).unwrap();
    sink.push(&transition_batch(0, 3, 2)).unwrap();
    let a = src.recv_timeout(Duration::from_secs(1)).unwrap().unwrap();
    let b = src.recv_timeout(Duration::from_secs(1)).unwrap().unwrap();
    assert_eq!((a.seq, b.seq), (1, 3));
    assert!(src.recv_timeout(Duration::from_millis(10)).unwrap().is_none());
    assert_eq!(counters.get(RejectReason::NonFinite), 1);
    let s = sink.finish().unwrap();
    assert_eq!(s.transitions, 8);
}

#[test]
fn weights_source_keeps_only_the_newest_and_refuses_old_versions() {
    let counters = Arc::new(RejectCounters::default());
    let (mut publisher, mut src) = inproc::weights_link(limits(), counters.clone());
    publisher.publish(1, &[1.0; 8]).unwrap();
    publisher.publish(2, &[2.0; 8]).unwrap();
    let w = src.recv_timeout(Duration::from_secs(1)).unwrap().unwrap();
    assert_eq!(w.version, 2);
    assert_eq!(w.flat, vec![2.0; 8]);
    publisher.publish(2, &[3.0; 8]).unwrap();
    assert!(src.recv_timeout(Duration::from_secs(1)).is_err());
    assert_eq!(counters.get(RejectReason::Version), 1);
}

/// A request still queued (or taken but unanswered) when the inference endpoint is
/// dropped gets `Unavailable`, not an endless wait: the shutdown race that once
/// hung an actor in learner/tests/service.rs.
#[test]
fn a_request_the_endpoint_never_answers_ends_when_the_endpoint_is_dropped() {
    let counters = Arc::new(RejectCounters::default());
    let (mut ep, conn) = inproc::inference_link(limits(), counters);
    let waiters: Vec<_> = (0..2u32)
        .map(|id| {
            let mut c = conn.client(id);
            std::thread::spawn(move || {
                let mut a = vec![0.0; ACT_DIM];
                c.act(&obs_rows(1, id as f32), 1, &mut a)
            })
        })
        .collect();
    // Take one request into the endpoint's pending slots, leave the other queued.
    let mut obs = Vec::new();
    let deadline = std::time::Instant::now() + Duration::from_secs(5);
    while roam_proto::transport::ObsEndpoint::try_next(&mut ep, &mut obs).unwrap().is_none() {
        assert!(std::time::Instant::now() < deadline, "no request arrived");
        std::thread::sleep(Duration::from_millis(1));
    }
    std::thread::sleep(Duration::from_millis(50));
    drop(ep);
    for w in waiters {
        let r = w.join().unwrap();
        assert!(matches!(r, Err(TransportError::Unavailable { .. })), "{r:?}");
    }
}
