//! Protobuf round trip of every message and the validation rules with their reason labels.

mod common;

use common::*;
use prost::Message;
use roam_proto::pb;
use roam_proto::validate::{self, RejectCounters, RejectReason, SeqTracker};

#[test]
fn every_message_survives_encode_decode() {
    let obs = pb::ObsBatch { actor_id: 3, seq: 9, dim: 4, batch: 2, obs: obs_rows(2, 1.0) };
    assert_eq!(pb::ObsBatch::decode(obs.encode_to_vec().as_slice()).unwrap(), obs);
    let act =
        pb::ActionBatch { seq: 9, policy_version: 12, dim: 2, batch: 2, actions: vec![0.5, -0.5, 1.0, 2.0] };
    assert_eq!(pb::ActionBatch::decode(act.encode_to_vec().as_slice()).unwrap(), act);
    let tb = transition_batch(1, 4, 5);
    assert_eq!(pb::TransitionBatch::decode(tb.encode_to_vec().as_slice()).unwrap(), tb);
    let w = roam_proto::transport::weights_message(5, &[1.0, 2.0, 3.0]);
    assert_eq!(pb::Weights::decode(w.encode_to_vec().as_slice()).unwrap(), w);
    let s = pb::PushSummary { batches: 1, transitions: 2, episodes: 3, rejected: 4 };
    assert_eq!(pb::PushSummary::decode(s.encode_to_vec().as_slice()).unwrap(), s);
}

#[test]
fn shm_transition_layout_round_trips() {
    use roam_proto::shm::*;
    let tb = transition_batch(2, 8, 7);
    let mut payload = vec![0.0; transition_payload_len(7, OBS_DIM, ACT_DIM)];
    write_transition_payload(&tb, &mut payload);
    let mut h = TransitionHeader {
        seq: 8,
        policy_version: 3,
        actor_id: 2,
        obs_dim: OBS_DIM as u32,
        act_dim: ACT_DIM as u32,
        count: 7,
        n_episodes: 1,
        ..Default::default()
    };
    let e = &tb.episodes[0];
    h.episodes[0] = EpisodeRecord {
        episode_return: e.episode_return,
        policy_version: e.policy_version,
        actor_id: e.actor_id,
        env_index: e.env_index,
        length: e.length,
        outcome: e.outcome,
    };
    assert_eq!(read_transition(&h, &payload), tb);
    // n-step transitions carry their step counts through the same frame.
    let tb = pb::TransitionBatch { steps: vec![1, 2, 3, 3, 3, 2, 1], ..tb };
    write_transition_payload(&tb, &mut payload);
    assert_eq!(read_transition(&h, &payload), tb);
}

#[test]
fn step_counts_are_checked_against_the_runs_n_step() {
    let l = roam_proto::validate::Limits { max_steps: 3, ..limits() };
    let one_step = transition_batch(0, 1, 4);
    assert!(validate::check_transition_batch(&one_step, &l).is_ok(), "no counts: one step each");
    let ok = pb::TransitionBatch { steps: vec![3, 2, 1, 3], ..one_step.clone() };
    assert!(validate::check_transition_batch(&ok, &l).is_ok());
    for (steps, reason, says) in [
        (vec![3, 4, 1, 1], RejectReason::OutOfRange, "steps[1] = 4 is outside 1..=3"),
        (vec![0, 1, 1, 1], RejectReason::OutOfRange, "steps[0] = 0 is outside 1..=3"),
        (vec![1, 1], RejectReason::Dimension, "steps has 2"),
    ] {
        let bad = pb::TransitionBatch { steps, ..one_step.clone() };
        let r = validate::check_transition_batch(&bad, &l).unwrap_err();
        assert_eq!(r.reason, reason, "{r:?}");
        assert!(r.detail.contains(says), "{}", r.detail);
    }
    // A one-step run takes no longer transition.
    let two = pb::TransitionBatch { steps: vec![1, 2, 1, 1], ..one_step };
    assert!(validate::check_transition_batch(&two, &limits()).is_err());
}

