//! The `[inference]` section: how the server batches, and its range checks.

use roam_config_core::check::in_range;
use roam_config_core::{ConfigError, KeyPath, Validate};
use std::time::Duration;

/// Dynamic-batching parameters (defaults suit 2–8 actors of 8–32 envs each).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InferenceConfig {
    /// Stop gathering once a batch holds this many observation rows (1..=65536).
    pub max_batch_rows: usize,
    /// Longest a gathered request waits for others to join its batch, in µs (0..=100000).
    /// The wait ends early once every actor seen in the last second has a request in.
    pub max_wait_us: u64,
    /// Idle poll interval while no request is waiting, in ms (1..=1000); bounds shutdown latency.
    pub idle_poll_ms: u64,
}

impl Default for InferenceConfig {
    fn default() -> Self {
        InferenceConfig { max_batch_rows: 256, max_wait_us: 500, idle_poll_ms: 20 }
    }
}

impl Validate for InferenceConfig {
    /// Checks every key against its allowed range; the error names key, value and range.
    fn validate(&self, at: &KeyPath) -> Result<(), ConfigError> {
        in_range(at, "max_batch_rows", self.max_batch_rows, 1, 65536)?;
        in_range(at, "max_wait_us", self.max_wait_us, 0, 100_000)?;
        in_range(at, "idle_poll_ms", self.idle_poll_ms, 1, 1000)
    }
}

impl InferenceConfig {
    pub fn max_wait(&self) -> Duration {
        Duration::from_micros(self.max_wait_us)
    }

    pub fn idle_poll(&self) -> Duration {
        Duration::from_millis(self.idle_poll_ms)
    }
}
