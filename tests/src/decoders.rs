//! Every decoder of input from outside the process, fed raw bytes the way it meets
//! them: the protobuf messages through `validate::Gate`, the shm transitions frame,
//! the ROS map YAML and PGM readers, the TOML configuration loader, a safetensors
//! checkpoint, a replay manifest with its segment, the Prometheus exposition parser
//! and the bearer-token header. One function per decoder, shared by the property
//! tests (`tests/tests/decoders.rs`), the cargo-fuzz targets (`fuzz/`) and the
//! replay of the crash reproducers those found (`fuzz/regressions/`). Each returns
//! whether the input was accepted; none may panic, whatever the bytes.

use std::path::Path;
use std::sync::Arc;

use prost::Message;
use roam_proto::pb;
use roam_proto::shm::{EpisodeRecord, MAX_EPISODES_PER_BATCH, TransitionHeader};
use roam_proto::validate::{Gate, Limits, RejectCounters, WeightsGate};

/// The dimensions the message decoders check against (the default reduced state).
pub const OBS_DIM: usize = 24;
pub const ACT_DIM: usize = 2;

/// The limits a role checks messages against, with finiteness only (no value bounds).
pub fn limits() -> Limits {
    Limits::new(OBS_DIM, ACT_DIM)
}

/// A decoder under test: `true` when it accepted the bytes.
pub type Decoder = fn(&[u8]) -> bool;

/// The decoders by name: the fuzz targets' and the reproducers' folder names.
pub const DECODERS: [(&str, Decoder); 10] = [
    ("proto_transitions", proto_transitions),
    ("proto_obs", proto_obs),
    ("proto_weights", proto_weights),
    ("shm_transitions", shm_transitions),
    ("ros_map_yaml", ros_map_yaml),
    ("pgm", pgm),
    ("config_toml", config_toml),
    ("checkpoint", checkpoint),
    ("replay", replay),
    ("exposition", exposition),
];

/// The token header's decoder, separate: it takes a token to compare against.
pub const TOKEN: &str = "fuzz-token-0123456789";

/// A `TransitionBatch` off the wire (gRPC `Learner.Push`) through the learner's gate.
pub fn proto_transitions(bytes: &[u8]) -> bool {
    let Ok(m) = pb::TransitionBatch::decode(bytes) else { return false };
    let mut gate = Gate::new(limits(), Arc::new(RejectCounters::default()));
    gate.transitions(Some(0), &m).is_ok()
}

/// An `ObsBatch` off the wire (gRPC `Inference.Act`) through the inference server's gate.
pub fn proto_obs(bytes: &[u8]) -> bool {
    let Ok(m) = pb::ObsBatch::decode(bytes) else { return false };
    let mut gate = Gate::new(limits(), Arc::new(RejectCounters::default()));
    gate.obs_batch(0, &m).is_ok()
}

/// A `Weights` message off the wire (gRPC `Learner.Weights`) through the weights gate.
pub fn proto_weights(bytes: &[u8]) -> bool {
    let Ok(m) = pb::Weights::decode(bytes) else { return false };
    let mut gate = WeightsGate::new(limits(), Arc::new(RejectCounters::default()));
    gate.admit_message(&m).is_ok()
}

/// Reads little-endian integers off the front of a byte string (zeros once it ends).
struct Reader<'a>(&'a [u8]);

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        let n = N.min(self.0.len());
        out[..n].copy_from_slice(&self.0[..n]);
        self.0 = &self.0[n..];
        out
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take())
    }
}

/// A shared-memory transitions sample as the learner's subscriber receives it: the
/// `#[repr(C)]` header (every field as sent, by a peer that may lie) and its float
/// payload, read back and checked as `transport/shm.rs` does.
pub fn shm_transitions(bytes: &[u8]) -> bool {
    let mut r = Reader(bytes);
    let mut h = TransitionHeader {
        seq: r.u64(),
        policy_version: r.u64(),
        actor_id: r.u32(),
        obs_dim: r.u32(),
        act_dim: r.u32(),
        count: r.u32(),
        n_episodes: r.u32(),
        ..TransitionHeader::default()
    };
    for e in h.episodes.iter_mut().take(MAX_EPISODES_PER_BATCH) {
        *e = EpisodeRecord {
            episode_return: r.f64(),
            policy_version: r.u64(),
            actor_id: r.u32(),
            env_index: r.u32(),
            length: r.u32(),
            outcome: r.u32() as i32,
        };
    }
    let payload: Vec<f32> =
        r.0.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    let m = roam_proto::shm::read_transition(&h, &payload);
    let expect =
        roam_proto::shm::transition_payload_len(m.count as usize, m.obs_dim as usize, m.act_dim as usize);
    if payload.len() != expect {
        return false;
    }
    let mut gate = Gate::new(limits(), Arc::new(RejectCounters::default()));
    gate.transitions(Some(0), &m).is_ok()
}

