//! A learner that fails mid-run says so to its actors: the learner's `checkpoints/`
//! is read-only (a read-only bind mount, as root), so its first checkpoint fails
//! with EROFS and `roam_learner::run` returns that error naming the path. An actor
//! pushing over gRPC must then see its Push stream end as a failure
//! (`TransportError::Unavailable`, so that it exits non-zero and `up` restarts it),
//! never as the run's end (`Finished`, exit 0: the hang of issue 10); over the
//! in-process transport the same. A learner that reaches its budget still ends the
//! streams as `Finished`.

use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use roam_learner::{LearnerConfig, LearnerParams, LearnerTransport};
use roam_proto::pb;
use roam_proto::transport::grpc::{GrpcTransitionSink, serve_learner};
use roam_proto::transport::{CancellationToken, InprocHub, TransitionSink, TransportError};
use roam_proto::validate::{Limits, RejectCounters};
use roam_rl::agent::Agent;
use roam_rl::rate_limiter::RateLimiterConfig;
use roam_rl::td3::{Td3, Td3Config};
use roam_run::RunDir;
use roam_telemetry::{LearnerMetrics, Registry};
use roam_tests::{ReadOnly, scratch};

const OD: usize = 6;
const AD: usize = 2;
const LIMIT: Duration = Duration::from_secs(60);

fn agent() -> Box<dyn Agent> {
    let cfg = Td3Config { batch_size: 16, hidden: vec![16, 16], ..Td3Config::default() };
    Box::new(Td3::new(OD, AD, cfg, 5))
}

fn params(dir: &Path, steps: u64) -> LearnerParams {
    LearnerParams {
        learner: LearnerConfig {
            publish_every: 10,
            checkpoint_every: 20,
            log_every: 10,
            ..Default::default()
        },
        steps,
        replay_capacity: 10_000,
        rate: RateLimiterConfig { min_size: 64, samples_per_insert: 0.5, error_buffer: 100.0 },
        seed: 1,
        run_dir: RunDir::create_or_open(dir).unwrap(),
        resume_from: None,
        observation: Default::default(),
        env: roam_run::EnvSettings { kind: Some("nav".into()), scene: Some(1), ..Default::default() },
        q_bound: f32::INFINITY,
        health: None,
    }
}

fn batch(n: usize, seq: u64) -> pb::TransitionBatch {
    let x = |i: usize| ((seq as usize * 31 + i * 7) % 97) as f32 / 97.0;
    pb::TransitionBatch {
        actor_id: 0,
        seq,
        obs_dim: OD as u32,
        act_dim: AD as u32,
        count: n as u32,
        policy_version: 1,
        obs: (0..n * OD).map(x).collect(),
        actions: (0..n * AD).map(|i| 2.0 * x(i + 3) - 1.0).collect(),
        rewards: (0..n).map(|i| x(i + 5) - 0.5).collect(),
        next_obs: (0..n * OD).map(|i| x(i + 1)).collect(),
        terminated: vec![false; n],
        truncated: vec![false; n],
        episodes: vec![],
    }
}

fn limits() -> Limits {
    Limits { max_actors: 2, ..Limits::new(OD, AD) }
}

/// Pushes batches until the sink fails (bounded by [`LIMIT`]); the error.
fn push_until_it_fails(sink: &mut dyn TransitionSink) -> TransportError {
    let start = Instant::now();
    let mut seq = 0;
    loop {
        seq += 1;
        match sink.push(&batch(16, seq)) {
            Ok(()) => {}
            Err(TransportError::Timeout { .. }) => {}
            Err(e) => return e,
        }
        assert!(start.elapsed() < LIMIT, "the learner's streams are still open after {LIMIT:?}");
    }
}

/// Runs the learner of `params` on its own thread over `transport`; its result as text.
fn spawn_learner(
    params: LearnerParams,
    transport: LearnerTransport,
) -> std::thread::JoinHandle<Result<roam_learner::LearnerReport, String>> {
    std::thread::spawn(move || {
        let metrics = LearnerMetrics::register(&mut Registry::default());
        roam_learner::run(&params, agent(), transport, metrics, CancellationToken::new())
            .map_err(|e| e.to_string())
    })
}

fn grpc_learner(
    dir: &Path,
    steps: u64,
) -> (std::thread::JoinHandle<Result<roam_learner::LearnerReport, String>>, String) {
    let counters = Arc::new(RejectCounters::default());
    let (source, publisher, addr) =
        serve_learner("127.0.0.1:0", limits(), counters.clone(), 4, CancellationToken::new(), None).unwrap();
    let transport =
        LearnerTransport { source: Box::new(source), publisher: Box::new(publisher), rejected: counters };
    (spawn_learner(params(dir, steps), transport), addr.to_string())
}

#[test]
fn a_learner_that_fails_ends_its_grpc_streams_as_unavailable() {
    let dir = scratch("learner-fails-grpc");
    let run_dir = RunDir::create_or_open(&dir).unwrap();
    let _ro = ReadOnly::bind(&run_dir.checkpoints_dir());
    let (learner, addr) = grpc_learner(&dir, 1_000_000);
    let mut sink = GrpcTransitionSink::connect(&addr, Duration::from_secs(5), None).unwrap();
    let err = push_until_it_fails(&mut sink);
    let result = learner.join().unwrap();
    let why = result.expect_err("the learner fails: its checkpoints/ is read-only");
    assert!(why.contains("checkpoints"), "the learner's error names the path: {why}");
    assert!(
        matches!(err, TransportError::Unavailable { .. }),
        "a failed learner ends the Push stream as a failure, not as the run's end: {err}"
    );
}

#[test]
fn a_learner_at_its_budget_ends_its_grpc_streams_as_finished() {
    let dir = scratch("learner-done-grpc");
    let (learner, addr) = grpc_learner(&dir, 400);
    let mut sink = GrpcTransitionSink::connect(&addr, Duration::from_secs(5), None).unwrap();
    let err = push_until_it_fails(&mut sink);
    let report = learner.join().unwrap().expect("the learner reaches its budget");
    assert!(report.finished, "{report:?}");
    assert!(matches!(err, TransportError::Finished { .. }), "the run's end is Finished: {err}");
}

#[test]
fn a_learner_that_fails_ends_its_inproc_streams_as_unavailable() {
    let dir = scratch("learner-fails-inproc");
    let run_dir = RunDir::create_or_open(&dir).unwrap();
    let _ro = ReadOnly::bind(&run_dir.checkpoints_dir());
    let counters = Arc::new(RejectCounters::default());
    let mut hub = InprocHub::new(limits(), counters.clone(), 4);
    let transport = LearnerTransport {
        source: Box::new(hub.transition_source.take().unwrap()),
        publisher: Box::new(hub.weights_publisher.take().unwrap()),
        rejected: counters,
    };
    let mut sink = hub.transitions.sink();
    let learner = spawn_learner(params(&dir, 1_000_000), transport);
    let err = push_until_it_fails(&mut sink);
    assert!(learner.join().unwrap().is_err(), "the learner fails: its checkpoints/ is read-only");
    assert!(matches!(err, TransportError::Unavailable { .. }), "in-process too: {err}");
}
