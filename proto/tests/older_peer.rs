//! An actor's transition sink against a gRPC server that does not serve
//! `Learner.PushAcked` (a roam of another release on the learner's host, here a server
//! with only the health service): the push fails with an error that says the peer
//! lacks the call and what to do, instead of hanging or retrying forever.

mod common;

use std::time::Duration;

use common::transition_batch;
use roam_proto::tonic::transport::Server;
use roam_proto::transport::grpc::GrpcTransitionSink;
use roam_proto::transport::{TransitionSink, TransportError};

#[test]
fn pushing_to_a_server_without_push_acked_names_the_missing_call() {
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().unwrap();
    let listener = rt.block_on(tokio::net::TcpListener::bind("127.0.0.1:0")).unwrap();
    let addr = listener.local_addr().unwrap();
    rt.spawn(async move {
        let (_reporter, health) = roam_proto::tonic_health::server::health_reporter();
        let incoming = tokio_stream::wrappers::TcpListenerStream::new(listener);
        Server::builder().add_service(health).serve_with_incoming(incoming).await
    });

    let mut sink = GrpcTransitionSink::connect(&addr.to_string(), Duration::from_secs(10), None).unwrap();
    let batch = transition_batch(0, 1, 4);
    // The answer may come with this push or the next one, or with the stream's end.
    let err = (0..3)
        .find_map(|_| sink.push(&batch).err())
        .or_else(|| sink.finish().err())
        .expect("pushing to a server without PushAcked fails");
    let text = err.to_string();
    assert!(matches!(err, TransportError::Protocol { .. }), "{err:?}");
    assert!(text.contains("Unimplemented") && text.contains("same roam release"), "{text}");
}
