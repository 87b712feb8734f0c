//! roam's TOML configuration: the composite [`Config`] of every section, the
//! embedded default (`config/default.toml`), and loading in one pass: default ←
//! `--config FILE` ← each `--set k=v` (`roam_config_core::Layers`), then each section
//! typed and checked by the crate that owns it.
//!
//! The default file is complete and doubles as the schema: a key that is not in it
//! is an error that suggests the nearest valid key; a renamed or removed key is an
//! error that says so ([`rules`]). Every error is a [`ConfigError`] naming the file
//! or `--set` the value came from, the key path, the value and what is allowed.
//!
//! Who owns what: `[algo]`, `[network]`, `[replay]` — `roam_rl::config`; `[env.nav]`,
//! `[env.tracking]` — `roam_sim`; `[transport]` — `roam_proto`; `[inference]`,
//! `[tls]` — `roam_proto::transport::tls`; `[learner]`, `[actor]` — the role crates; `[run]`, `[env]`, `[metrics]`,
//! `[auth]`, `[up]` — this crate. To add a section: a field here, the section with
//! every key in `default.toml`, and a `Validate` impl in the owning crate.

mod env;
mod handoff;
pub mod rules;
mod run;
mod service;

pub use env::{EnvConfig, EnvKind};
pub use roam_config_core::{ConfigError, KeyPath, Origin, Validate};
pub use roam_rl::config::{AlgoConfig, AlgoKind, NetworkConfig, ReplayConfig};
pub use run::RunConfig;
pub use service::{AuthConfig, MetricsConfig, UpConfig};

use roam_config_core::{Layers, Problem};
use serde::{Deserialize, Serialize};
use std::path::Path;

pub const DEFAULT_TOML: &str = include_str!("../default.toml");

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub run: RunConfig,
    pub env: EnvConfig,
    pub algo: AlgoConfig,
    pub network: NetworkConfig,
    pub replay: ReplayConfig,
    /// `[transport]`: which transport carries each link and where (roam-proto).
    pub transport: roam_proto::transport::TransportConfig,
    /// `[inference]`: the inference server's dynamic batching (roam-inference).
    pub inference: roam_inference::InferenceConfig,
    /// `[learner]`: publish / checkpoint cadence and ingest (roam-learner).
    pub learner: roam_learner::LearnerConfig,
    /// `[actor]`: envs per actor, exploration noise, push batch (roam-actor).
    pub actor: roam_actor::ActorConfig,
    /// `[metrics]`: where each role and the orchestrator serve `/metrics`.
    pub metrics: MetricsConfig,
    /// `[up]`: `orchestrator up` (actor count, restarts, stop timeout).
    pub up: UpConfig,
    /// `[auth]`: where the run's shared bearer token comes from.
    pub auth: AuthConfig,
    /// `[tls]`: TLS on every gRPC link and optionally the metrics server (roam-proto).
    pub tls: roam_proto::transport::TlsConfig,
}

impl Config {
    /// Default ← `file` ← each `--set`, then typed and validated.
    pub fn load(file: Option<&Path>, sets: &[String]) -> Result<Self, ConfigError> {
        let mut layers = Layers::new(DEFAULT_TOML, rules::rules())?;
        if let Some(path) = file {
            layers.add_file(path)?;
        }
        for s in sets {
            layers.add_set(s)?;
        }
        let mut cfg = Self::typed(&layers)?;
        cfg.propagate();
        cfg.validate().map_err(|e| layers.attribute(e))?;
        Ok(cfg)
    }

    /// Each section deserialized on its own, so serde's errors name the section.
    fn typed(l: &Layers) -> Result<Self, ConfigError> {
        let at = KeyPath::new;
        Ok(Config {
            run: l.section(&at("run"))?,
            env: l.section(&at("env"))?,
            algo: l.section(&at("algo"))?,
            network: l.section(&at("network"))?,
            replay: l.section(&at("replay"))?,
            transport: l.section(&at("transport"))?,
            inference: l.section(&at("inference"))?,
            learner: l.section(&at("learner"))?,
            actor: l.section(&at("actor"))?,
            metrics: l.section(&at("metrics"))?,
            up: l.section(&at("up"))?,
            auth: l.section(&at("auth"))?,
            tls: l.section(&at("tls"))?,
        })
    }

