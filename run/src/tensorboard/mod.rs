//! TensorBoard event files in the run directory, written in pure Rust.
//!
//! An event file is a sequence of TFRecords ([`record`]: length, masked CRC32C of
//! the length, payload, masked CRC32C of the payload), each payload one
//! `tensorflow.Event` protocol buffer ([`event`], hand-encoded: the few fields a
//! scalar needs). [`RunEvents`] turns the rows the run writes to `episodes.csv`
//! and `learner.csv` into scalars, so `tensorboard --logdir runs/` shows every run
//! (`train`, `up`, each experiment's) side by side. Episode scalars are stepped by
//! the run's environment steps, learner scalars by its update count: on resume
//! [`truncate_events`] drops what lies past the checkpoint by the same counters
//! that cut the CSV files, so TensorBoard never shows a point twice.

mod crc32c;
mod event;
mod record;
mod run_events;
mod truncate;
mod writer;

pub use event::{Event, Scalar};
pub use record::read_events;
pub use run_events::RunEvents;
pub use truncate::truncate_events;
pub use writer::EventWriter;

/// The run directory's event file. TensorBoard reads every file whose name holds
/// `tfevents`; one fixed name per run keeps a resumed run in one file.
pub const EVENTS_FILE: &str = "events.out.tfevents.roam";

/// Tags of the episode scalars (step: the run's environment steps at the episode's end).
pub mod tags {
    pub const EPISODE_RETURN: &str = "episode/return";
    pub const EPISODE_LENGTH: &str = "episode/length";
    pub const SUCCESS_RATE_50: &str = "episode/success_rate_50";
    /// Tags of the learner scalars (step: updates done).
    pub const CRITIC_LOSS: &str = "learner/critic_loss";
    pub const ACTOR_LOSS: &str = "learner/actor_loss";
    pub const Q_MEAN: &str = "learner/q_mean";
    pub const UPDATES_PER_S: &str = "learner/updates_per_s";
    pub const ENV_STEPS_PER_S: &str = "learner/env_steps_per_s";
    pub const POLICY_LAG: &str = "learner/policy_lag";
    pub const REPLAY_SIZE: &str = "learner/replay_size";
    pub const ENV_STEPS: &str = "learner/env_steps";
    /// The prefix every episode tag has (how a resume tells the two kinds apart).
    pub const EPISODE_PREFIX: &str = "episode/";
}
