//! Bounded inputs, finite learning (issue 10, case 1): a client pushes out-of-range
//! and huge-but-finite batches (observations and rewards near `f32::MAX`) to a real
//! learner. With the run's value bounds at the gate they are rejected and counted
//! as `out_of_range`, the valid batches still arrive, training goes on and every
//! checkpoint is finite. Without bounds (finiteness only) the poison reaches the
//! replay, and the divergence guard keeps the published weights and checkpoints
//! finite and counts the restored updates.

mod common;

use std::path::Path;

use roam_learner::{LearnerParams, LearnerReport};
use roam_proto::pb;
use roam_proto::transport::{CancellationToken, TransitionSink, WeightsSource};
use roam_proto::validate::{Limits, ValueBounds};
use roam_rl::checkpoint::Checkpoint;
use roam_rl::td3::{Td3, Td3Config};
use roam_run::RunDir;
use roam_tests::scratch;

const OD: usize = 4;
const AD: usize = 2;

/// A small learner whose Q is bounded as for rewards in [-1, 1] (see [`bounds`]).
fn params(dir: &Path, steps: u64) -> LearnerParams {
    let mut p = common::params(dir, steps);
    p.env = Default::default();
    p.q_bound = roam_rl::divergence::q_bound(1.0, 0.99);
    p
}

/// `n` valid transitions: every value inside [`bounds`].
fn batch(n: usize, seq: u64) -> pb::TransitionBatch {
    common::batch(OD, AD, n, seq)
}

/// Huge but finite values in every float column (one column per variant).
fn poisoned(n: usize, seq: u64, variant: u64) -> pb::TransitionBatch {
    let mut b = batch(n, seq);
    match variant % 4 {
        0 => b.rewards.iter_mut().for_each(|r| *r = f32::MAX),
        1 => b.obs.iter_mut().for_each(|o| *o = -3.0e38),
        2 => b.next_obs.iter_mut().for_each(|o| *o = 1.0e38),
        _ => b.rewards.iter_mut().for_each(|r| *r = -1.0e30),
    }
    b
}

/// The run's bounds for the test's env: observations in [0, 1], actions in
/// [-1, 1], rewards in [-1, 1].
fn bounds() -> ValueBounds {
    ValueBounds {
        obs_low: vec![0.0; OD],
        obs_high: vec![1.0; OD],
        act_low: vec![-1.0; AD],
        act_high: vec![1.0; AD],
        reward_low: -1.0,
        reward_high: 1.0,
    }
}

fn agent() -> Box<dyn roam_rl::agent::Agent> {
    Box::new(Td3::new(OD, AD, Td3Config { batch_size: 32, hidden: vec![32, 32], ..Td3Config::default() }, 5))
}

/// Every tensor of every checkpoint in `dir` (and the one `latest` names) is finite.
fn assert_checkpoints_finite(dir: &Path) {
    let run = RunDir::create_or_open(dir).unwrap();
    let (_, latest) = run.latest_checkpoint().unwrap().expect("a checkpoint was written");
    let files: Vec<_> = std::fs::read_dir(run.checkpoints_dir())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "safetensors") && !p.ends_with("replay.safetensors"))
        .collect();
    assert!(files.contains(&latest), "{files:?} {latest:?}");
    for f in files {
        let ck = Checkpoint::load(&f).unwrap();
        for (name, (_, data)) in &ck.tensors {
            assert!(data.iter().all(|x| x.is_finite()), "{}: tensor {name} is not finite", f.display());
        }
    }
}

/// Pushes `good` valid batches of 50 with a poisoned one after every valid one
/// (the first `clean` valid ones unpoisoned), then runs the learner to `steps`.
fn feed_and_run(
    dir: &Path,
    limits: Limits,
    (clean, good): (u64, u64),
    steps: u64,
) -> (LearnerReport, common::HandFed, Vec<(u64, Vec<f32>)>) {
    let (mut fed, lt) = common::hand_fed_with(limits);
    let p = params(dir, steps);
    let metrics = fed.metrics.clone();
    let learner =
        std::thread::spawn(move || roam_learner::run(&p, agent(), lt, metrics, CancellationToken::new()));
    // Pushes until all are sent or the learner stopped taking them (it stops by
    // itself at `steps`; then a push fails).
    let mut seq = 0;
    'feed: for i in 0..good {
        let poison = (i >= clean).then(|| poisoned(50, seq + 1, i));
        for b in std::iter::once(batch(50, seq)).chain(poison) {
            seq += 1;
            if fed.sink.push(&b).is_err() {
                break 'feed;
            }
        }
    }
    let r = learner.join().unwrap().unwrap();
    // The newest published version, through the inference side's gate (which
    // refuses and counts non-finite weights).
    let source = fed.hub.weights_source.as_mut().unwrap();
    let newest = source.recv_timeout(std::time::Duration::ZERO);
    let published = match newest {
        Ok(Some(u)) => vec![(u.version, u.flat)],
        other => panic!("no finite weights were published: {other:?}"),
    };
    (r, fed, published)
}

#[test]
fn out_of_range_batches_are_rejected_and_training_goes_on() {
    let dir = scratch("learner-out-of-range");
    let limits = Limits { max_actors: 2, bounds: Some(bounds()), ..Limits::new(OD, AD) };
    // 40 valid batches of 50 (2000 transitions), 36 poisoned ones between them.
    let (r, fed, published) = feed_and_run(&dir, limits, (4, 40), 2000);
    assert!(r.finished && r.env_steps == 2000 && r.replay_size == 2000, "{r:?}");
    assert!(r.updates >= 500, "training went on: {r:?}");
    let rejected: u64 =
        fed.counters.snapshot().iter().filter(|(l, _)| *l == "out_of_range").map(|p| p.1).sum();
    assert_eq!(rejected, 36, "{:?}", fed.counters.snapshot());
    assert_eq!(fed.counters.total(), 36, "{:?}", fed.counters.snapshot());
    assert_eq!(fed.metrics.rejected.get("out_of_range"), 36);
    let text = roam_telemetry::metrics::encode_registry(&fed.registry);
    assert!(text.contains("roam_rejected_messages_total{reason=\"out_of_range\"} 36"), "{text}");
    assert!(!published.is_empty());
    for (v, w) in &published {
        assert!(w.iter().all(|x| x.is_finite()), "published version {v} is not finite");
    }
    assert_checkpoints_finite(&dir);
}

#[test]
fn without_bounds_the_guard_keeps_weights_and_checkpoints_finite() {
    let dir = scratch("learner-diverge");
    let limits = Limits { max_actors: 2, ..Limits::new(OD, AD) };
    // 10 clean batches (500 transitions: 200 updates of a finite start), then 25
    // valid and 25 poisoned ones: 3000 transitions.
    let (r, fed, published) = feed_and_run(&dir, limits, (10, 35), 3000);
    assert!(r.finished && r.env_steps == 3000, "{r:?}");
    assert_eq!(fed.counters.total(), 0, "no bounds: everything finite is taken");
    for (v, w) in &published {
        assert!(w.iter().all(|x| x.is_finite()), "published version {v} is not finite");
    }
    let text = roam_telemetry::metrics::encode_registry(&fed.registry);
    let diverged = text
        .lines()
        .find_map(|l| l.strip_prefix("roam_learner_diverged_updates_total "))
        .and_then(|v| v.trim().parse::<f64>().ok());
    assert!(diverged.is_some_and(|d| d > 0.0), "the restored updates are counted: {text}");
    assert_checkpoints_finite(&dir);
}
