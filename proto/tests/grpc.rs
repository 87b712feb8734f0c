//! gRPC transport on 127.0.0.1 with ephemeral ports: Act end to end, rejections with
//! INVALID_ARGUMENT, port in use, health SERVING, Push with back-pressure, Weights.

mod common;

use std::sync::Arc;
use std::time::Duration;

use common::*;
use roam_proto::transport::grpc::{self, GrpcActionClient, GrpcTransitionSink, GrpcWeightsSource};
use roam_proto::transport::{
    ActionClient, CancellationToken, ObsEndpoint, TransitionSink, TransitionSource, TransportError,
    WeightsPublisher, WeightsSource,
};
use roam_proto::validate::{RejectCounters, RejectReason};

const T: Duration = Duration::from_secs(10);

#[test]
fn act_end_to_end_from_two_actors() {
    let counters = Arc::new(RejectCounters::default());
    let stop = CancellationToken::new();
    let (mut ep, addr) =
        grpc::serve_inference("127.0.0.1:0", limits(), counters.clone(), stop.clone(), None).unwrap();
    let server = std::thread::spawn(move || {
        echo(&mut ep, 2 * 15);
        ep // kept open until every actor has its last answer
    });
    let actors: Vec<_> = (0..2)
        .map(|id| {
            let addr = addr.to_string();
            std::thread::spawn(move || {
                let mut c = GrpcActionClient::connect(&addr, id, T, None).unwrap();
                for k in 0..15 {
                    let batch = 1 + (k % 4);
                    let obs = obs_rows(batch, (id * 100 + k as u32) as f32);
                    let mut a = vec![0.0; batch * ACT_DIM];
                    let r = c.act(&obs, batch, &mut a).unwrap();
                    assert_eq!(r.seq, k as u64 + 1);
                    assert_eq!(r.policy_version, 7);
                    assert_eq!(a, expected_actions(&obs, batch));
                }
            })
        })
        .collect();
    let ep = server.join().unwrap();
    for a in actors {
        a.join().unwrap();
    }
    drop(ep);
    stop.cancel();
    assert_eq!(counters.total(), 0);
}

#[test]
fn bad_batch_gets_invalid_argument_and_is_counted() {
    let counters = Arc::new(RejectCounters::default());
    let (mut ep, addr) =
        grpc::serve_inference("127.0.0.1:0", limits(), counters.clone(), CancellationToken::new(), None)
            .unwrap();
    let mut c = GrpcActionClient::connect(&addr.to_string(), 0, T, None).unwrap();
    let mut obs = obs_rows(1, 0.0);
    obs[2] = f32::NAN;
    let mut a = vec![0.0; ACT_DIM];
    match c.act(&obs, 1, &mut a) {
        Err(TransportError::Rejected(r)) => assert_eq!(r.reason, RejectReason::NonFinite),
        other => panic!("expected INVALID_ARGUMENT non_finite, got {other:?}"),
    }
    assert_eq!(counters.get(RejectReason::NonFinite), 1);
    // The rejected request never reached the server.
    let mut buf = Vec::new();
    assert!(ep.try_next(&mut buf).unwrap().is_none());

    // Wrong dims on a new stream.
    let mut c = GrpcActionClient::connect(&addr.to_string(), 0, T, None).unwrap();
    match c.act(&[0.0; 6], 2, &mut [0.0; 4]) {
        Err(TransportError::Rejected(r)) => assert_eq!(r.reason, RejectReason::Dimension),
        other => panic!("expected INVALID_ARGUMENT dimension, got {other:?}"),
    }
    assert_eq!(counters.get(RejectReason::Dimension), 1);
}

#[test]
fn port_in_use_is_a_clear_error() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let counters = Arc::new(RejectCounters::default());
    match grpc::serve_inference(&addr, limits(), counters.clone(), CancellationToken::new(), None) {
        Err(e @ TransportError::Bind { .. }) => {
            let msg = e.to_string();
            assert!(msg.contains(&addr), "{msg}");
        }
        Err(e) => panic!("expected a bind error, got {e}"),
        Ok(_) => panic!("bound a port that is in use"),
    }
    assert!(matches!(
        grpc::serve_learner(&addr, limits(), counters, 4, CancellationToken::new(), None),
        Err(TransportError::Bind { .. })
    ));
}

