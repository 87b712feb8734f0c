//! The navigation reward, eq. 19 of the paper:
//!
//! ```text
//! reward = R_s                         on success (within the goal radius)
//!          R_m · ‖P_now − P_goal‖₂      after every other move (R_m < 0: a penalty
//!                                       growing with the distance still to go)
//!          R_f                         on failure (collision)
//! ```
//!
//! A timeout step is, by [`TimeoutMode`], either an ordinary move (the episode is
//! truncated and bootstraps: roam's alternative) or a failure rewarded `R_f` (the
//! paper's finite horizon: "regardless of success or failure, the task ends in a
//! determined amount of time", and `R_f` is "the penalty after the robot fails to
//! navigate"). The optional `progress_weight · (d_prev − d_now)` term is roam's only shaping
//! addition; it is 0 by default, so the default reward is exactly the paper's.

/// Constants of eq. 19 (see `NavConfig` for the defaults and why).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewardConfig {
    /// `R_s`.
    pub success: f64,
    /// `R_m` (negative).
    pub move_penalty: f64,
    /// `R_f`.
    pub failure: f64,
    /// Optional shaping: reward per metre of progress toward the goal (0 = off).
    pub progress_weight: f64,
}

/// What the step that hits `max_steps` is (`env.nav.timeout`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TimeoutMode {
    /// Not terminal: the transition bootstraps from `s'`; rewarded as a move.
    #[default]
    Truncate,
    /// Terminal: a failed navigation, rewarded `R_f`.
    Fail,
}

impl TimeoutMode {
    /// The reward case of the timeout step.
    pub fn event(self) -> StepEvent {
        match self {
            TimeoutMode::Truncate => StepEvent::Move,
            TimeoutMode::Fail => StepEvent::Collision,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            TimeoutMode::Truncate => "truncate",
            TimeoutMode::Fail => "fail",
        }
    }
}

/// What happened in the step being rewarded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepEvent {
    Success,
    /// A collision, or a timeout read as a failure (`TimeoutMode::Fail`): `R_f`.
    Collision,
    /// Any other move, including the one that hits the step limit.
    Move,
}

/// Eq. 19 (plus the optional progress term on moves).
pub fn reward(cfg: &RewardConfig, event: StepEvent, dist_now: f64, dist_prev: f64) -> f64 {
    match event {
        StepEvent::Success => cfg.success,
        StepEvent::Collision => cfg.failure,
        StepEvent::Move => cfg.move_penalty * dist_now + cfg.progress_weight * (dist_prev - dist_now),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq19_cases() {
        let c = RewardConfig { success: 100.0, move_penalty: -0.1, failure: -100.0, progress_weight: 0.0 };
        assert_eq!(reward(&c, StepEvent::Success, 0.2, 0.3), 100.0);
        assert_eq!(reward(&c, StepEvent::Collision, 2.0, 2.1), -100.0);
        assert!((reward(&c, StepEvent::Move, 2.5, 2.6) + 0.25).abs() < 1e-12);
        let shaped = RewardConfig { progress_weight: 10.0, ..c };
        assert!((reward(&shaped, StepEvent::Move, 2.5, 2.6) - (-0.25 + 1.0)).abs() < 1e-12);
    }
}
