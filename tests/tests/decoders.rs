//! Property tests of every decoder of outside input (`roam_tests::decoders`):
//! arbitrary bytes, and valid encodings with bytes overwritten, never panic; valid
//! inputs round-trip (decode what was encoded, and the gate accepts it). Seeded and
//! small (`CASES` per property), so they are part of the normal suite; the
//! coverage-guided search for what they miss is `fuzz/` (not CI). Every crash
//! reproducer the fuzzers found is replayed here from `fuzz/regressions/<decoder>/`.

use std::collections::BTreeMap;
use std::path::Path;

use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};
use prost::Message;
use roam_proto::pb;
use roam_tests::decoders::{self, ACT_DIM, DECODERS, OBS_DIM};

const CASES: u32 = 64;

fn config() -> Config {
    Config { cases: CASES, rng_seed: RngSeed::Fixed(13), failure_persistence: None, ..Config::default() }
}

/// Arbitrary bytes, up to `max` of them.
fn bytes(max: usize) -> impl Strategy<Value = Vec<u8>> {
    prop::collection::vec(any::<u8>(), 0..max)
}

/// `valid` with up to 8 bytes overwritten (index modulo its length): inputs that
/// pass the first checks and break deeper ones.
fn mutated(valid: Vec<u8>, edits: &[(usize, u8)]) -> Vec<u8> {
    let mut b = valid;
    if !b.is_empty() {
        let n = b.len();
        for &(i, v) in edits {
            b[i % n] = v;
        }
    }
    b
}

fn edits() -> impl Strategy<Value = Vec<(usize, u8)>> {
    prop::collection::vec((any::<usize>(), any::<u8>()), 0..8)
}

/// A transition batch the learner accepts: `n` rows of finite values, one episode.
fn transition_batch() -> impl Strategy<Value = pb::TransitionBatch> {
    (0usize..6, any::<u64>(), 0u32..64, -1.0f32..1.0).prop_map(|(n, seq, actor, v)| pb::TransitionBatch {
        actor_id: actor,
        seq,
        obs_dim: OBS_DIM as u32,
        act_dim: ACT_DIM as u32,
        count: n as u32,
        policy_version: seq / 2,
        obs: vec![v; n * OBS_DIM],
        actions: vec![v / 2.0; n * ACT_DIM],
        rewards: vec![-v; n],
        next_obs: vec![v / 3.0; n * OBS_DIM],
        terminated: (0..n).map(|i| i % 2 == 0).collect(),
        truncated: (0..n).map(|i| i % 3 == 0).collect(),
        episodes: vec![pb::EpisodeReport {
            actor_id: actor,
            env_index: 0,
            episode_return: v as f64,
            length: 7,
            outcome: 1,
            policy_version: 3,
        }],
        incarnation: 0,
        steps: Vec::new(),
    })
}

