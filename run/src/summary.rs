//! What a run's files say about it: the headline [`RunSummary`] (`up`'s last line)
//! and per-actor episode counts (a restarted actor continues its ε schedule from
//! them). Both read `episodes.csv` as typed rows.

use crate::csv_file::read_rows;
use crate::layout::RunDir;
use crate::rows::EpisodeRow;
use std::path::PathBuf;

/// The headline of a run (see [`RunDir::summary`]).
#[derive(Debug, Clone, PartialEq)]
pub struct RunSummary {
    pub env_steps: u64,
    pub episodes: u64,
    /// Successes over the last 50 episodes, 0..=1.
    pub success_rate_50: f64,
    pub checkpoint: Option<PathBuf>,
}

impl RunDir {
    /// Rows of `episodes.csv` reported by actor `id` (0 without a readable file):
    /// the episodes that id finished in the run, as far as the learner got them.
    pub fn episodes_of_actor(&self, id: u32) -> u64 {
        match read_rows::<EpisodeRow>(&self.episodes_csv_path()) {
            Ok(rows) => rows.iter().filter(|r| r.actor == id).count() as u64,
            Err(e) => {
                if self.episodes_csv_path().exists() {
                    tracing::warn!("counting actor {id}'s episodes: {e}");
                }
                0
            }
        }
    }

    /// Where the run stands, from its files: the last row of `episodes.csv` (env step,
    /// episode count, sliding-50 success rate) and `checkpoints/latest`. `None` when
    /// no episode has been written yet or the file is not one of the learner's.
    pub fn summary(&self) -> Option<RunSummary> {
        let rows = read_rows::<EpisodeRow>(&self.episodes_csv_path()).ok()?;
        let last = rows.last()?;
        Some(RunSummary {
            env_steps: last.env_step,
            episodes: last.episode,
            success_rate_50: last.success_rate_50,
            checkpoint: self.latest_checkpoint().ok().flatten().map(|(_, p)| p),
        })
    }
}

impl std::fmt::Display for RunSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} episodes (the last ended at env step {}), success {:.0} % over the last 50",
            self.episodes,
            self.env_steps,
            100.0 * self.success_rate_50
        )?;
        match &self.checkpoint {
            Some(p) => write!(f, ", final checkpoint {}", p.display()),
            None => write!(f, ", no checkpoint"),
        }
    }
}
