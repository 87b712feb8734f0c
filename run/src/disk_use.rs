//! How much a run directory will hold, estimated at the start from the
//! configuration, so that a run that cannot fit on its filesystem is refused before
//! it trains for hours and then fails writing a checkpoint.
//!
//! What grows there: `learner.keep_checkpoints` checkpoints, plus one more being
//! written (atomic writes go through a temp file); the replay snapshot with its temp
//! copy while it is rewritten; the CSV files and role logs, given a fixed allowance.

/// Room kept for `episodes.csv`, `learner.csv`, `eval.csv` and `logs/`.
pub const LOG_ALLOWANCE_BYTES: u64 = 256 << 20;

/// What the estimate is made of, for an error that names the part that does not fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DiskUse {
    pub checkpoints: u64,
    pub replay: u64,
    pub logs: u64,
}

impl DiskUse {
    /// `keep` checkpoints of `checkpoint_bytes` (+1 being written) and, when
    /// `save_replay`, a replay snapshot of `replay_bytes` (+ its temp copy).
    pub fn estimate(checkpoint_bytes: u64, keep: usize, replay_bytes: u64, save_replay: bool) -> Self {
        DiskUse {
            checkpoints: checkpoint_bytes.saturating_mul(keep as u64 + 1),
            replay: if save_replay { replay_bytes.saturating_mul(2) } else { 0 },
            logs: LOG_ALLOWANCE_BYTES,
        }
    }

    pub fn total(&self) -> u64 {
        self.checkpoints.saturating_add(self.replay).saturating_add(self.logs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checkpoints_replay_and_logs_add_up() {
        let d = DiskUse::estimate(1000, 3, 50, true);
        assert_eq!((d.checkpoints, d.replay, d.logs), (4000, 100, LOG_ALLOWANCE_BYTES));
        assert_eq!(d.total(), 4100 + LOG_ALLOWANCE_BYTES);
        assert_eq!(DiskUse::estimate(1000, 3, 50, false).replay, 0);
        assert_eq!(DiskUse::estimate(u64::MAX, 3, u64::MAX, true).total(), u64::MAX);
    }
}