/// The bytes `decoders::shm_transitions` reads: the header's fields in order, then
/// the payload `write_transition_payload` lays out.
fn shm_frame(m: &pb::TransitionBatch) -> Vec<u8> {
    let mut b = Vec::new();
    b.extend(m.seq.to_le_bytes());
    b.extend(m.policy_version.to_le_bytes());
    for x in [m.actor_id, m.obs_dim, m.act_dim, m.count, m.episodes.len() as u32] {
        b.extend(x.to_le_bytes());
    }
    for k in 0..roam_proto::shm::MAX_EPISODES_PER_BATCH {
        let e = m.episodes.get(k).cloned().unwrap_or_default();
        b.extend(e.episode_return.to_le_bytes());
        b.extend(e.policy_version.to_le_bytes());
        for x in [e.actor_id, e.env_index, e.length, e.outcome as u32] {
            b.extend(x.to_le_bytes());
        }
    }
    let mut payload = vec![0f32; roam_proto::shm::transition_payload_len(m.count as usize, OBS_DIM, ACT_DIM)];
    roam_proto::shm::write_transition_payload(m, &mut payload);
    b.extend(payload.iter().flat_map(|x| x.to_le_bytes()));
    b
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn arbitrary_bytes_never_panic_a_decoder(b in bytes(1024)) {
        for (_, decode) in DECODERS {
            let _ = decode(&b);
        }
        prop_assert!(!decoders::token_header(&b) || b.trim_ascii_end().ends_with(decoders::TOKEN.as_bytes()));
        let _ = decoders::token_text(&b);
    }

    #[test]
    fn transitions_round_trip_over_protobuf_and_shm(m in transition_batch(), e in edits()) {
        let wire = m.encode_to_vec();
        prop_assert_eq!(&pb::TransitionBatch::decode(&wire[..]).unwrap(), &m);
        prop_assert!(decoders::proto_transitions(&wire));
        let frame = shm_frame(&m);
        prop_assert!(decoders::shm_transitions(&frame), "the shm frame of a valid batch is accepted");
        let _ = decoders::proto_transitions(&mutated(wire, &e));
        let _ = decoders::shm_transitions(&mutated(frame, &e));
    }

    #[test]
    fn observations_and_weights_round_trip(batch in 1u32..5, v in -1.0f32..1.0, n in 1usize..64, e in edits()) {
        let obs = pb::ObsBatch { actor_id: 1, seq: 1, dim: OBS_DIM as u32, batch, obs: vec![v; batch as usize * OBS_DIM] };
        let wire = obs.encode_to_vec();
        prop_assert!(decoders::proto_obs(&wire));
        let _ = decoders::proto_obs(&mutated(wire, &e));
        let w = pb::Weights {
            version: 1,
            tensors: vec![pb::Tensor { name: "actor".into(), shape: vec![n as u32], data: vec![v; n] }],
        };
        let wire = w.encode_to_vec();
        prop_assert!(decoders::proto_weights(&wire));
        let _ = decoders::proto_weights(&mutated(wire, &e));
    }

    #[test]
    fn ros_maps_round_trip(w in 1usize..24, h in 1usize..24, seed in any::<u8>(), res in 0.01f64..1.0, e in edits()) {
        use roam_sim::nav::ros_map::{encode_p5, parse_map_yaml, parse_pgm};
        let pixels: Vec<u8> = (0..w * h).map(|i| (i as u8).wrapping_mul(seed)).collect();
        let p5 = encode_p5(w, h, &pixels);
        let p = parse_pgm(&p5, Path::new("t.pgm")).unwrap();
        prop_assert_eq!((p.width, p.height, p.maxval), (w, h, 255));
        prop_assert_eq!(p.pixels, pixels.iter().map(|&x| x as u16).collect::<Vec<_>>());
        let _ = decoders::pgm(&mutated(p5, &e));
        let yaml = format!("image: map.pgm\nresolution: {res}\norigin: [-1.5, 2.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n");
        let m = parse_map_yaml(&yaml, Path::new("t.yaml")).unwrap();
        prop_assert_eq!(m.resolution, res);
        prop_assert_eq!(m.origin, [-1.5, 2.0, 0.0]);
        let _ = decoders::ros_map_yaml(&mutated(yaml.into_bytes(), &e));
    }

    #[test]
    fn checkpoints_and_replays_round_trip(n in 1usize..40, v in -5.0f32..5.0, e in edits()) {
        use roam_rl::checkpoint::{Checkpoint, TensorRef, to_safetensors};
        let data: Vec<f32> = (0..n).map(|i| v + i as f32).collect();
        let meta = BTreeMap::from([("learner.env_steps".to_owned(), n.to_string())]);
        let t = [TensorRef { name: "actor.w0".into(), shape: vec![n], data: &data }];
        let bytes = to_safetensors(&t, &meta).unwrap();
        let ck = Checkpoint::from_bytes(&bytes, Path::new("t.safetensors")).unwrap();
        prop_assert_eq!(&ck.tensors["actor.w0"], &(vec![n], data.clone()));
        prop_assert_eq!(ck.meta_u64("learner.env_steps").unwrap(), n as u64);
        let _ = decoders::checkpoint(&mutated(bytes, &e));
        let replay = replay_bytes(v);
        prop_assert!(decoders::replay(&replay), "a valid manifest and segment load");
        let _ = decoders::replay(&mutated(replay, &e));
    }

    #[test]
    fn expositions_round_trip(
        values in prop::collection::vec(-1e9f64..1e9, 1..6),
        label in "[a-zA-Z0-9 _\\\\\"\n]{0,8}",
        e in edits(),
    ) {
        use roam_telemetry::{MetricKind, Sample, encode_samples, parse_exposition};
        let samples: Vec<Sample> = values.iter().enumerate().map(|(i, &v)| Sample {
            name: format!("roam_fuzz_{i}"),
            labels: vec![("role".into(), label.clone())],
            value: v,
            family: format!("roam_fuzz_{i}"),
            kind: MetricKind::Gauge,
        }).collect();
        let text = encode_samples(&samples);
        prop_assert_eq!(&parse_exposition(&text).unwrap(), &samples);
        let _ = decoders::exposition(&mutated(text.into_bytes(), &e));
    }

    #[test]
    fn bearer_headers_round_trip(token in "[!-~]{1,64}", other in bytes(80)) {
        let t = roam_telemetry::Token::parse(&token, "test").unwrap();
        let header = t.bearer_header();
        prop_assert!(t.check_header(header.as_bytes()));
        let (upper, longer) = (format!("BEARER {token} "), format!("Bearer {token}x"));
        prop_assert!(t.check_header(upper.as_bytes()), "the scheme is case-insensitive");
        prop_assert!(!t.check_header(longer.as_bytes()));
        prop_assert_eq!(t.check_header(&other), other.len() >= 7
            && other[..7].eq_ignore_ascii_case(b"bearer ") && other[7..].trim_ascii() == token.as_bytes());
    }
}

