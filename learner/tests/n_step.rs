//! n-step transitions (`TransitionBatch.steps`, `replay.n_step`) reach a real
//! learner's replay with their step counts and survive its incremental replay save;
//! a batch with a count outside `1..=n` is rejected and counted, and never reaches
//! the replay.

mod common;

use roam_proto::transport::{CancellationToken, TransitionSink};
use roam_proto::validate::Limits;
use roam_rl::replay::Replay;
use roam_rl::td3::{Td3, Td3Config};
use roam_run::RunDir;
use roam_tests::scratch;

const OD: usize = 4;
const AD: usize = 2;

#[test]
fn step_counts_reach_the_replay_and_its_saves() {
    let dir = scratch("learner-n-step");
    let (fed, lt) = common::hand_fed_with(Limits { max_actors: 2, max_steps: 3, ..Limits::new(OD, AD) });
    let (mut sink, counters, metrics) = (fed.sink, fed.counters, fed.metrics);
    let counts = |seq: u64| (0..50).map(|i| 1 + ((i + seq as u32) % 3)).collect::<Vec<u32>>();
    let mut want = Vec::new();
    for seq in 0..3 {
        let mut b = common::batch(OD, AD, 50, seq);
        if seq == 1 {
            b.steps = vec![4; 50]; // longer than n = 3
        } else {
            b.steps = counts(seq);
            want.extend(b.steps.iter().map(|&m| m as f32));
        }
        sink.push(&b).unwrap();
    }
    let p = common::params(&dir, 100);
    let agent =
        Box::new(Td3::new(OD, AD, Td3Config { batch_size: 16, hidden: vec![16], ..Default::default() }, 1));
    let r = roam_learner::run(&p, agent, lt, metrics.clone(), CancellationToken::new()).unwrap();
    assert!(r.finished && r.env_steps == 100, "{r:?}");
    assert_eq!(metrics.rejected.get("out_of_range"), 1);
    assert_eq!(counters.total(), 1);
    // The replay as its last save rebuilds it: the two good batches' counts, in order.
    let run = RunDir::open(&dir).unwrap();
    let m = run.replay_manifest(r.version).unwrap().expect("the final checkpoint's replay");
    let mut replay = Replay::new(1000, OD, AD, 0).unwrap();
    assert_eq!(run.load_replay(&m, &mut replay).unwrap(), 100);
    let (tensors, _) = replay.state();
    let steps = tensors.iter().find(|t| t.name == "replay.steps").unwrap().data;
    assert_eq!(steps, want.as_slice());
}
