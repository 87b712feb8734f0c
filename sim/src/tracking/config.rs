//! Configuration of the trajectory-tracking environment (TOML section `[env]` of a
//! tracking run; every field has a documented default).
//!
//! ```toml
//! control_period = 0.1
//! [trajectory]
//! kind = "circle"
//! radius = 3.0
//! [disturbance]
//! constant = [2.0, 0.0, 0.0]
//! ```
//!
//! Unknown keys are rejected by serde; [`TrackingConfig::validate`] rejects values
//! out of range with the key, the value and the allowed range.

use super::disturbance::Disturbance;
use super::dynamics::RobotParams;
use super::error::{TrackingError, finite, non_negative, positive};
use super::los::LosConfig;
use super::reward::RewardConfig;
use super::trajectory::Trajectory;
use super::wheels::WheelGeometry;
use serde::{Deserialize, Serialize};

/// Where an episode starts, relative to the reference at `t = 0`, in its path
/// frame (along = reference heading, cross = to its left).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StartConfig {
    /// Along-track offset \[m\] (negative: behind the reference).
    pub along: f64,
    /// Cross-track offset \[m\] (negative: right of the path, outside a CCW circle).
    pub cross: f64,
    /// Heading offset from the reference heading \[rad\].
    pub heading: f64,
    /// Initial surge speed \[m/s\].
    pub speed: f64,
    /// Uniform noise `±position_noise` \[m\] added to each of along and cross.
    pub position_noise: f64,
    /// Uniform noise `±heading_noise` \[rad\] added to the heading.
    pub heading_noise: f64,
}

impl Default for StartConfig {
    /// At rest, 0.5 m outside the circle, with a little seeded noise so a learner
    /// sees varied starts.
    fn default() -> Self {
        Self { along: 0.0, cross: -0.5, heading: 0.0, speed: 0.0, position_noise: 0.1, heading_noise: 0.1 }
    }
}

impl StartConfig {
    pub fn validate(&self, prefix: &str) -> Result<(), TrackingError> {
        finite(&format!("{prefix}.along"), self.along)?;
        finite(&format!("{prefix}.cross"), self.cross)?;
        finite(&format!("{prefix}.heading"), self.heading)?;
        finite(&format!("{prefix}.speed"), self.speed)?;
        non_negative(&format!("{prefix}.position_noise"), self.position_noise)?;
        non_negative(&format!("{prefix}.heading_noise"), self.heading_noise)
    }
}

/// Everything that defines a tracking episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackingConfig {
    /// Control period `Δt` \[s\]: one `Env::step` (the navigation robot's 0.1 s).
    pub control_period: f64,
    /// RK4 sub-steps per control period (1..=1000); 10 gives 10 ms steps, well inside
    /// RK4's stability limit for the stiffest mode (sway, `m / d_v` = 0.1 s).
    pub substeps: u32,
    /// Episode length \[s\]; the episode is truncated after `round(episode_time / Δt)` steps.
    pub episode_time: f64,
    /// The episode terminates (a failure) when `‖p_ref − p‖` exceeds this \[m\];
    /// `inf` disables it.
    pub max_position_error: f64,
    /// Observation scale of `x_e`, `y_e` \[m\].
    pub position_scale: f64,
    pub robot: RobotParams,
    pub wheels: WheelGeometry,
    pub trajectory: Trajectory,
    pub guidance: LosConfig,
    pub disturbance: Disturbance,
    pub reward: RewardConfig,
    pub start: StartConfig,
}

impl Default for TrackingConfig {
    fn default() -> Self {
        Self {
            control_period: 0.1,
            substeps: 10,
            episode_time: 60.0,
            max_position_error: 3.0,
            position_scale: 1.0,
            robot: RobotParams::default(),
            wheels: WheelGeometry::default(),
            trajectory: Trajectory::default(),
            guidance: LosConfig::default(),
            disturbance: Disturbance::default(),
            reward: RewardConfig::default(),
            start: StartConfig::default(),
        }
    }
}

impl TrackingConfig {
    /// Checks every value; the error names the key (`robot.mass`, `trajectory.radius`, …).
    pub fn validate(&self) -> Result<(), TrackingError> {
        positive("control_period", self.control_period)?;
        if !(1..=1000).contains(&self.substeps) {
            return Err(TrackingError::invalid("substeps", self.substeps, "an integer in 1..=1000"));
        }
        positive("episode_time", self.episode_time)?;
        if self.episode_time / self.control_period < 1.0 || self.episode_time / self.control_period > 1e8 {
            return Err(TrackingError::invalid(
                "episode_time",
                self.episode_time,
                format!("between control_period ({}) and 1e8 control periods", self.control_period),
            ));
        }
        if self.max_position_error.is_nan() || self.max_position_error <= 0.0 {
            return Err(TrackingError::invalid(
                "max_position_error",
                self.max_position_error,
                "> 0 (inf disables)",
            ));
        }
        positive("position_scale", self.position_scale)?;
        self.robot.validate("robot")?;
        self.wheels.validate("wheels")?;
        self.trajectory.validate("trajectory")?;
        self.guidance.validate("guidance")?;
        self.disturbance.validate("disturbance")?;
        self.reward.validate("reward")?;
        self.start.validate("start")
    }

    /// The number of steps after which an episode is truncated.
    pub fn max_steps(&self) -> u64 {
        (self.episode_time / self.control_period).round() as u64
    }
}