#[test]
fn connecting_to_nothing_fails_within_the_timeout() {
    let free = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().to_string();
    match GrpcActionClient::connect(&free, 0, Duration::from_secs(2), None) {
        Err(TransportError::Unavailable { peer, .. }) => assert!(peer.contains(&free), "{peer}"),
        Err(e) => panic!("expected a connect error, got {e}"),
        Ok(_) => panic!("connected to a closed port"),
    }
}

#[test]
fn health_answers_serving_on_both_servers() {
    let counters = Arc::new(RejectCounters::default());
    let stop = CancellationToken::new();
    let (_ep, iaddr) =
        grpc::serve_inference("127.0.0.1:0", limits(), counters.clone(), stop.clone(), None).unwrap();
    let (_src, _pubw, laddr) =
        grpc::serve_learner("127.0.0.1:0", limits(), counters, 4, stop.clone(), None).unwrap();
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    rt.block_on(async {
        use roam_proto::tonic_health::pb::{
            HealthCheckRequest, health_check_response::ServingStatus, health_client::HealthClient,
        };
        for (addr, svc) in
            [(iaddr, "roam.v1.Inference"), (laddr, "roam.v1.Learner"), (iaddr, ""), (laddr, "")]
        {
            let ch = roam_proto::tonic::transport::Endpoint::from_shared(format!("http://{addr}"))
                .unwrap()
                .connect()
                .await
                .unwrap();
            let mut h = HealthClient::new(ch);
            let r = h.check(HealthCheckRequest { service: svc.into() }).await.unwrap().into_inner();
            assert_eq!(r.status, ServingStatus::Serving as i32, "{svc} at {addr}");
        }
    });
    stop.cancel();
}

#[test]
fn push_delivers_validated_batches_and_rejects_bad_ones() {
    let counters = Arc::new(RejectCounters::default());
    let stop = CancellationToken::new();
    let (mut src, _w, addr) =
        grpc::serve_learner("127.0.0.1:0", limits(), counters.clone(), 2, stop.clone(), None).unwrap();
    let mut sink = GrpcTransitionSink::connect(&addr.to_string(), T, None).unwrap();
    // More batches than the queue holds: the sink blocks until the learner drains (back-pressure).
    let pusher = std::thread::spawn(move || {
        for seq in 1..=6 {
            sink.push(&transition_batch(1, seq, 4)).unwrap();
        }
        sink.finish().unwrap()
    });
    let mut got = Vec::new();
    while got.len() < 6 {
        if let Some(b) = src.recv_timeout(T).unwrap() {
            got.push(b.seq);
        } else {
            panic!("no batch within {T:?}");
        }
    }
    assert_eq!(got, vec![1, 2, 3, 4, 5, 6]);
    let summary = pusher.join().unwrap();
    assert_eq!((summary.batches, summary.transitions, summary.episodes), (6, 24, 6));

    let mut sink = GrpcTransitionSink::connect(&addr.to_string(), T, None).unwrap();
    let mut bad = transition_batch(1, 1, 4);
    bad.obs.pop();
    let first = sink.push(&bad);
    let err = match first {
        Err(e) => e,
        Ok(()) => sink
            .push(&transition_batch(1, 2, 4))
            .err()
            .or_else(|| sink.finish().err())
            .expect("bad batch accepted"),
    };
    assert!(matches!(err, TransportError::Rejected(ref r) if r.reason == RejectReason::Dimension), "{err}");
    assert_eq!(counters.get(RejectReason::Dimension), 1);
    assert!(src.recv_timeout(Duration::from_millis(100)).unwrap().is_none());
    stop.cancel();
}

#[test]
fn weights_stream_delivers_the_newest_version() {
    let counters = Arc::new(RejectCounters::default());
    let stop = CancellationToken::new();
    let (_src, mut publisher, addr) =
        grpc::serve_learner("127.0.0.1:0", limits(), counters.clone(), 2, stop.clone(), None).unwrap();
    publisher.publish(1, &[0.5; 1000]).unwrap();
    let mut ws =
        GrpcWeightsSource::connect(&addr.to_string(), limits(), counters, stop.clone(), None).unwrap();
    let w = ws.recv_timeout(T).unwrap().expect("first version");
    assert_eq!((w.version, w.flat.len()), (1, 1000));
    publisher.publish(2, &[0.25; 1000]).unwrap();
    let w = ws.recv_timeout(T).unwrap().expect("second version");
    assert_eq!(w.version, 2);
    assert!(w.flat.iter().all(|&x| x == 0.25));
    stop.cancel();
}

