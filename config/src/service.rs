//! The service-wide sections no role crate owns: `[metrics]` (where each role and
//! `up` serve `/metrics`), `[auth]` (where the run's bearer token comes from) and
//! `[up]` (the process supervisor of `orchestrator up`).

use roam_config_core::check::{at_least, ensure, in_range, socket_addr};
use roam_config_core::{ConfigError, KeyPath, Validate};
use serde::{Deserialize, Serialize};

/// `[metrics]`: HTTP addresses of `/metrics`, `/healthz`, `/status`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetricsConfig {
    /// The orchestrator's aggregate endpoint.
    pub addr: String,
    pub learner_addr: String,
    pub inference_addr: String,
    /// Actor i serves on 127.0.0.1:(actor_base_port + i).
    pub actor_base_port: u16,
    /// A role's `/healthz` fails once its main loop's heartbeat is older than this, ms.
    pub heartbeat_timeout_ms: u64,
}

/// `[auth]`: the shared bearer token of a run — required by every gRPC link and by
/// `/metrics` and `/status` (never `/healthz`) of every role and of `up`, sent by
/// every client and by `up`'s scrapes. Read from the environment variable
/// `token_env`, else from the file named by the variable `token_file_env` (a mounted
/// Kubernetes Secret); neither set = no authentication. Never in a config file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AuthConfig {
    /// Variable holding the token itself ("" = do not look).
    pub token_env: String,
    /// Variable holding the path of a file with the token ("" = do not look).
    pub token_file_env: String,
}

/// `[up]`: the process supervisor of `orchestrator up`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UpConfig {
    /// Actor processes (ids 0..actors-1); also the actor-id limit of learner and inference.
    pub actors: usize,
    /// First restart delay of a crashed child, ms (doubles up to `restart_max_ms`).
    pub restart_backoff_ms: u64,
    pub restart_max_ms: u64,
    /// How long a child gets after SIGTERM before SIGKILL, ms.
    pub stop_timeout_ms: u64,
    /// How long a starting child may take to answer `/healthz` with 200, ms.
    pub health_timeout_ms: u64,
    /// Interval of the progress summary line, ms.
    pub progress_every_ms: u64,
    /// The progress watchdog: the run fails when the env steps or the learner's
    /// updates stay still this long, ms (0 = no watchdog). See `config/default.toml`
    /// for why the default is what it is.
    pub watchdog_ms: u64,
    /// Interval of the liveness probe of each running child's `/healthz`, ms (each
    /// probe may take as long).
    pub liveness_every_ms: u64,
    /// Consecutive failed liveness probes after which a child is killed and restarted.
    pub liveness_failures: u32,
}

impl AuthConfig {
    /// The run's token from the process environment (see [`AuthConfig`]); a variable
    /// that is set but holds no usable token is an error naming the variable.
    pub fn token(&self) -> Result<Option<roam_telemetry::Token>, ConfigError> {
        roam_telemetry::Token::from_vars(&self.token_env, &self.token_file_env, |k| std::env::var(k).ok())
            .map_err(|e| {
                let value =
                    format!("token_env = {:?}, token_file_env = {:?}", self.token_env, self.token_file_env);
                ConfigError::invalid(
                    KeyPath::new("auth"),
                    value,
                    format!("variables naming a usable token: {e}"),
                )
            })
    }
}

impl Validate for MetricsConfig {
    fn validate(&self, at: &KeyPath) -> Result<(), ConfigError> {
        socket_addr(at, "addr", &self.addr)?;
        socket_addr(at, "learner_addr", &self.learner_addr)?;
        socket_addr(at, "inference_addr", &self.inference_addr)?;
        in_range(at, "heartbeat_timeout_ms", self.heartbeat_timeout_ms, 100, 3_600_000)
    }
}

impl Validate for AuthConfig {
    /// Any variable name is allowed ("" = do not look); nothing to check.
    fn validate(&self, _at: &KeyPath) -> Result<(), ConfigError> {
        Ok(())
    }
}

impl Validate for UpConfig {
    fn validate(&self, at: &KeyPath) -> Result<(), ConfigError> {
        in_range(at, "actors", self.actors, 1, 256)?;
        at_least(at, "restart_backoff_ms", self.restart_backoff_ms, 1)?;
        let allowed = format!(">= up.restart_backoff_ms = {}", self.restart_backoff_ms);
        ensure(
            self.restart_max_ms >= self.restart_backoff_ms,
            at,
            "restart_max_ms",
            self.restart_max_ms,
            &allowed,
        )?;
        at_least(at, "stop_timeout_ms", self.stop_timeout_ms, 1)?;
        at_least(at, "health_timeout_ms", self.health_timeout_ms, 1)?;
        at_least(at, "progress_every_ms", self.progress_every_ms, 100)?;
        ensure(
            self.watchdog_ms == 0 || self.watchdog_ms >= 1000,
            at,
            "watchdog_ms",
            self.watchdog_ms,
            "0 (off) or >= 1000",
        )?;
        in_range(at, "liveness_every_ms", self.liveness_every_ms, 100, 600_000)?;
        in_range(at, "liveness_failures", self.liveness_failures, 1, 1000)
    }
}
