//! The learner role: ingests transitions into the replay, runs TD3 (or DDPG)
//! continuously, publishes versioned weights and writes checkpoints.

pub mod config;
pub use config::LearnerConfig;
