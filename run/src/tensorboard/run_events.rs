//! [`RunEvents`]: the run's TensorBoard scalars, made from the same rows the run
//! writes to `episodes.csv` and `learner.csv` (so the two always agree), plus the
//! two figures no CSV column holds: environment steps per second (between two
//! learner rows of this process, by the events' own wall times) and the policy lag
//! the learner measured.

use std::path::Path;

use super::tags;
use super::writer::{EventWriter, now};
use crate::csv_file::OpenMode;
use crate::error::RunDirError;
use crate::rows::{EpisodeRow, LearnerRow};

/// The event file of one run, fed row by row.
#[derive(Debug)]
pub struct RunEvents {
    writer: EventWriter,
    /// The wall time and `env_step` of this process's previous learner event.
    last_learner: Option<(f64, u64)>,
}

impl RunEvents {
    pub fn open(path: &Path, mode: OpenMode) -> Result<Self, RunDirError> {
        Ok(Self { writer: EventWriter::open(path, mode)?, last_learner: None })
    }

    pub fn path(&self) -> &Path {
        self.writer.path()
    }

    /// The episode's scalars at step `env_step`.
    pub fn episode(&mut self, row: &EpisodeRow) -> Result<(), RunDirError> {
        self.writer.scalars(
            row.env_step,
            &[
                (tags::EPISODE_RETURN, row.episode_return),
                (tags::EPISODE_LENGTH, f64::from(row.length)),
                (tags::SUCCESS_RATE_50, row.success_rate_50),
            ],
        )
    }

    /// The logging interval's scalars at step `updates`; `policy_lag`: versions
    /// between the newest published policy and the one that produced the newest
    /// data (`train`: 0, its policy is always the newest).
    pub fn learner(&mut self, row: &LearnerRow, policy_lag: f64) -> Result<(), RunDirError> {
        let wall = now();
        let mut s = Vec::with_capacity(9);
        s.push((tags::CRITIC_LOSS, row.critic_loss));
        if let Some(a) = row.actor_loss {
            s.push((tags::ACTOR_LOSS, a));
        }
        s.push((tags::Q_MEAN, row.q_mean));
        s.push((tags::UPDATES_PER_S, row.updates_per_s));
        if let Some((t, steps)) = self.last_learner
            && wall > t
            && row.env_step >= steps
        {
            s.push((tags::ENV_STEPS_PER_S, (row.env_step - steps) as f64 / (wall - t)));
        }
        s.push((tags::POLICY_LAG, policy_lag));
        s.push((tags::REPLAY_SIZE, row.replay_size as f64));
        s.push((tags::ENV_STEPS, row.env_step as f64));
        self.last_learner = Some((wall, row.env_step));
        self.writer.scalars_at(wall, row.updates, &s)
    }

    pub fn flush(&mut self) -> Result<(), RunDirError> {
        self.writer.flush()
    }
}
