//! `[env]` of roam's configuration, loaded the way `roam_config::Config::load`
//! loads it — the embedded `config/default.toml` ← a file ← one `--set` per
//! keyword, through `roam_config_core::Layers` (schema check, nearest-key
//! suggestions, the origin of every value) — but for this one section, so the
//! extension module does not link the service crates (`roam-config` pulls in the
//! transports, the learner and the actor). [`EnvSection`] is `roam_config::EnvConfig`
//! field for field; the `[env.nav]` / `[env.tracking]` structs and their
//! validation are `roam_sim`'s own. A test checks that both loaders agree.

use roam_config_core::check::{ensure, in_range};
use roam_config_core::{ConfigError, KeyPath, Layers, Origin, Problem, Rules, Validate};
use roam_rl::nmf::NmfConfig;
use roam_rl::reducer::ReductionKind;
use roam_sim::nav::NavConfig;
use roam_sim::tracking::TrackingConfig;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// roam's embedded default configuration (the `[env]` part is the schema here).
pub const DEFAULT_TOML: &str = include_str!("../../config/default.toml");

/// Which simulator (`env.kind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EnvKind {
    Pendulum,
    Nav,
    Tracking,
}

impl EnvKind {
    pub fn as_str(self) -> &'static str {
        match self {
            EnvKind::Pendulum => "pendulum",
            EnvKind::Nav => "nav",
            EnvKind::Tracking => "tracking",
        }
    }
}

/// `[env]`: `roam_config::EnvConfig`'s fields and rules.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvSection {
    pub kind: EnvKind,
    pub scene: u32,
    pub laser_bins: usize,
    pub laser_beams: usize,
    #[serde(default)]
    pub reduction: ReductionKind,
    #[serde(default)]
    pub nmf: NmfConfig,
    #[serde(default)]
    pub nav: NavConfig,
    #[serde(default)]
    pub tracking: TrackingConfig,
}

impl EnvSection {
    /// Default ← `file`'s `[env]` ← each `--set`, typed (`env.scene` copied into
    /// `env.nav.scene`, as the full configuration does) and validated.
    pub fn load(file: Option<&Path>, sets: &[String]) -> Result<EnvSection, ConfigError> {
        let mut layers = Layers::new(&env_only(DEFAULT_TOML, &Origin::Default)?, rules())?;
        if let Some(path) = file {
            let origin = Origin::File(path.to_path_buf());
            let text = std::fs::read_to_string(path).map_err(|e| {
                ConfigError::new(Problem::Unreadable { message: format!("cannot read the file: {e}") })
                    .with_origin(origin.clone())
            })?;
            let table: toml::Table =
                toml::from_str(&env_only(&text, &origin)?).expect("re-serialised TOML parses");
            layers.add(table, origin)?;
        }
        for s in sets {
            layers.add_set(s)?;
        }
        let mut env: EnvSection = layers.section(&KeyPath::new("env"))?;
        env.nav.scene = env.scene;
        env.validate(&KeyPath::new("env")).map_err(|e| layers.attribute(e))?;
        Ok(env)
    }

    /// Beams the laser reduction pools (`roam_config::EnvConfig::laser_beams`).
    pub fn laser_beams(&self) -> usize {
        if self.laser_beams == 0 && self.kind == EnvKind::Nav { self.nav.beams } else { self.laser_beams }
    }

    /// Bins the laser is min-pooled into (`roam_config::EnvConfig::laser_bins`).
    pub fn laser_bins(&self) -> usize {
        if self.kind != EnvKind::Nav && self.laser_beams == 0 { 0 } else { self.laser_bins }
    }
}

impl Validate for EnvSection {
    fn validate(&self, at: &KeyPath) -> Result<(), ConfigError> {
        in_range(at, "scene", self.scene, 1, 4)?;
        match self.kind {
            EnvKind::Nav => Validate::validate(&self.nav, &at.join("nav"))?,
            EnvKind::Tracking => Validate::validate(&self.tracking, &at.join("tracking"))?,
            EnvKind::Pendulum => {}
        }
        let beams = self.laser_beams();
        let allowed = format!("<= the laser beams ({beams}: env.laser_beams, or env.nav.beams when 0)");
        ensure(self.laser_bins() <= beams, at, "laser_bins", self.laser_bins, &allowed)?;
        let nav = self.kind == EnvKind::Nav;
        roam_rl::reducer::validate_keys(at, self.reduction, nav, self.laser_bins, &self.nmf)
    }
}

/// The schema rules of `roam_config::rules` that concern `[env]`: the simulator
/// sections' keys are checked by their serde types.
fn rules() -> Rules {
    Rules { open: vec!["env.nav".into(), "env.tracking".into()], keys: Vec::new() }
}

/// `text` (a whole configuration) reduced to its `[env]` table, as TOML.
fn env_only(text: &str, origin: &Origin) -> Result<String, ConfigError> {
    let syntax = |message: String| ConfigError::new(Problem::Syntax { message }).with_origin(origin.clone());
    let mut table: toml::Table = toml::from_str(text).map_err(|e| syntax(e.message().to_string()))?;
    let mut out = toml::Table::new();
    if let Some(env) = table.remove("env") {
        out.insert("env".into(), env);
    }
    toml::to_string(&out).map_err(|e| syntax(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// This loader and `roam_config::Config::load` give the same `[env]` for the
    /// same overrides and refuse the same bad ones with the same message.
    #[test]
    fn agrees_with_roam_config() {
        let cases: [&[&str]; 6] = [
            &[],
            &["env.kind=nav", "env.nav.beams=20", "env.scene=1", "env.laser_bins=10"],
            &["env.kind=tracking", "env.tracking.episode_time=2.0"],
            &["env.kind=pendulum"],
            &["env.kind=nav", "env.nav.reward_success=50.0", "env.nav.progress_weight=0.0"],
            &["env.kind=nav", "env.laser_bins=0"],
        ];
        for sets in cases {
            let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
            let ours = EnvSection::load(None, &sets).unwrap();
            let theirs = roam_config::Config::load(None, &sets).unwrap().env;
            assert_eq!(toml::to_string(&ours).unwrap(), toml::to_string(&theirs).unwrap(), "{sets:?}");
            assert_eq!((ours.laser_bins(), ours.laser_beams()), (theirs.laser_bins(), theirs.laser_beams()));
        }
        for bad in
            ["env.nav.beams=0", "env.scene=7", "env.nav.beems=3", "env.laser_bins=61", "env.nav.dt=\"x\""]
        {
            let sets = vec![bad.to_string()];
            let ours = EnvSection::load(None, &sets).unwrap_err().to_string();
            let theirs = roam_config::Config::load(None, &sets).unwrap_err().to_string();
            assert_eq!(ours, theirs, "{bad}");
        }
    }
}
