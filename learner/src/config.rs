//! The `[learner]` section: how often the learner publishes weights and writes
//! checkpoints, and how it ingests. Replay capacity, minimum size and the
//! samples-per-insert ratio live in `[replay]` (shared with `orchestrator train`).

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
    /// Ingest threads pulling from the transition source (1..=16).
    pub ingest_threads: usize,
    /// One learner.csv row per this many updates (1..).
    pub log_every: u64,
    /// Write the replay's transitions beside the final checkpoint (the run finished
    /// or was stopped by a signal) as `checkpoints/replay.safetensors`, so that
    /// `--resume` from that checkpoint continues with the same data and the same
    /// update-to-data ratio. About 4·(2·obs + act + 2) bytes per stored transition:
    /// 62 MB for the default run's 300,000 (24-dim state, 2-dim action).
    pub save_replay: bool,
    /// With `save_replay`, also write the replay at the first checkpoint after every
    /// this many milliseconds (0 = only with the final checkpoint), from a copy in a
    /// background thread, so that a learner killed before its final checkpoint
    /// (kill -9, a lost node, an OOM kill) resumes missing at most this much data.
    /// Each save copies the replay once in memory and writes it whole.
    pub replay_save_every_ms: u64,
}

impl Default for LearnerConfig {
    fn default() -> Self {
        LearnerConfig {
            publish_every: 50,
            checkpoint_every: 5000,
            keep_checkpoints: 3,
            ingest_queue: 4,
            ingest_threads: 1,
            log_every: 250,
            save_replay: true,
            replay_save_every_ms: 600_000,
        }
    }
}

impl LearnerConfig {
    /// Range checks; the error names key, value and allowed range.
    pub fn validate(&self) -> Result<(), String> {
        if !(1..=1_000_000).contains(&self.publish_every) {
            return Err(format!("learner.publish_every = {} is not in 1..=1000000", self.publish_every));
        }
        if !(1..=1000).contains(&self.keep_checkpoints) {
            return Err(format!("learner.keep_checkpoints = {} is not in 1..=1000", self.keep_checkpoints));
        }
        if !(1..=65536).contains(&self.ingest_queue) {
            return Err(format!("learner.ingest_queue = {} is not in 1..=65536", self.ingest_queue));
        }
        if !(1..=16).contains(&self.ingest_threads) {
            return Err(format!("learner.ingest_threads = {} is not in 1..=16", self.ingest_threads));
        }
        if self.log_every == 0 {
            return Err("learner.log_every = 0 must be >= 1".into());
        }
        Ok(())
    }
}