/// A ROS `map.yaml` (`--map`).
pub fn ros_map_yaml(bytes: &[u8]) -> bool {
    let Ok(text) = std::str::from_utf8(bytes) else { return false };
    roam_sim::nav::ros_map::parse_map_yaml(text, Path::new("fuzz.yaml")).is_ok()
}

/// A PGM image a `map.yaml` names, turned into the occupancy grid.
pub fn pgm(bytes: &[u8]) -> bool {
    use roam_sim::nav::ros_map::{MapMode, MapYaml, grid_from_pgm, parse_pgm};
    let Ok(p) = parse_pgm(bytes, Path::new("fuzz.pgm")) else { return false };
    let meta = MapYaml {
        image: "fuzz.pgm".into(),
        resolution: 0.05,
        origin: [0.0, 0.0, 0.0],
        occupied_thresh: 0.65,
        free_thresh: 0.196,
        negate: false,
        mode: MapMode::Trinary,
    };
    let _ = grid_from_pgm(&meta, &p);
    true
}

/// A `--config` TOML file, loaded over the embedded default and validated.
pub fn config_toml(bytes: &[u8]) -> bool {
    let dir = crate::tempdir("fuzz-config");
    let path = dir.path().join("config.toml");
    if std::fs::write(&path, bytes).is_err() {
        return false;
    }
    roam_config::Config::load(Some(&path), &[]).is_ok()
}

/// A safetensors checkpoint file's bytes, parsed and its learner metadata read.
pub fn checkpoint(bytes: &[u8]) -> bool {
    let Ok(ck) = roam_rl::checkpoint::Checkpoint::from_bytes(bytes, Path::new("fuzz.safetensors")) else {
        return false;
    };
    let _ = ck.meta_u64("learner.env_steps");
    let _ = ck.meta_str(roam_run::CheckpointMeta::KEY);
    true
}

/// A replay as a resume reads it from a run directory: the bytes split at the first
/// NUL into the manifest (`checkpoints/replay/1.json`) and the segment it may name
/// (`seg-0-4.safetensors`), then loaded into a replay of the manifest's dimensions.
pub fn replay(bytes: &[u8]) -> bool {
    let (manifest, segment) = match bytes.iter().position(|&b| b == 0) {
        Some(i) => (&bytes[..i], &bytes[i + 1..]),
        None => (bytes, &[][..]),
    };
    let dir = crate::tempdir("fuzz-replay");
    let Ok(run) = roam_run::RunDir::create_or_open(&dir.path().join("run")) else { return false };
    let replay_dir = run.replay_dir();
    if std::fs::create_dir_all(&replay_dir).is_err()
        || std::fs::write(replay_dir.join("1.json"), manifest).is_err()
        || std::fs::write(replay_dir.join("seg-0-4.safetensors"), segment).is_err()
    {
        return false;
    }
    let Ok(Some(m)) = run.replay_manifest(1) else { return false };
    // A manifest may claim any dimensions: only small ones are worth allocating for.
    if m.obs_dim == 0 || m.act_dim == 0 || m.obs_dim > 64 || m.act_dim > 16 {
        return false;
    }
    let Ok(mut r) = roam_rl::replay::Replay::new(64, m.obs_dim, m.act_dim, 0) else { return false };
    run.load_replay(&m, &mut r).is_ok()
}

/// A Prometheus text exposition, as `up` scrapes it from its children.
pub fn exposition(bytes: &[u8]) -> bool {
    let Ok(text) = std::str::from_utf8(bytes) else { return false };
    roam_telemetry::exposition::parse_exposition(text).is_ok()
}

/// An `authorization` header value checked against [`TOKEN`].
pub fn token_header(bytes: &[u8]) -> bool {
    let token = roam_telemetry::Token::parse(TOKEN, "fuzz").expect("a valid token");
    token.check_header(bytes)
}

/// A token's text (`ROAM_TOKEN`, or the token file's contents).
pub fn token_text(bytes: &[u8]) -> bool {
    let Ok(text) = std::str::from_utf8(bytes) else { return false };
    roam_telemetry::Token::parse(text, "fuzz").is_ok()
}
