//! What a gRPC server accepts from one client: a message far larger than any
//! legitimate one of the configured dimensions is refused before the server reads
//! it (INVALID_ARGUMENT `too_large`, counted), and one connection cannot hold more
//! than a few streams open, while a normal client on its own connection is served.

mod common;

use std::sync::Arc;
use std::time::Duration;

use common::*;
use roam_proto::pb;
use roam_proto::tonic;
use roam_proto::transport::CancellationToken;
use roam_proto::transport::grpc;
use roam_proto::validate::{RejectCounters, RejectReason};

/// Streams one connection may hold open on a roam server (`MAX_STREAMS_PER_CONNECTION`).
const STREAMS: usize = 8;

/// One transition row whose observation column holds 4 M floats (16 MiB): over the
/// cap a batch of the test's 4-float observations can need, far below the old
/// fixed 256 MiB.
fn oversized_batch() -> pb::TransitionBatch {
    pb::TransitionBatch {
        actor_id: 0,
        seq: 1,
        obs_dim: OBS_DIM as u32,
        act_dim: ACT_DIM as u32,
        count: 1,
        policy_version: 0,
        obs: vec![0.5; 4 << 20],
        actions: vec![0.0; ACT_DIM],
        rewards: vec![0.0],
        next_obs: vec![0.5; OBS_DIM],
        terminated: vec![false],
        truncated: vec![false],
        episodes: vec![],
        incarnation: 0,
        steps: Vec::new(),
    }
}

#[test]
fn an_oversize_push_is_refused_as_too_large_and_counted() {
    let counters = Arc::new(RejectCounters::default());
    let stop = CancellationToken::new();
    let (_src, _pub, addr) =
        grpc::serve_learner("127.0.0.1:0", limits(), counters.clone(), 4, stop.clone(), None).unwrap();
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let status = rt.block_on(async {
        let mut client = pb::learner_client::LearnerClient::connect(format!("http://{addr}"))
            .await
            .unwrap()
            .max_encoding_message_size(64 << 20);
        client.push(tokio_stream::iter([oversized_batch()])).await.expect_err("an oversize push is refused")
    });
    assert_eq!(status.code(), tonic::Code::InvalidArgument, "{status:?}");
    assert!(status.message().starts_with("too_large:"), "refused for its size: {status:?}");
    assert_eq!(counters.get(RejectReason::TooLarge), 1, "and counted");
    stop.cancel();
}

#[test]
fn one_connection_cannot_open_more_than_a_few_streams_and_others_are_served() {
    let counters = Arc::new(RejectCounters::default());
    let stop = CancellationToken::new();
    let (_src, _pub, addr) =
        grpc::serve_learner("127.0.0.1:0", limits(), counters, 4, stop.clone(), None).unwrap();
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().unwrap();
    rt.block_on(async {
        let url = format!("http://{addr}");
        let greedy = tonic::transport::Endpoint::from_shared(url.clone()).unwrap().connect().await.unwrap();
        let mut client = pb::learner_client::LearnerClient::new(greedy);
        // Weights streams stay open (the learner publishes nothing here): each holds a slot.
        let mut open = Vec::new();
        for i in 0..STREAMS {
            let stream =
                tokio::time::timeout(Duration::from_secs(10), client.weights(pb::WeightsRequest::default()))
                    .await
                    .unwrap_or_else(|_| panic!("stream {i} of {STREAMS} opens"))
                    .unwrap();
            open.push(stream);
        }
        // One more on the same connection is held back by the server's stream limit.
        let extra =
            tokio::time::timeout(Duration::from_secs(3), client.weights(pb::WeightsRequest::default())).await;
        assert!(extra.is_err(), "stream {} on one connection is refused", STREAMS + 1);
        // A normal client on a connection of its own is served.
        let mut other = pb::learner_client::LearnerClient::connect(url).await.unwrap();
        let served =
            tokio::time::timeout(Duration::from_secs(10), other.weights(pb::WeightsRequest::default())).await;
        assert!(matches!(served, Ok(Ok(_))), "another client gets its stream");
    });
    stop.cancel();
}
