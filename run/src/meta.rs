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
    /// The raw observation's entries in order, e.g. `scan[60]`, `rho`, `theta`,
    /// `v`, `omega` (`docs/checkpoints.md`); `None` in files of roam before it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub order: Option<Vec<String>>,
    /// The reduction's basis: sector `j` is the minimum of beams
    /// `pool_bounds[j] .. pool_bounds[j + 1]` (`bins + 1` entries).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pool_bounds: Option<Vec<usize>>,
    /// The laser reduction, `minpool` or `nmf` (`env.reduction`); `None` in files
    /// of roam before it (min-pooling when `laser_bins` is set).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reduction: Option<String>,
    /// With `reduction = "nmf"`: the encoder's settings; its basis is the file's
    /// tensor `reduction.nmf.basis` (docs/nmf.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nmf_encoder: Option<NmfEncoderMeta>,
}

/// The NMF encoder's settings as a checkpoint records them (`env.nmf.encode_iters`,
/// `env.nmf.encode_tol`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NmfEncoderMeta {
    pub iters: usize,
    pub tol: f64,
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
    /// The env's action bounds: a normalised action `a` (clipped to `[-1, 1]`)
    /// becomes `low + (a + 1) / 2 · (high − low)` (`rl::agent::scale_action`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_low: Option<Vec<f32>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_high: Option<Vec<f32>>,
    /// The whole resolved `[env]` section (kind, scene, reduction, `[env.nav]` with
    /// its sensor, robot and reward settings, `[env.tracking]`), so the env can be
    /// rebuilt exactly; `None` in files of roam before it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub config: Option<serde_json::Value>,
}

