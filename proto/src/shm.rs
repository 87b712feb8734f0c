//! Fixed-layout message types and naming for the iceoryx2 shared-memory transport.
//!
//! On one host the three flows of `roam.proto` travel zero-copy through iceoryx2:
//! each message is a `#[repr(C)]` user header (below) plus a dynamic `[f32]` slice
//! payload, written directly into the loaned shared-memory sample. The float layout
//! of each payload is documented on its header. Service names are
//! `roam/<run>/obs` (request/response: observations in, actions out — the
//! `roam/<run>/actions` flow is the responses of this service, so each answer is
//! correlated to its request by iceoryx2), `roam/<run>/transitions` and
//! `roam/<run>/weights` (publish/subscribe).
//!
//! [`ShmConfig`] picks the run name and, for tests, the iceoryx2 file prefix and
//! root path so that leftovers of one test are visible and cannot collide.

use iceoryx2::prelude::*;

use crate::pb;

/// The iceoryx2 service flavour: thread-safe ports, so endpoints are `Send`.
pub type Ipc = ipc_threadsafe::Service;

/// Episode reports carried in one transitions header; an actor flushes earlier when more end.
pub const MAX_EPISODES_PER_BATCH: usize = 16;

/// Header of an observation request. Payload: `batch * dim` floats, row-major.
#[derive(Debug, Default, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("roam::ObsHeader")]
pub struct ObsHeader {
    pub seq: u64,
    pub actor_id: u32,
    pub dim: u32,
    pub batch: u32,
    pub _pad: u32,
}

/// Header of an action response. Payload: `batch * dim` floats, row-major; empty
/// when `status != 0` (then `status` is a [`crate::validate::RejectReason::code`]).
#[derive(Debug, Default, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("roam::ActHeader")]
pub struct ActHeader {
    pub seq: u64,
    pub policy_version: u64,
    pub dim: u32,
    pub batch: u32,
    pub status: u32,
    pub _pad: u32,
}

/// One finished episode (the fixed-layout form of [`pb::EpisodeReport`]).
#[derive(Debug, Default, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("roam::EpisodeRecord")]
pub struct EpisodeRecord {
    pub episode_return: f64,
    pub policy_version: u64,
    pub actor_id: u32,
    pub env_index: u32,
    pub length: u32,
    pub outcome: i32,
}

/// Header of a transition batch. Payload: `count * (2 * obs_dim + act_dim + 4)`
/// floats in column blocks: obs, actions, rewards, next_obs, terminated (0/1),
/// truncated (0/1), steps (the env steps each spans, 1 without n-step returns) —
/// see [`transition_payload_len`].
#[derive(Debug, Default, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("roam::TransitionHeader")]
pub struct TransitionHeader {
    pub seq: u64,
    pub policy_version: u64,
    pub actor_id: u32,
    pub obs_dim: u32,
    pub act_dim: u32,
    pub count: u32,
    pub n_episodes: u32,
    pub _pad: u32,
    pub episodes: [EpisodeRecord; MAX_EPISODES_PER_BATCH],
}

/// Header of a weights sample. Payload: the flat parameter vector.
#[derive(Debug, Default, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("roam::WeightsHeader")]
pub struct WeightsHeader {
    pub version: u64,
    pub len: u64,
}

/// Floats in a transitions payload of `count` rows.
/// Saturating: a received header's fields are a peer's word, and a length that does
/// not fit is one no payload has.
pub fn transition_payload_len(count: usize, obs_dim: usize, act_dim: usize) -> usize {
    count.saturating_mul(obs_dim.saturating_mul(2).saturating_add(act_dim).saturating_add(4))
}

/// Writes a transition batch into a transitions payload (column blocks, see [`TransitionHeader`]).
pub fn write_transition_payload(m: &pb::TransitionBatch, out: &mut [f32]) {
    let mut at = 0;
    let mut put = |xs: &[f32]| {
        out[at..at + xs.len()].copy_from_slice(xs);
        at += xs.len();
    };
    put(&m.obs);
    put(&m.actions);
    put(&m.rewards);
    put(&m.next_obs);
    let n = m.count as usize;
    let base = at;
    for i in 0..n {
        out[base + i] = if m.terminated[i] { 1.0 } else { 0.0 };
        out[base + n + i] = if m.truncated[i] { 1.0 } else { 0.0 };
        out[base + 2 * n + i] = m.steps.get(i).map_or(1.0, |&k| k as f32);
    }
}

