//! The one versioned metadata schema of checkpoints and replay snapshots
//! (docs/checkpoints.md). It travels as JSON in one safetensors metadata key
//! ([`CheckpointMeta::KEY`], [`ReplayMeta::KEY`]) beside the agent's own keys.
//!
//! Version rules: [`FORMAT_VERSION`] is what this roam writes and reads. A file
//! without the key is format 0 (roam before the schema: counters as `learner.*`
//! keys) and is migrated on load, with a log line saying so. Any other version is
//! refused with an error naming the version found and the one supported. Later
//! work extends the schema by adding optional fields (same version) or by bumping
//! the version with a migration here.

use crate::error::RunDirError;
use roam_rl::agent::Agent;
use roam_rl::checkpoint::Checkpoint;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The checkpoint and replay format this roam writes and reads.
pub const FORMAT_VERSION: u32 = 1;
/// The roam that wrote a file.
pub const ROAM_VERSION: &str = env!("CARGO_PKG_VERSION");

/// Format 0's counter keys (`learner/src/lib.rs` before the schema).
const V0_VERSION: &str = "learner.version";
const V0_STEPS: &str = "learner.env_steps";
const V0_EPISODES: &str = "learner.episodes";
const V0_INSERTS: &str = "learner.rate_inserts";
const V0_SAMPLES: &str = "learner.rate_samples";

/// What a checkpoint holds and how to use it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointMeta {
    pub format_version: u32,
    /// The roam that wrote it (`CARGO_PKG_VERSION`); format 0 files: `"unknown"`.
    pub roam_version: String,
    /// `td3`, `ddpg`, `ddqn` (`Agent::name`).
    pub algorithm: String,
    /// The served network (actor or Q-network).
    pub network: NetworkMeta,
    pub observation: ObservationLayout,
    pub action: ActionMapping,
    pub env: EnvSettings,
    /// The learner role's counters; `None` for `train`'s final checkpoint.
    pub learner: Option<LearnerCounters>,
}

/// Layer sizes and activations of the served network.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NetworkMeta {
    /// Input, hidden…, output.
    pub layers: Vec<usize>,
    /// One per layer after the input (`relu`, `tanh`, `identity`).
    pub activations: Vec<String>,
}

/// What the network's input is.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ObservationLayout {
    /// The network's input width (after laser pooling).
    pub obs_dim: usize,
    /// The environment's observation width before pooling, where known.
    pub raw_obs_dim: Option<usize>,
    pub laser_beams: Option<usize>,
    /// Min-pooled laser bins (`None`: no pooling).
    pub laser_bins: Option<usize>,
}

/// How the network's output becomes the env's action.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ActionMapping {
    /// The output is the action, in `[-1, 1]` per dimension (TD3, DDPG).
    Continuous { act_dim: usize },
    /// The output is one Q-value per grid action: `bins` values per dimension
    /// evenly in `[-1, 1]` (Double DQN).
    Grid { act_dim: usize, bins: usize },
}

/// The environment the policy was trained on, as far as the writer knows.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct EnvSettings {
    /// `nav`, `pendulum`, `tracking`.
    pub kind: Option<String>,
    pub scene: Option<u32>,
}

/// The learner role's counters, for resuming.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct LearnerCounters {
    /// The weight version this checkpoint's weights were published as.
    pub version: u64,
    pub env_steps: u64,
    pub episodes: u64,
    /// The rate limiter's totals.
    pub rate_inserts: u64,
    pub rate_samples: u64,
}

impl CheckpointMeta {
    /// The safetensors metadata key the JSON lives under.
    pub const KEY: &'static str = "roam.checkpoint";

    /// What the agent itself tells: algorithm, network, input width, action mapping.
    /// The writer adds what it knows of the observation and env.
    pub fn for_agent(agent: &dyn Agent) -> Self {
        let net = agent.policy();
        let action = match agent.action_grid() {
            Some(g) => ActionMapping::Grid { act_dim: g.act_dim(), bins: g.bins() },
            None => ActionMapping::Continuous { act_dim: agent.act_dim() },
        };
        CheckpointMeta {
            format_version: FORMAT_VERSION,
            roam_version: ROAM_VERSION.to_owned(),
            algorithm: agent.name().to_owned(),
            network: NetworkMeta {
                layers: net.dims().to_vec(),
                activations: net.activations().iter().map(|a| a.as_str().to_owned()).collect(),
            },
            observation: ObservationLayout { obs_dim: agent.obs_dim(), ..Default::default() },
            action,
            env: EnvSettings::default(),
            learner: None,
        }
    }

    /// Adds the JSON to a checkpoint's metadata.
    pub fn insert_into(&self, meta: &mut BTreeMap<String, String>) {
        // Serialising plain structs of numbers and strings cannot fail.
        meta.insert(Self::KEY.into(), serde_json::to_string(self).unwrap_or_default());
    }

    /// The metadata of a loaded checkpoint: format 1 as is, format 0 migrated
    /// (`agent` fills what format 0 did not record), anything else refused.
    pub fn from_checkpoint(ck: &Checkpoint, agent: &dyn Agent) -> Result<Self, RunDirError> {
        let Some(json) = ck.meta.get(Self::KEY) else { return migrate_v0(ck, agent) };
        let meta: CheckpointMeta = parse_json(&ck.path, Self::KEY, json, "checkpoint")?;
        Ok(meta)
    }