/// `[env.nav]` keys that change what the policy sees or what its actions do: an
/// env that differs in one of them is not the env the policy was trained for.
/// Scene, map, goal sampling and reward constants may differ (evaluating on another
/// scene is the point of `orchestrator eval`).
pub const POLICY_NAV_KEYS: [&str; 11] = [
    "beams",
    "fov_deg",
    "min_range",
    "max_range",
    "robot_radius",
    "dt",
    "substeps",
    "max_linear_velocity",
    "max_angular_velocity",
    "max_linear_acceleration",
    "max_angular_acceleration",
];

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

    /// The metadata of a checkpoint read on its own, without an agent to fill in
    /// what format 0 lacks (`orchestrator eval`, `export`): format 1 only; a format-0
    /// file is refused with an error that says so, as is any other version.
    pub fn read(ck: &Checkpoint) -> Result<Self, RunDirError> {
        match ck.meta.get(Self::KEY) {
            Some(json) => parse_json(&ck.path, Self::KEY, json, "checkpoint"),
            None => Err(RunDirError::Meta {
                path: ck.path.clone(),
                key: Self::KEY.into(),
                message: "missing: a format-0 checkpoint (roam before the metadata schema) does not say which \
                          network it holds; resume its run once with this roam (`orchestrator up --resume` or \
                          `learner --resume`) to write a format-1 checkpoint"
                    .into(),
            }),
        }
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

impl CheckpointMeta {
    /// Refuses to run this checkpoint's policy in an env described by `obs` and
    /// `env` when they differ in anything the policy depends on: env kind,
    /// observation widths, reduction, action bounds, the [`POLICY_NAV_KEYS`]. The
    /// error names the first difference with both values. A field either side
    /// lacks (older files) is not compared.
    pub fn check_env(
        &self,
        obs: &ObservationLayout,
        env: &EnvSettings,
        path: &Path,
    ) -> Result<(), RunDirError> {
        let mismatch = |what: &str, found: String, expected: String| RunDirError::Mismatch {
            path: path.to_owned(),
            found: format!("{what} = {found}"),
            expected: format!("{what} = {expected}"),
        };
        fn differ<T: PartialEq>(a: &Option<T>, b: &Option<T>) -> bool {
            matches!((a, b), (Some(x), Some(y)) if x != y)
        }
        let s = |v: &dyn std::fmt::Debug| format!("{v:?}");
        if differ(&self.env.kind, &env.kind) {
            return Err(mismatch("env kind", s(&self.env.kind), s(&env.kind)));
        }
        let nav = |e: &EnvSettings, k: &str| e.config.as_ref().and_then(|c| c.get("nav")?.get(k).cloned());
        let is_nav = self.env.kind.as_deref() == Some("nav");
        for key in POLICY_NAV_KEYS.iter().filter(|_| is_nav) {
            if let (Some(a), Some(b)) = (nav(&self.env, key), nav(env, key))
                && a != b
            {
                return Err(mismatch(&format!("env.nav.{key}"), a.to_string(), b.to_string()));
            }
        }
        let mine = &self.observation;
        if mine.obs_dim != obs.obs_dim {
            return Err(mismatch("observation width", s(&mine.obs_dim), s(&obs.obs_dim)));
        }
        for (what, a, b) in [
            ("raw observation width", mine.raw_obs_dim, obs.raw_obs_dim),
            ("laser beams pooled", mine.laser_beams, obs.laser_beams),
            ("laser bins", mine.laser_bins, obs.laser_bins),
        ] {
            if differ(&a, &b) {
                return Err(mismatch(what, s(&a), s(&b)));
            }
        }
        let reduction = |o: &ObservationLayout| {
            o.laser_bins.map(|_| o.reduction.clone().unwrap_or_else(|| "minpool".into()))
        };
        if reduction(mine) != reduction(obs) || mine.nmf_encoder != obs.nmf_encoder {
            let r = |o: &ObservationLayout| format!("{:?} {:?}", reduction(o), o.nmf_encoder);
            return Err(mismatch("laser reduction", r(mine), r(obs)));
        }
        if differ(&mine.order, &obs.order) {
            return Err(mismatch("observation order", s(&mine.order), s(&obs.order)));
        }
        if differ(&self.env.action_low, &env.action_low) || differ(&self.env.action_high, &env.action_high) {
            let b = |e: &EnvSettings| format!("{:?}..{:?}", e.action_low, e.action_high);
            return Err(mismatch("action bounds", b(&self.env), b(env)));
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A format-1 file of roam before the env description (no `order`,
    /// `pool_bounds`, `action_low`/`high`, `config`).
    const BEFORE_ENV: &str = r#"{"format_version":1,"roam_version":"0.1.0","algorithm":"td3",
        "network":{"layers":[24,16,2],"activations":["relu","tanh"]},
        "observation":{"obs_dim":24,"raw_obs_dim":64,"laser_beams":60,"laser_bins":20},
        "action":{"kind":"continuous","act_dim":2},"env":{"kind":"nav","scene":1},"learner":null}"#;

    fn described(beams: u32, max_range: f64) -> (ObservationLayout, EnvSettings) {
        let obs = ObservationLayout {
            obs_dim: 24,
            raw_obs_dim: Some(beams as usize + 4),
            laser_beams: Some(beams as usize),
            laser_bins: Some(20),
            order: Some(vec![
                format!("scan[{beams}]"),
                "rho".into(),
                "theta".into(),
                "v".into(),
                "omega".into(),
            ]),
            pool_bounds: None,
            reduction: None,
            nmf_encoder: None,
        };
        let env = EnvSettings {
            kind: Some("nav".into()),
            scene: Some(1),
            action_low: Some(vec![-1.0, -1.0]),
            action_high: Some(vec![1.0, 1.0]),
            config: Some(serde_json::json!({"nav": {"beams": beams, "max_range": max_range, "scene": 1}})),
        };
        (obs, env)
    }

    #[test]
    fn files_before_the_env_description_read_with_none_and_are_compared_on_what_they_have() {
        let old: CheckpointMeta = serde_json::from_str(BEFORE_ENV).unwrap();
        assert_eq!((old.observation.order.as_ref(), old.env.config.as_ref()), (None, None));
        let (obs, env) = described(60, 3.5);
        old.check_env(&obs, &env, Path::new("c")).unwrap();
        let (obs, env) = described(30, 3.5);
        let e = old.check_env(&obs, &env, Path::new("c")).unwrap_err().to_string();
        assert!(e.contains("raw observation width = Some(64)") && e.contains("Some(34)"), "{e}");
    }

    #[test]
    fn a_mismatched_env_is_named_with_both_values() {
        let (obs, env) = described(60, 3.5);
        let mut meta: CheckpointMeta = serde_json::from_str(BEFORE_ENV).unwrap();
        (meta.observation, meta.env) = (obs.clone(), env.clone());
        meta.check_env(&obs, &env, Path::new("c")).unwrap();
        let (o2, e2) = described(60, 5.0);
        let e = meta.check_env(&o2, &e2, Path::new("ck.safetensors")).unwrap_err().to_string();
        assert_eq!(
            e,
            "ck.safetensors: checkpoint written for env.nav.max_range = 3.5, but this run builds env.nav.max_range = 5.0"
        );
        let mut e3 = env.clone();
        e3.action_high = Some(vec![2.0, 1.0]);
        let e = meta.check_env(&obs, &e3, Path::new("c")).unwrap_err().to_string();
        assert!(e.contains("action bounds"), "{e}");
        // Scene and reward settings may differ.
        let mut e4 = env;
        e4.scene = Some(3);
        meta.check_env(&obs, &e4, Path::new("c")).unwrap();
    }
}
