//! The `[learner]` section: how often the learner publishes weights and writes
//! checkpoints, and how it ingests. Replay capacity, minimum size and the
//! samples-per-insert ratio live in `[replay]` (shared with `orchestrator train`).

use roam_config_core::check::{at_least, in_range};
use roam_config_core::{ConfigError, KeyPath, Validate};

/// Learner-role parameters with their defaults.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LearnerConfig {
    /// Publish the actor network every this many updates (1..=1000000).
    pub publish_every: u64,
    /// Write a checkpoint every this many updates (0 = only at the end / on shutdown).
    pub checkpoint_every: u64,
    /// Checkpoints kept in `<run dir>/checkpoints` (1..=1000; older ones are removed).
    pub keep_checkpoints: usize,
    /// Transition batches buffered between the ingest thread and the update loop (1..=65536).
    pub ingest_queue: usize,
    /// One learner.csv row per this many updates (1..).
    pub log_every: u64,
    /// Save the replay with every checkpoint (and the final one), so that a resume
    /// from any checkpoint continues with exactly the replay it had: each save
    /// writes only the transitions inserted since the previous one, in the
    /// background, to `checkpoints/replay/` (segments, and one manifest per
    /// checkpoint). About 4·(2·obs + act + 2) bytes per stored transition: 208 MB
    /// for a full 1,000,000-transition replay (24-dim state, 2-dim action).
    pub save_replay: bool,
}

impl Default for LearnerConfig {
    fn default() -> Self {
        LearnerConfig {
            publish_every: 50,
            checkpoint_every: 5000,
            keep_checkpoints: 3,
            ingest_queue: 4,
            log_every: 250,
            save_replay: true,
        }
    }
}

impl Validate for LearnerConfig {
    /// Range checks; the error names key, value and allowed range.
    fn validate(&self, at: &KeyPath) -> Result<(), ConfigError> {
        in_range(at, "publish_every", self.publish_every, 1, 1_000_000)?;
        in_range(at, "keep_checkpoints", self.keep_checkpoints, 1, 1000)?;
        in_range(at, "ingest_queue", self.ingest_queue, 1, 65536)?;
        at_least(at, "log_every", self.log_every, 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_pass_and_errors_name_the_key() {
        let at = KeyPath::new("learner");
        LearnerConfig::default().validate(&at).unwrap();
        let e = LearnerConfig { publish_every: 0, ..Default::default() }.validate(&at).unwrap_err();
        assert_eq!(e.to_string(), "`learner.publish_every` = 0; allowed: 1..=1000000");
    }
}