    /// Refuses a checkpoint whose algorithm or network is not the one `agent` has.
    pub fn check_matches(&self, agent: &dyn Agent, path: &Path) -> Result<(), RunDirError> {
        let want = Self::for_agent(agent);
        let mismatch = |found: String, expected: String| RunDirError::Mismatch {
            path: path.to_owned(),
            found,
            expected,
        };
        if self.algorithm != want.algorithm {
            return Err(mismatch(
                format!("algorithm {}", self.algorithm),
                format!("algorithm {}", want.algorithm),
            ));
        }
        if self.network.layers != want.network.layers {
            let f = |l: &[usize]| format!("network layers {l:?}");
            return Err(mismatch(f(&self.network.layers), f(&want.network.layers)));
        }
        if self.action != want.action {
            return Err(mismatch(format!("actions {:?}", self.action), format!("actions {:?}", want.action)));
        }
        Ok(())
    }
}

/// Format 0: the `learner.*` counter keys, no schema key.
fn migrate_v0(ck: &Checkpoint, agent: &dyn Agent) -> Result<CheckpointMeta, RunDirError> {
    if !ck.meta.contains_key(V0_VERSION) {
        return Err(unknown_format(&ck.path, "checkpoint", CheckpointMeta::KEY));
    }
    let counters = LearnerCounters {
        version: ck.meta_u64(V0_VERSION)?,
        env_steps: ck.meta_u64(V0_STEPS)?,
        episodes: ck.meta_u64(V0_EPISODES)?,
        rate_inserts: ck.meta_u64(V0_INSERTS)?,
        rate_samples: ck.meta_u64(V0_SAMPLES)?,
    };
    tracing::info!(path = %ck.path.display(), "checkpoint format 0 (no {}): migrated to format {FORMAT_VERSION}", CheckpointMeta::KEY);
    let mut meta = CheckpointMeta::for_agent(agent);
    meta.roam_version = "unknown".into();
    meta.algorithm = ck.meta_str("algo")?.to_owned();
    meta.learner = Some(counters);
    Ok(meta)
}

/// What a replay snapshot is and which checkpoint it goes with.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ReplayMeta {
    pub format_version: u32,
    pub roam_version: String,
    /// The version of the checkpoint written with (or just before) it.
    pub checkpoint_version: u64,
}

impl ReplayMeta {
    pub const KEY: &'static str = "roam.replay";

    pub fn new(checkpoint_version: u64) -> Self {
        ReplayMeta { format_version: FORMAT_VERSION, roam_version: ROAM_VERSION.into(), checkpoint_version }
    }

    pub fn insert_into(&self, meta: &mut BTreeMap<String, String>) {
        meta.insert(Self::KEY.into(), serde_json::to_string(self).unwrap_or_default());
    }

    /// Format 1 as is, format 0 (`learner.version` only) migrated, else refused.
    pub fn from_snapshot(ck: &Checkpoint) -> Result<Self, RunDirError> {
        match ck.meta.get(Self::KEY) {
            Some(json) => parse_json(&ck.path, Self::KEY, json, "replay snapshot"),
            None if ck.meta.contains_key(V0_VERSION) => {
                tracing::info!(path = %ck.path.display(), "replay format 0: migrated to format {FORMAT_VERSION}");
                Ok(ReplayMeta {
                    format_version: FORMAT_VERSION,
                    roam_version: "unknown".into(),
                    checkpoint_version: ck.meta_u64(V0_VERSION)?,
                })
            }
            None => Err(unknown_format(&ck.path, "replay snapshot", Self::KEY)),
        }
    }
}

/// Parses the schema JSON, checking its `format_version` first (so a newer file
/// with fields this roam does not know says so, not "unknown field").
fn parse_json<T: serde::de::DeserializeOwned>(
    path: &Path,
    key: &str,
    json: &str,
    what: &'static str,
) -> Result<T, RunDirError> {
    let bad = |message: String| RunDirError::Meta { path: path.to_owned(), key: key.to_owned(), message };
    let value: serde_json::Value = serde_json::from_str(json).map_err(|e| bad(e.to_string()))?;
    let found = value.get("format_version").and_then(|v| v.as_u64());
    if found != Some(FORMAT_VERSION as u64) {
        let found = found.map_or_else(|| "missing".to_owned(), |v| v.to_string());
        return Err(RunDirError::Format {
            path: path.to_owned(),
            what,
            found,
            supported: FORMAT_VERSION,
            roam: ROAM_VERSION,
            migrates: ", and migrates version 0",
        });
    }
    serde_json::from_value(value).map_err(|e| bad(e.to_string()))
}

fn unknown_format(path: &Path, what: &'static str, key: &str) -> RunDirError {
    RunDirError::Format {
        path: path.to_owned(),
        what,
        found: format!("unknown (no `{key}` and no format-0 `{V0_VERSION}` key)"),
        supported: FORMAT_VERSION,
        roam: ROAM_VERSION,
        migrates: ", and migrates version 0",
    }
}