#[test]
fn actor_client_survives_an_inference_server_restart() {
    let counters = Arc::new(RejectCounters::default());
    let (ep, addr) =
        grpc::serve_inference("127.0.0.1:0", limits(), counters.clone(), CancellationToken::new(), None)
            .unwrap();
    let serve = |mut ep: grpc::GrpcObsEndpoint, n| {
        std::thread::spawn(move || {
            echo(&mut ep, n);
            ep
        })
    };
    let first = serve(ep, 1);
    let mut c = GrpcActionClient::connect(&addr.to_string(), 0, T, None).unwrap();
    let obs = obs_rows(1, 1.0);
    let mut a = vec![0.0; ACT_DIM];
    c.act(&obs, 1, &mut a).unwrap();
    drop(first.join().unwrap()); // the server goes away
    let (ep, addr2) =
        grpc::serve_inference(&addr.to_string(), limits(), counters, CancellationToken::new(), None).unwrap();
    assert_eq!(addr, addr2);
    let second = serve(ep, 1);
    let obs = obs_rows(1, 2.0);
    c.act(&obs, 1, &mut a).unwrap();
    assert_eq!(a, expected_actions(&obs, 1));
    drop(second.join().unwrap());
}

#[test]
fn with_a_token_calls_without_it_are_refused_and_counted() {
    use roam_telemetry::Token;
    let token = Token::parse("run-secret_1", "test").unwrap();
    let wrong = Token::parse("other-secret", "test").unwrap();
    let counters = Arc::new(RejectCounters::default());
    let stop = CancellationToken::new();
    let (mut ep, iaddr) =
        grpc::serve_inference("127.0.0.1:0", limits(), counters.clone(), stop.clone(), Some(token.clone()))
            .unwrap();
    let (mut src, mut publisher, laddr) =
        grpc::serve_learner("127.0.0.1:0", limits(), counters.clone(), 2, stop.clone(), Some(token.clone()))
            .unwrap();
    let unauthenticated = |e: TransportError| matches!(e, TransportError::Unauthenticated { .. });

    // Act: no token and a wrong one are refused; the run's token is answered.
    for t in [None, Some(&wrong)] {
        match GrpcActionClient::connect(&iaddr.to_string(), 0, T, t) {
            Err(e) => assert!(unauthenticated(e), "Act with {t:?}"),
            Ok(_) => panic!("an Act stream opened with {t:?}"),
        }
    }
    let server = std::thread::spawn(move || {
        echo(&mut ep, 1);
        ep
    });
    let mut c = GrpcActionClient::connect(&iaddr.to_string(), 0, T, Some(&token)).unwrap();
    let (obs, mut a) = (obs_rows(1, 3.0), vec![0.0; ACT_DIM]);
    c.act(&obs, 1, &mut a).unwrap();
    assert_eq!(a, expected_actions(&obs, 1));
    let _ep = server.join().unwrap(); // kept serving for the health check below

    // Push: refused without the token, nothing reaches the learner; delivered with it.
    let mut sink = GrpcTransitionSink::connect(&laddr.to_string(), T, None).unwrap();
    let err = sink.push(&transition_batch(1, 1, 4)).err().or_else(|| sink.finish().err());
    assert!(err.is_some_and(unauthenticated), "Push without the token");
    assert!(src.recv_timeout(Duration::from_millis(100)).unwrap().is_none());
    let mut sink = GrpcTransitionSink::connect(&laddr.to_string(), T, Some(&token)).unwrap();
    sink.push(&transition_batch(1, 1, 4)).unwrap();
    assert_eq!(src.recv_timeout(T).unwrap().expect("the batch arrives").seq, 1);

    // Weights: a wrong token gets nothing, the run's token the published version.
    publisher.publish(1, &[0.5; 1000]).unwrap();
    let mut bad = GrpcWeightsSource::connect(
        &laddr.to_string(),
        limits(),
        counters.clone(),
        stop.clone(),
        Some(&wrong),
    )
    .unwrap();
    assert!(bad.recv_timeout(Duration::from_millis(300)).unwrap().is_none());
    let mut good = GrpcWeightsSource::connect(
        &laddr.to_string(),
        limits(),
        counters.clone(),
        stop.clone(),
        Some(&token),
    )
    .unwrap();
    assert_eq!(good.recv_timeout(T).unwrap().expect("weights with the token").version, 1);

    // The health service stays open (kubelet's grpc probes send no token).
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    rt.block_on(async {
        use roam_proto::tonic_health::pb::{HealthCheckRequest, health_client::HealthClient};
        for addr in [iaddr, laddr] {
            let ch = roam_proto::tonic::transport::Endpoint::from_shared(format!("http://{addr}"))
                .unwrap()
                .connect()
                .await
                .unwrap();
            let r = HealthClient::new(ch).check(HealthCheckRequest { service: String::new() }).await;
            assert!(r.is_ok(), "health at {addr} without a token: {r:?}");
        }
    });
    // Two Act streams, one Push, at least one Weights attempt.
    assert!(counters.get(RejectReason::Unauthenticated) >= 4, "{:?}", counters.snapshot());
    stop.cancel();
}

