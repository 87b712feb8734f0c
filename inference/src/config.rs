//! The `[inference]` section: how the server batches.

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

impl InferenceConfig {
    /// Checks every key against its allowed range; the error names key, value and range.
    pub fn validate(&self) -> Result<(), crate::InferenceError> {
        let bad = |key: &str, v: String, range: &str| {
            Err(crate::InferenceError::Config(format!("inference.{key} = {v} is not in {range}")))
        };
        if !(1..=65536).contains(&self.max_batch_rows) {
            return bad("max_batch_rows", self.max_batch_rows.to_string(), "1..=65536");
        }
        if self.max_wait_us > 100_000 {
            return bad("max_wait_us", self.max_wait_us.to_string(), "0..=100000");
        }
        if !(1..=1000).contains(&self.idle_poll_ms) {
            return bad("idle_poll_ms", self.idle_poll_ms.to_string(), "1..=1000");
        }
        Ok(())
    }

    pub fn max_wait(&self) -> Duration {
        Duration::from_micros(self.max_wait_us)
    }

    pub fn idle_poll(&self) -> Duration {
        Duration::from_millis(self.idle_poll_ms)
    }
}