    /// Copies `[network]` and `algo.threads` into every algorithm's struct, and
    /// `env.scene` into the navigation config.
    fn propagate(&mut self) {
        self.env.nav.scene = self.env.scene;
        self.algo.propagate(&self.network);
    }

    /// Every section checked by its owner at its key path, then the checks that
    /// span sections.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let at = KeyPath::new;
        self.run.validate(&at("run"))?;
        self.env.validate(&at("env"))?;
        self.algo.validate(&at("algo"))?;
        self.network.validate(&at("network"))?;
        self.replay.validate(&at("replay"))?;
        self.transport.validate(&at("transport"))?;
        self.inference.validate(&at("inference"))?;
        self.learner.validate(&at("learner"))?;
        self.actor.validate(&at("actor"))?;
        self.metrics.validate(&at("metrics"))?;
        self.up.validate(&at("up"))?;
        self.auth.validate(&at("auth"))?;
        self.tls.validate(&at("tls"))?;
        let allowed =
            format!("<= run.steps = {} (the run would end before its first update)", self.run.steps);
        roam_config_core::check::ensure(
            self.replay.min_size as u64 <= self.run.steps,
            &at("replay"),
            "min_size",
            self.replay.min_size,
            &allowed,
        )?;
        // An shm transitions frame has MAX_EPISODES_PER_BATCH episode slots, and one
        // step of K envs can end K episodes (gRPC takes max(16, K) per batch).
        let slots = roam_proto::shm::MAX_EPISODES_PER_BATCH;
        let shm_transitions = self.transport.kind_for(roam_proto::transport::Link::Transitions)
            == roam_proto::transport::TransportKind::Shm;
        roam_config_core::check::ensure(
            !shm_transitions || self.actor.envs <= slots,
            &at("actor"),
            "envs",
            self.actor.envs,
            &format!(
                "<= {slots} when transitions go over shared memory (a frame carries {slots} episode \
                 reports, and one step of K envs can end K episodes); use transport.transitions = \"grpc\" \
                 for more envs per actor"
            ),
        )?;
        let top = self.metrics.actor_base_port as usize + self.up.actors;
        let allowed = format!("base + up.actors ({}) <= 65535", self.up.actors);
        roam_config_core::check::ensure(
            top <= 65535,
            &at("metrics"),
            "actor_base_port",
            self.metrics.actor_base_port,
            &allowed,
        )
    }

    /// Beams the laser reduction pools (see [`EnvConfig::laser_beams`]).
    pub fn laser_beams(&self) -> usize {
        self.env.laser_beams()
    }

    /// Numbers the laser is reduced to (see [`EnvConfig::laser_bins`]).
    pub fn laser_bins(&self) -> usize {
        self.env.laser_bins()
    }

    pub fn rate_limiter(&self) -> roam_rl::rate_limiter::RateLimiterConfig {
        self.replay.rate_limiter()
    }

    /// The resolved configuration as TOML (written to the run directory). The copies
    /// [`Config::propagate`] made into the algorithm structs are left out, so the file
    /// loads again with [`Config::load`] (the roles of `up` read it back).
    pub fn to_toml(&self) -> Result<String, ConfigError> {
        let syntax = |e: &dyn std::fmt::Display| ConfigError::new(Problem::Syntax { message: e.to_string() });
        let mut table = toml::Table::try_from(self).map_err(|e| syntax(&e))?;
        if let Some(toml::Value::Table(algo)) = table.get_mut("algo") {
            for kind in [AlgoKind::Td3, AlgoKind::Ddpg, AlgoKind::Ddqn] {
                if let Some(toml::Value::Table(t)) = algo.get_mut(kind.as_str()) {
                    for (key, _) in roam_rl::config::SET_ELSEWHERE {
                        t.remove(key);
                    }
                }
            }
        }
        toml::to_string(&table).map_err(|e| syntax(&e))
    }
}

#[cfg(test)]
mod tests;