/// Pipelined Act requests (`PipelinedActions`): several in flight on one stream, each
/// answer taken by its seq (here received newest first), every one right.
#[test]
fn pipelined_requests_are_answered_by_seq() {
    let counters = Arc::new(RejectCounters::default());
    let stop = CancellationToken::new();
    let (mut ep, addr) =
        grpc::serve_inference("127.0.0.1:0", limits(), counters.clone(), stop.clone(), None).unwrap();
    let server = std::thread::spawn(move || {
        echo(&mut ep, 3 * 4);
        ep
    });
    let mut c = GrpcActionClient::connect(&addr.to_string(), 0, T, None).unwrap();
    let p = c.pipelined().expect("gRPC pipelines");
    for round in 0..4 {
        let sent: Vec<(u64, Vec<f32>)> = (0..3)
            .map(|g| {
                let obs = obs_rows(2, (round * 10 + g) as f32);
                (p.submit(&obs, 2).unwrap(), obs)
            })
            .collect();
        assert_eq!(p.in_flight(), 3);
        for (seq, obs) in sent.iter().rev() {
            let mut a = vec![0.0; 2 * ACT_DIM];
            let r = p.receive(*seq, &mut a).unwrap();
            assert_eq!(r.seq, *seq);
            assert_eq!(a, expected_actions(obs, 2));
        }
        assert_eq!(p.in_flight(), 0);
    }
    assert!(matches!(p.receive(99, &mut [0.0; 2]), Err(TransportError::Local(_))));
    let ep = server.join().unwrap();
    drop(ep);
    stop.cancel();
    assert_eq!(counters.total(), 0);
}

/// A pipelined request leaves the actor's process when it is submitted, not at the
/// actor's next wait: while the actor's thread is busy elsewhere (stepping its other
/// env groups; here it polls the server's endpoint), the server already holds the
/// request. A client whose I/O ran only inside its own calls kept each request until
/// the next `receive`, so the groups' round trips did not overlap the stepping.
#[test]
fn a_submitted_request_reaches_the_server_while_the_actor_is_busy() {
    let counters = Arc::new(RejectCounters::default());
    let (mut ep, addr) =
        grpc::serve_inference("127.0.0.1:0", limits(), counters, CancellationToken::new(), None).unwrap();
    let mut c = GrpcActionClient::connect_pipelined(&addr.to_string(), 0, T, &Default::default()).unwrap();
    let p = c.pipelined().expect("gRPC pipelines");
    let obs = obs_rows(2, 1.0);
    let seq = p.submit(&obs, 2).unwrap();
    let mut buf = Vec::new();
    let mut ticket = None;
    let arrived = roam_tests::wait_until(T, || {
        ticket = ep.try_next(&mut buf).unwrap();
        ticket.is_some()
    });
    assert!(arrived, "the submitted request never reached the server while the actor was busy");
    let t = ticket.unwrap();
    ep.respond(t, &expected_actions(&obs, 2), 3).unwrap();
    let mut a = vec![0.0; 2 * ACT_DIM];
    let r = p.receive(seq, &mut a).unwrap();
    assert_eq!((r.seq, r.policy_version), (seq, 3));
    assert_eq!(a, expected_actions(&obs, 2));
}
