//! `[run]`: what one training run is (name, seed, length, evaluation cadence), read
//! by `orchestrator train`, the experiments and the service roles.

use roam_config_core::check::at_least;
use roam_config_core::{ConfigError, KeyPath, Validate};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Run directory name under `runs/` ("" = the UTC start time).
    pub name: String,
    pub seed: u64,
    /// Environment steps to train for.
    pub steps: u64,
    /// Stop after this many training episodes (0: only `steps` bounds the run).
    #[serde(default)]
    pub episodes: u64,
    /// Uniformly random actions for this many first steps.
    pub random_steps: u64,
    /// Deterministic evaluation every this many env steps (0 = only at the end).
    pub eval_every: u64,
    pub eval_episodes: usize,
    /// One learner.csv row per this many updates (`train`).
    pub learner_log_every: u64,
    /// Save a checkpoint at the end (`train`).
    pub checkpoint: bool,
}

impl Validate for RunConfig {
    fn validate(&self, at: &KeyPath) -> Result<(), ConfigError> {
        at_least(at, "steps", self.steps, 1)?;
        at_least(at, "eval_episodes", self.eval_episodes, 1)?;
        at_least(at, "learner_log_every", self.learner_log_every, 1)
    }
}
