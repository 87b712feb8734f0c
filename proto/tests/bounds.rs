//! The value bounds at the arrival gate: an observation, action or reward outside
//! the run's bounds is rejected as `out_of_range` and counted; values inside pass;
//! the new reason's shm code is appended after the old ones.

use std::sync::Arc;

use roam_proto::pb;
use roam_proto::validate::{self, Gate, Limits, RejectCounters, RejectReason, ValueBounds};

fn limits() -> Limits {
    let bounds = ValueBounds {
        obs_low: vec![0.0, -1.0],
        obs_high: vec![1.0, 1.0],
        act_low: vec![-1.0],
        act_high: vec![1.0],
        reward_low: -100.0,
        reward_high: 100.0,
    };
    Limits { bounds: Some(bounds), ..Limits::new(2, 1) }
}

fn batch() -> pb::TransitionBatch {
    pb::TransitionBatch {
        actor_id: 0,
        seq: 1,
        obs_dim: 2,
        act_dim: 1,
        count: 2,
        policy_version: 0,
        obs: vec![0.5, -1.0, 1.0, 0.0],
        actions: vec![-1.0, 0.25],
        rewards: vec![-100.0, 3.0],
        next_obs: vec![0.0, 1.0, 0.2, 0.3],
        terminated: vec![false; 2],
        truncated: vec![false; 2],
        episodes: vec![],
        incarnation: 0,
        steps: Vec::new(),
    }
}

#[test]
fn values_outside_the_bounds_are_rejected_as_out_of_range() {
    let l = limits();
    validate::check_transition_batch(&batch(), &l).unwrap();
    type Corrupt = fn(&mut pb::TransitionBatch);
    let cases: [(&str, Corrupt); 5] = [
        ("obs[3]", |b| b.obs[3] = 1.5),
        ("next_obs[0]", |b| b.next_obs[0] = -3.0e38),
        ("actions[1]", |b| b.actions[1] = 1.01),
        ("rewards[0]", |b| b.rewards[0] = f32::MAX),
        ("rewards[1]", |b| b.rewards[1] = -100.5),
    ];
    for (field, poison) in cases {
        let mut b = batch();
        poison(&mut b);
        let e = validate::check_transition_batch(&b, &l).unwrap_err();
        assert_eq!(e.reason, RejectReason::OutOfRange, "{field}: {e}");
        assert!(e.detail.starts_with(field), "{field}: {e}");
    }
    // Without bounds only finiteness counts.
    let mut huge = batch();
    huge.rewards[0] = f32::MAX;
    validate::check_transition_batch(&huge, &Limits::new(2, 1)).unwrap();
}

#[test]
fn the_gate_counts_out_of_range_observations() {
    let counters = Arc::new(RejectCounters::default());
    let mut gate = Gate::new(limits(), counters.clone());
    gate.obs(0, 0, 1, (2, 1), &[0.5, 0.5]).unwrap();
    let e = gate.obs(0, 0, 2, (2, 1), &[0.5, 2.0]).unwrap_err();
    assert_eq!((e.reason, e.reason.as_str()), (RejectReason::OutOfRange, "out_of_range"));
    let mut b = batch();
    b.rewards[1] = 1e30;
    assert!(gate.transitions(None, &b).is_err());
    assert_eq!(counters.get(RejectReason::OutOfRange), 2);
    assert!(counters.snapshot().contains(&("out_of_range", 2)));
}

#[test]
fn shm_codes_of_the_old_reasons_stay_and_the_new_one_is_appended() {
    assert_eq!(RejectReason::Dimension.code(), 1);
    assert_eq!(RejectReason::Unauthenticated.code(), 7);
    assert_eq!(RejectReason::OutOfRange.code(), 8);
    assert_eq!(RejectReason::from_code(8), Some(RejectReason::OutOfRange));
}
