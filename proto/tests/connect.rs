//! Role ends built from configuration, including a per-link override.

mod common;

use std::sync::Arc;
use std::time::Duration;

use common::*;
use roam_config_core::Validate;
use roam_proto::transport::{
    CancellationToken, InprocHub, TransportConfig, TransportError, TransportKind, actor_ends, learner_ends,
};
use roam_proto::validate::RejectCounters;

fn roundtrip_transitions(kind: TransportKind, transitions: Option<TransportKind>, tag: &str) {
    let counters = Arc::new(RejectCounters::default());
    let stop = CancellationToken::new();
    let mut cfg = TransportConfig {
        kind,
        transitions,
        learner_addr: "127.0.0.1:0".into(),
        transitions_queue: 4,
        ..Default::default()
    };
    cfg.shm.run = format!("c{tag}{}", std::process::id());
    cfg.shm.prefix = Some(format!("roamtc{}{tag}_", std::process::id()));
    let (mut src, mut wpub, addr) = learner_ends(&cfg, limits(), counters.clone(), &stop).unwrap();
    if let Some(a) = addr {
        cfg.learner_addr = a.to_string();
    }
    wpub.publish(1, &[0.0; 8]).unwrap();
    // The actor's inference link is not exercised here: only the sink is used.
    cfg.act = Some(TransportKind::Shm);
    let (_act, mut sink) = actor_ends(&cfg, 2, limits(), false).unwrap();
    sink.push(&transition_batch(2, 1, 3)).unwrap();
    let b = src.recv_timeout(Duration::from_secs(10)).unwrap().expect("a batch");
    // gRPC's sink stamps its incarnation (for the learner's duplicate check); the rest arrives as pushed.
    let grpc = transitions.unwrap_or(kind) == TransportKind::Grpc;
    assert_eq!(b.incarnation != 0, grpc, "only gRPC stamps an incarnation");
    assert_eq!(roam_proto::pb::TransitionBatch { incarnation: 0, ..b }, transition_batch(2, 1, 3));
    drop((sink, _act, src, wpub));
    stop.cancel();
    roam_proto::shm::release_domain(&cfg.shm).unwrap();
}

#[test]
fn learner_and_actor_ends_over_grpc() {
    roundtrip_transitions(TransportKind::Grpc, None, "g");
}

#[test]
fn learner_and_actor_ends_over_shm() {
    roundtrip_transitions(TransportKind::Shm, None, "s");
}

#[test]
fn transitions_link_can_override_the_default_kind() {
    roundtrip_transitions(TransportKind::Shm, Some(TransportKind::Grpc), "o");
}

#[test]
fn inproc_needs_the_hub_and_the_hub_connects_everything() {
    let cfg = TransportConfig { kind: TransportKind::Inproc, ..Default::default() };
    let counters = Arc::new(RejectCounters::default());
    match actor_ends(&cfg, 0, limits(), false) {
        Err(TransportError::Config(m)) => assert!(m.contains("transport.act = inproc"), "{m}"),
        Err(e) => panic!("unexpected error {e}"),
        Ok(_) => panic!("inproc ends built without a hub"),
    }
    let mut hub = InprocHub::new(limits(), counters, 4);
    let (_a, mut sink) = hub.actor_ends(0);
    let mut src = hub.transition_source.take().unwrap();
    sink.push(&transition_batch(0, 1, 2)).unwrap();
    use roam_proto::transport::TransitionSource;
    assert!(src.recv_timeout(Duration::from_secs(1)).unwrap().is_some());
}

#[test]
fn bad_transport_config_names_the_key() {
    let mut cfg = TransportConfig { timeout_ms: 0, ..Default::default() };
    let at = roam_config_core::KeyPath::new("transport");
    assert!(cfg.validate(&at).unwrap_err().to_string().contains("`transport.timeout_ms` = 0"));
    cfg.timeout_ms = 10;
    cfg.shm.run = "a/b".into();
    assert!(cfg.validate(&at).unwrap_err().to_string().contains("`transport.shm.run`"));
    let parsed: Result<TransportConfig, _> = toml::from_str("kind = \"carrier-pigeon\"");
    assert!(parsed.is_err());
    let parsed: Result<TransportConfig, _> = toml::from_str("knd = \"grpc\"");
    assert!(parsed.unwrap_err().to_string().contains("knd"));
    let ok: TransportConfig =
        toml::from_str("kind = \"shm\"\nweights = \"grpc\"\n[shm]\nrun = \"r1\"").unwrap();
    assert_eq!(ok.kind_for(roam_proto::transport::Link::Weights), TransportKind::Grpc);
    assert_eq!(ok.kind_for(roam_proto::transport::Link::Act), TransportKind::Shm);
}