#[test]
fn obs_validation_rejects_with_stable_reasons() {
    let l = limits();
    let c = RejectCounters::default();
    let good = pb::ObsBatch { actor_id: 0, seq: 1, dim: 4, batch: 2, obs: obs_rows(2, 0.0) };
    assert!(validate::check_obs_batch(&good, &l).is_ok());

    let wrong_dim = pb::ObsBatch { dim: 5, obs: vec![0.0; 10], ..good.clone() };
    let r = validate::check_obs_batch(&wrong_dim, &l).map_err(|r| c.reject(r)).unwrap_err();
    assert_eq!(r.reason, RejectReason::Dimension);
    assert_eq!(r.to_status().code(), tonic::Code::InvalidArgument);
    assert!(r.to_status().message().starts_with("dimension:"), "{}", r.to_status().message());

    let short = pb::ObsBatch { obs: vec![0.0; 7], ..good.clone() };
    assert_eq!(validate::check_obs_batch(&short, &l).unwrap_err().reason, RejectReason::Dimension);

    let mut nan = good.clone();
    nan.obs[5] = f32::NAN;
    let r = validate::check_obs_batch(&nan, &l).map_err(|r| c.reject(r)).unwrap_err();
    assert_eq!(r.reason, RejectReason::NonFinite);
    assert!(r.detail.contains("obs[5]"), "{}", r.detail);
    let mut inf = good.clone();
    inf.obs[0] = f32::INFINITY;
    assert_eq!(
        validate::check_obs_batch(&inf, &l).map_err(|r| c.reject(r)).unwrap_err().reason,
        RejectReason::NonFinite
    );

    let big = pb::ObsBatch { batch: 257, obs: vec![0.0; 257 * 4], ..good.clone() };
    assert_eq!(
        validate::check_obs_batch(&big, &l).map_err(|r| c.reject(r)).unwrap_err().reason,
        RejectReason::TooLarge
    );
    let empty = pb::ObsBatch { batch: 0, obs: vec![], ..good.clone() };
    assert_eq!(validate::check_obs_batch(&empty, &l).unwrap_err().reason, RejectReason::TooLarge);

    let stranger = pb::ObsBatch { actor_id: 64, ..good.clone() };
    assert_eq!(
        validate::check_obs_batch(&stranger, &l).map_err(|r| c.reject(r)).unwrap_err().reason,
        RejectReason::UnknownActor
    );

    assert_eq!(c.get(RejectReason::Dimension), 1);
    assert_eq!(c.get(RejectReason::NonFinite), 2);
    assert_eq!(c.get(RejectReason::TooLarge), 1);
    assert_eq!(c.get(RejectReason::UnknownActor), 1);
    assert_eq!(c.total(), 5);
    let snap = c.snapshot();
    assert_eq!(snap[1], ("non_finite", 2));
}

#[test]
fn transition_validation_checks_every_column() {
    let l = limits();
    let good = transition_batch(1, 1, 6);
    assert!(validate::check_transition_batch(&good, &l).is_ok());
    let mut b = good.clone();
    b.rewards.pop();
    assert_eq!(validate::check_transition_batch(&b, &l).unwrap_err().reason, RejectReason::Dimension);
    let mut b = good.clone();
    b.terminated.push(true);
    assert_eq!(validate::check_transition_batch(&b, &l).unwrap_err().reason, RejectReason::Dimension);
    let mut b = good.clone();
    b.next_obs[3] = f32::NAN;
    assert_eq!(validate::check_transition_batch(&b, &l).unwrap_err().reason, RejectReason::NonFinite);
    let mut b = good.clone();
    b.episodes[0].episode_return = f64::NEG_INFINITY;
    assert_eq!(validate::check_transition_batch(&b, &l).unwrap_err().reason, RejectReason::NonFinite);
    let mut b = good.clone();
    b.act_dim = 3;
    assert_eq!(validate::check_transition_batch(&b, &l).unwrap_err().reason, RejectReason::Dimension);
    let big = transition_batch(1, 1, l.max_transitions + 1);
    assert_eq!(validate::check_transition_batch(&big, &l).unwrap_err().reason, RejectReason::TooLarge);
}

#[test]
fn weights_validation_checks_version_size_and_values() {
    let mut l = limits();
    l.weight_floats = 3;
    assert!(validate::check_weights(2, Some(1), &[1.0, 2.0, 3.0], &l).is_ok());
    assert_eq!(
        validate::check_weights(1, Some(1), &[1.0, 2.0, 3.0], &l).unwrap_err().reason,
        RejectReason::Version
    );
    assert_eq!(
        validate::check_weights(2, None, &[1.0, 2.0], &l).unwrap_err().reason,
        RejectReason::Dimension
    );
    assert_eq!(
        validate::check_weights(2, None, &[1.0, f32::NAN, 2.0], &l).unwrap_err().reason,
        RejectReason::NonFinite
    );
    l.weight_floats = 0;
    l.max_weight_floats = 2;
    assert_eq!(
        validate::check_weights(2, None, &[1.0, 2.0, 3.0], &l).unwrap_err().reason,
        RejectReason::TooLarge
    );
}

#[test]
fn seq_must_increase_within_a_stream() {
    let mut s = SeqTracker::default();
    assert!(s.check(1, 0, 1).is_ok());
    assert!(s.check(1, 0, 2).is_ok());
    assert_eq!(s.check(1, 0, 2).unwrap_err().reason, RejectReason::Version);
    // Another stream (a restarted actor) starts over.
    assert!(s.check(2, 0, 1).is_ok());
}

#[test]
fn reason_codes_round_trip() {
    for r in RejectReason::ALL {
        assert_eq!(RejectReason::from_code(r.code()), Some(r));
    }
    assert_eq!(RejectReason::from_code(0), None);
}