/// Reads a transitions sample back into the message form (one copy, on the learner side).
pub fn read_transition(h: &TransitionHeader, payload: &[f32]) -> pb::TransitionBatch {
    let n = h.count as usize;
    let (od, ad) = (h.obs_dim as usize, h.act_dim as usize);
    let mut at = 0usize;
    // Saturating, and an out-of-range column is empty: the header is the sender's
    // word, and the caller compares the payload's length with what it implies.
    let mut take = |len: usize| {
        let end = at.saturating_add(len);
        let s = payload.get(at..end).unwrap_or(&[]).to_vec();
        at = end;
        s
    };
    let obs = take(n.saturating_mul(od));
    let actions = take(n.saturating_mul(ad));
    let rewards = take(n);
    let next_obs = take(n.saturating_mul(od));
    let terminated = take(n).iter().map(|&x| x != 0.0).collect();
    let truncated = take(n).iter().map(|&x| x != 0.0).collect();
    // `as` saturates (NaN and negatives to 0): the learner's check rejects those.
    // One step each is what an empty column means, as in the protobuf message.
    let mut steps: Vec<u32> = take(n).iter().map(|&x| x as u32).collect();
    if steps.iter().all(|&k| k == 1) {
        steps.clear();
    }
    let k = (h.n_episodes as usize).min(MAX_EPISODES_PER_BATCH);
    let episodes = h.episodes[..k]
        .iter()
        .map(|e| pb::EpisodeReport {
            actor_id: e.actor_id,
            env_index: e.env_index,
            episode_return: e.episode_return,
            length: e.length,
            outcome: e.outcome,
            policy_version: e.policy_version,
        })
        .collect();
    pb::TransitionBatch {
        actor_id: h.actor_id,
        seq: h.seq,
        obs_dim: h.obs_dim,
        act_dim: h.act_dim,
        count: h.count,
        policy_version: h.policy_version,
        obs,
        actions,
        rewards,
        next_obs,
        terminated,
        truncated,
        episodes,
        steps,
        incarnation: 0, // shm delivers in order on one host: no duplicate check
    }
}

/// Which shared-memory world to join.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShmConfig {
    /// The `<run>` of `roam/<run>/...`; roles of one run must agree on it.
    pub run: String,
    /// iceoryx2 file prefix (default `iox2_`); a run or test sets its own to keep its segments apart.
    #[serde(default)]
    pub prefix: Option<String>,
    /// iceoryx2 root path (default `/tmp/iceoryx2/`).
    #[serde(default)]
    pub root_path: Option<String>,
}

impl ShmConfig {
    pub fn new(run: impl Into<String>) -> Self {
        ShmConfig { run: run.into(), prefix: None, root_path: None }
    }

    /// `roam/<run>/<flow>`.
    pub fn service_name(&self, flow: &str) -> String {
        format!("roam/{}/{}", self.run, flow)
    }

    /// The iceoryx2 configuration with this prefix / root path applied.
    pub fn iceoryx_config(&self) -> Result<Config, ShmError> {
        let mut cfg = Config::default();
        if let Some(p) = &self.prefix {
            cfg.global.prefix = FileName::new(p.as_bytes())
                .map_err(|e| ShmError::Config(format!("transport.shm.prefix {p:?}: {e:?}")))?;
        }
        if let Some(r) = &self.root_path {
            let path = Path::new(r.as_bytes())
                .map_err(|e| ShmError::Config(format!("transport.shm.root_path {r:?}: {e:?}")))?;
            cfg.global.set_root_path(&path);
        }
        Ok(cfg)
    }

    /// A node of this run, after removing the resources of dead nodes (a killed role
    /// leaves its segments behind; the next one to start cleans them up).
    pub fn node(&self, role: &str) -> Result<Node<Ipc>, ShmError> {
        let cfg = self.iceoryx_config()?;
        let name = NodeName::new(&format!("roam-{}-{}", self.run, role))
            .map_err(|e| ShmError::Config(format!("node name for run {:?}: {e:?}", self.run)))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&cfg)
            // The roles handle SIGINT/SIGTERM themselves through their shutdown token.
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| ShmError::Iceoryx(format!("creating node {role}: {e:?}")))?;
        let _ = node.try_cleanup_dead_nodes();
        Ok(node)
    }
}

/// Removes every resource of dead nodes of this configuration (call after kill -9 of a role).
pub fn cleanup_dead_nodes(cfg: &ShmConfig) -> Result<(), ShmError> {
    let icfg = cfg.iceoryx_config()?;
    Node::<Ipc>::list(&icfg, |state| {
        if let NodeState::Dead(view) = state {
            let _ = view.try_remove_stale_resources();
        }
        CallbackProgression::Continue
    })
    .map_err(|e| ShmError::Iceoryx(format!("listing nodes: {e:?}")))?;
    Ok(())
}

/// Removes the domain-wide iceoryx2 bookkeeping segment (`<prefix>…node…global_mgmt`,
/// a node counter that iceoryx2 keeps for the life of the domain) once no node of the
/// domain is left, alive or dead. Returns whether it removed it. Call after every role
/// of a run has stopped (the orchestrator's `up` does), so /dev/shm is left empty.
pub fn release_domain(cfg: &ShmConfig) -> Result<bool, ShmError> {
    cleanup_dead_nodes(cfg)?;
    let icfg = cfg.iceoryx_config()?;
    let mut nodes = 0usize;
    Node::<Ipc>::list(&icfg, |_| {
        nodes += 1;
        CallbackProgression::Continue
    })
    .map_err(|e| ShmError::Iceoryx(format!("listing nodes: {e:?}")))?;
    if nodes > 0 {
        return Ok(false);
    }
    // SAFETY: no node of this domain exists any more, so no process is using the segment;
    // a node created concurrently recreates it on demand.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<Ipc>(&icfg) }
        .map_err(|e| ShmError::Iceoryx(format!("removing the management segment: {e:?}")))
}

/// Errors of the shared-memory layer (configuration and iceoryx2 failures).
#[derive(Debug, thiserror::Error)]
pub enum ShmError {
    #[error("invalid shared-memory configuration: {0}")]
    Config(String),
    #[error("iceoryx2: {0}")]
    Iceoryx(String),
}

pub(crate) fn service_name(name: &str) -> Result<ServiceName, ShmError> {
    ServiceName::new(name).map_err(|e| ShmError::Config(format!("service name {name:?}: {e:?}")))
}