/// A replay of 4 rows (dimensions 3 and 1) as `decoders::replay` takes it: the
/// manifest, a NUL, the segment `seg-0-4.safetensors`.
fn replay_bytes(v: f32) -> Vec<u8> {
    use roam_rl::checkpoint::{TensorRef, to_safetensors};
    let (o, a, n) = (3usize, 1usize, 4usize);
    let manifest = serde_json::json!({
        "format": roam_run::REPLAY_MANIFEST_FORMAT, "checkpoint_version": 1, "obs_dim": o, "act_dim": a,
        "start": 0, "end": n, "segments": [{ "file": "seg-0-4.safetensors", "from": 0, "to": n }],
    });
    let obs = vec![v; n * o];
    let act = vec![v / 10.0; n * a];
    let col = vec![0.0f32; n];
    fn t<'a>(name: &str, shape: Vec<usize>, data: &'a [f32]) -> TensorRef<'a> {
        TensorRef { name: format!("replay.{name}"), shape, data }
    }
    let tensors = [
        t("obs", vec![n, o], &obs[..]),
        t("action", vec![n, a], &act[..]),
        t("reward", vec![n], &col[..]),
        t("next_obs", vec![n, o], &obs[..]),
        t("terminated", vec![n], &col[..]),
    ];
    let mut b = manifest.to_string().into_bytes();
    b.push(0);
    b.extend(to_safetensors(&tensors, &BTreeMap::new()).unwrap());
    b
}

/// A configuration written out loads back to the same configuration.
#[test]
fn the_configuration_round_trips_through_its_toml() {
    let cfg = roam_config::Config::load(None, &["run.seed=12345".into(), "actor.envs=3".into()]).unwrap();
    let text = cfg.to_toml().unwrap();
    assert!(decoders::config_toml(text.as_bytes()), "its own TOML loads:\n{text}");
    let dir = roam_tests::tempdir("config-round-trip");
    let path = dir.path().join("c.toml");
    std::fs::write(&path, &text).unwrap();
    let back = roam_config::Config::load(Some(&path), &[]).unwrap();
    assert_eq!(back.to_toml().unwrap(), text);
    assert!(!decoders::config_toml(b"[run]\nseed = \"not a number\"\n"));
    assert!(!decoders::config_toml(b"[nosuchsection]\n"));
}

/// The crash reproducers the fuzz targets found (fuzz/regressions/<decoder>/*),
/// replayed through the same decoders: each must now be handled without a panic.
#[test]
fn the_fuzzers_crash_reproducers_no_longer_crash() {
    let root = roam_tests::workspace_root().join("fuzz/regressions");
    let mut replayed = 0;
    for (name, decode) in
        DECODERS.iter().copied().chain([("token_header", decoders::token_header as fn(&[u8]) -> bool)])
    {
        let Ok(dir) = std::fs::read_dir(root.join(name)) else { continue };
        for f in dir.flatten() {
            let bytes = std::fs::read(f.path()).unwrap();
            let _ = decode(&bytes);
            replayed += 1;
        }
    }
    assert!(replayed > 0, "no reproducer under {}", root.display());
    // Two of them were accepted before their fix (a wrapping shape product matched an
    // empty tensor; a manifest named a file outside its folder): refused now.
    let read = |f: &str| std::fs::read(root.join(f)).unwrap();
    assert!(!decoders::proto_weights(&read("proto_weights/shape-product-overflow")));
    assert!(!decoders::replay(&read("replay/segment-file-outside-folder")));
}
