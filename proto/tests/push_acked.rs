//! Acknowledged transitions over gRPC (`Learner.PushAcked`) when the link breaks in
//! the middle of a stream: every batch pushed reaches the learner exactly once.
//!
//! A fault proxy (`roam_tests::fault_proxy`) between the actor's sink and the
//! learner holds the learner's answers (its acknowledgements) while it forwards the
//! batches, so the learner takes batches the actor never hears about; then it resets
//! the connection. The sink reopens the stream and sends every unacknowledged batch
//! again: the learner drops the ones it had (counted as duplicates) and takes the
//! rest. Nothing is lost, nothing is taken twice.

mod common;

use std::sync::Arc;
use std::time::Duration;

use common::{limits, transition_batch};
use roam_proto::transport::grpc::{self, GrpcTransitionSink};
use roam_proto::transport::{CancellationToken, TransitionSink, TransitionSource};
use roam_proto::validate::RejectCounters;
use roam_tests::fault_proxy::{FaultProxy, Faults};
use roam_tests::wait_until;

const T: Duration = Duration::from_secs(20);
const COUNT: usize = 4;

/// A learner's gRPC server, a fault proxy in front of it, and an actor's sink
/// connected through the proxy.
struct Rig {
    _rt: tokio::runtime::Runtime,
    counters: Arc<RejectCounters>,
    stop: CancellationToken,
    src: grpc::GrpcTransitionSource,
    _weights: grpc::GrpcWeightsPublisher,
    /// The learner's own address (a restarted actor may connect directly).
    addr: std::net::SocketAddr,
    proxy: FaultProxy,
    sink: GrpcTransitionSink,
}

impl Rig {
    fn start() -> Rig {
        let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().unwrap();
        let counters = Arc::new(RejectCounters::default());
        let stop = CancellationToken::new();
        let (src, weights, addr) =
            grpc::serve_learner("127.0.0.1:0", limits(), counters.clone(), 64, stop.clone(), None).unwrap();
        let proxy =
            FaultProxy::start(rt.handle(), "127.0.0.1:0".parse().unwrap(), addr, Faults::none()).unwrap();
        let sink = GrpcTransitionSink::connect(&proxy.addr().to_string(), T, None).unwrap();
        Rig { _rt: rt, counters, stop, src, _weights: weights, addr, proxy, sink }
    }
}

/// Takes every batch that arrives within `quiet` of the previous one: their seqs.
fn take_all(src: &mut dyn TransitionSource, quiet: Duration) -> Vec<u64> {
    std::iter::from_fn(|| src.recv_timeout(quiet).unwrap().map(|b| b.seq)).collect()
}

/// Takes batches until `n` have arrived (or `T` passed): their seqs.
fn take(src: &mut dyn TransitionSource, n: usize) -> Vec<u64> {
    let mut got = Vec::new();
    let deadline = std::time::Instant::now() + T;
    while got.len() < n && std::time::Instant::now() < deadline {
        got.extend(src.recv_timeout(Duration::from_millis(200)).unwrap().map(|b| b.seq));
    }
    got
}

#[test]
fn a_stream_broken_with_its_acknowledgements_in_flight_loses_nothing_and_takes_nothing_twice() {
    let Rig { _rt, counters, stop, mut src, _weights, addr, proxy, mut sink } = Rig::start();

    // 0..5 go through and are acknowledged.
    for seq in 0..5 {
        sink.push(&transition_batch(1, seq, COUNT)).unwrap();
    }
    assert_eq!(take(&mut src, 5), vec![0, 1, 2, 3, 4]);
    assert!(wait_until(T, || sink.unacknowledged() == 0), "the learner acknowledges 0..5");

    // 5..15 reach the learner, their acknowledgements do not reach the actor.
    proxy.set_hold_answers(true);
    for seq in 5..15 {
        sink.push(&transition_batch(1, seq, COUNT)).unwrap();
    }
    assert_eq!(take(&mut src, 10), (5..15).collect::<Vec<_>>());
    assert_eq!(sink.unacknowledged(), 10 * COUNT as u64, "the actor still holds 5..15");

    // The link breaks with them in flight; the next pushes go on a new stream.
    proxy.reset();
    proxy.set_hold_answers(false);
    for seq in 15..20 {
        sink.push(&transition_batch(1, seq, COUNT)).unwrap();
    }
    let summary = sink.finish().unwrap();
    let after = take_all(&mut src, Duration::from_millis(500));
    assert_eq!(after, (15..20).collect::<Vec<_>>(), "only the new batches reach the learner");
    assert_eq!(counters.duplicates(), 10, "5..15 were sent again and dropped as taken");
    assert_eq!(sink.unacknowledged(), 0, "the learner acknowledged everything");
    assert_eq!(summary.batches, 5, "the reopened stream took 15..20: {summary:?}");
    assert_eq!(counters.total(), 0, "a resend is no rejection");

    // A restarted actor (a new sink: a new incarnation) starts its seqs again at 0.
    let mut again = GrpcTransitionSink::connect(&addr.to_string(), T, None).unwrap();
    for seq in 0..3 {
        again.push(&transition_batch(1, seq, COUNT)).unwrap();
    }
    again.finish().unwrap();
    assert_eq!(take_all(&mut src, Duration::from_millis(500)), vec![0, 1, 2]);
    assert_eq!(counters.duplicates(), 10);
    stop.cancel();
}

#[test]
fn a_partitioned_stream_sends_what_it_held_again_once_healed() {
    let Rig { _rt, counters, stop, mut src, _weights, proxy, mut sink, .. } = Rig::start();
    sink.push(&transition_batch(2, 0, COUNT)).unwrap();
    assert_eq!(take(&mut src, 1), vec![0]);
    assert!(wait_until(T, || sink.unacknowledged() == 0), "the learner acknowledges 0");

    // Nothing passes either way: the batches wait in the proxy, which then resets.
    proxy.set_blackhole(true);
    for seq in 1..6 {
        sink.push(&transition_batch(2, seq, COUNT)).unwrap();
    }
    assert!(src.recv_timeout(Duration::from_millis(300)).unwrap().is_none(), "nothing gets through");
    proxy.reset();
    proxy.set_blackhole(false);
    sink.push(&transition_batch(2, 6, COUNT)).unwrap();
    sink.finish().unwrap();
    assert_eq!(take_all(&mut src, Duration::from_millis(500)), (1..7).collect::<Vec<_>>());
    assert_eq!(counters.duplicates(), 0, "none of them had arrived");
    stop.cancel();
}
