//! `latest` only ever points at a finite checkpoint, and pruning never removes the
//! last good one: a learner whose networks went NaN cannot write a checkpoint, so
//! the good ones it kept stay, and `latest` still names one of them.

use roam_rl::agent::Agent;
use roam_rl::replay::Batch;
use roam_rl::td3::{Td3, Td3Config};
use roam_run::{CheckpointMeta, RunDir};
use roam_tests::scratch;

fn td3() -> Td3 {
    Td3::new(4, 2, Td3Config { batch_size: 8, hidden: vec![8, 8], ..Td3Config::default() }, 1)
}

/// An agent after updates on rewards near `f32::MAX`: its networks are no longer finite.
fn diverged() -> Td3 {
    let mut agent = td3();
    let mut b = Batch::new(8, 4, 2);
    b.reward.iter_mut().for_each(|r| *r = f32::MAX);
    b.obs.iter_mut().for_each(|o| *o = 1.0);
    for _ in 0..4 {
        agent.update(&b);
    }
    let (tensors, _) = agent.state();
    assert!(tensors.iter().any(|t| t.data.iter().any(|x| !x.is_finite())), "the updates diverged");
    agent
}

#[test]
fn non_finite_checkpoints_are_refused_and_pruning_keeps_the_last_good_one() {
    let base = scratch("finite-ckpt");
    let run = RunDir::create(&base, Some("r")).unwrap();
    let good = td3();
    let meta = CheckpointMeta::for_agent(&good);
    run.write_checkpoint(1, &good, &meta).unwrap();
    let bad = diverged();
    for v in [2, 3, 4] {
        let e = run.write_checkpoint(v, &bad, &meta);
        assert!(e.as_ref().is_err_and(|e| e.to_string().contains("not finite")), "version {v}: {e:?}");
        assert!(!run.checkpoint_path(v).exists());
    }
    run.prune_checkpoints(1).unwrap();
    assert_eq!(run.latest_checkpoint().unwrap(), Some((1, run.checkpoint_path(1))));
    let mut back = td3();
    run.load_checkpoint(&run.checkpoint_path(1), &mut back).unwrap();
    assert!(back.policy().params().iter().all(|x| x.is_finite()));
}

/// A run directory from before the rule: `latest` names a NaN checkpoint. A resume
/// skips it in favour of the newest finite one.
#[test]
fn a_resume_skips_non_finite_checkpoints() {
    let base = scratch("finite-resume");
    let run = RunDir::create(&base, Some("r")).unwrap();
    let good = td3();
    run.write_checkpoint(1, &good, &CheckpointMeta::for_agent(&good)).unwrap();
    run.write_checkpoint(2, &good, &CheckpointMeta::for_agent(&good)).unwrap();
    let (mut tensors, meta) = good.state();
    let nan = vec![f32::NAN; tensors[0].data.len()];
    tensors[0].data = &nan;
    let bytes = roam_rl::checkpoint::to_safetensors(&tensors, &meta).unwrap();
    roam_run::atomic_write(&run.checkpoint_path(3), &bytes).unwrap();
    run.set_latest(3).unwrap();
    assert_eq!(run.resume_checkpoint().unwrap(), Some((2, run.checkpoint_path(2))));
    std::fs::write(run.checkpoint_path(2), b"torn").unwrap();
    assert_eq!(run.resume_checkpoint().unwrap(), Some((1, run.checkpoint_path(1))));
}
