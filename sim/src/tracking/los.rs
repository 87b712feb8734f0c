//! Line-of-sight (LOS) guidance toward the reference (docs/paper.md §9, paper §4.3).
//!
//! The errors are the reference point minus the robot, expressed in the path
//! frame at the reference point (x along the reference heading `ψ_ref`, y to its
//! left):
//!
//! ```text
//!   x_e =  cos ψ_ref (x_ref − x) + sin ψ_ref (y_ref − y)   along-track (> 0: reference ahead)
//!   y_e = −sin ψ_ref (x_ref − x) + cos ψ_ref (y_ref − y)   cross-track (> 0: path to the robot's left)
//!   ψ_los = ψ_ref + atan2(y_e, Δ)                          steer toward a point Δ ahead on the path
//!   ψ_e   = wrap(ψ_los − ψ)                                heading error the controller removes
//!   u_d   = clamp(U_ref + k_x x_e, 0, u_max)               desired surge speed (catch up / wait)
//!   u_e   = u_d − u                                        speed error
//! ```
//!
//! `Δ` (lookahead) sets how sharply the robot turns back to the path: the
//! cross-track error decays roughly like `e^{−U t / Δ}`. The reference point is
//! the time-parameterised one (trajectory tracking, the paper's task), not the
//! closest path point, so the robot must also keep pace: that is `k_x`.

use super::dynamics::RobotState;
use super::error::{TrackingError, non_negative, positive};
use super::trajectory::{TrajectoryPoint, wrap_angle};
use serde::{Deserialize, Serialize};

/// LOS guidance parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LosConfig {
    /// Lookahead distance `Δ` \[m\].
    pub lookahead: f64,
    /// Along-track gain `k_x` \[1/s\] of the desired speed.
    pub along_track_gain: f64,
    /// Upper bound `u_max` of the desired speed \[m/s\].
    pub max_speed: f64,
}

impl Default for LosConfig {
    fn default() -> Self {
        Self { lookahead: 1.0, along_track_gain: 0.5, max_speed: 1.5 }
    }
}

impl LosConfig {
    pub fn validate(&self, prefix: &str) -> Result<(), TrackingError> {
        positive(&format!("{prefix}.lookahead"), self.lookahead)?;
        non_negative(&format!("{prefix}.along_track_gain"), self.along_track_gain)?;
        positive(&format!("{prefix}.max_speed"), self.max_speed)
    }
}

/// The guidance quantities of one instant (see the module doc for the formulas).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Guidance {
    /// `x_e` \[m\].
    pub along_track: f64,
    /// `y_e` \[m\].
    pub cross_track: f64,
    /// `ψ_los` \[rad\].
    pub los_heading: f64,
    /// `ψ_e ∈ (−π, π]` \[rad\].
    pub heading_error: f64,
    /// `u_d` \[m/s\].
    pub desired_speed: f64,
    /// `u_e` \[m/s\].
    pub speed_error: f64,
}

/// LOS guidance for robot `s` chasing reference point `p`.
pub fn guidance(cfg: &LosConfig, s: &RobotState, p: &TrajectoryPoint) -> Guidance {
    let (sin, cos) = p.heading.sin_cos();
    let (dx, dy) = (p.x - s.x, p.y - s.y);
    let along_track = cos * dx + sin * dy;
    let cross_track = -sin * dx + cos * dy;
    let los_heading = p.heading + cross_track.atan2(cfg.lookahead);
    let heading_error = wrap_angle(los_heading - s.psi);
    let desired_speed = (p.speed + cfg.along_track_gain * along_track).clamp(0.0, cfg.max_speed);
    Guidance {
        along_track,
        cross_track,
        los_heading,
        heading_error,
        desired_speed,
        speed_error: desired_speed - s.u,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

    fn point(x: f64, y: f64, heading: f64, speed: f64) -> TrajectoryPoint {
        TrajectoryPoint { x, y, heading, speed, ..Default::default() }
    }

    #[test]
    fn on_the_reference_there_is_nothing_to_correct() {
        let g = guidance(
            &LosConfig::default(),
            &RobotState { x: 1.0, y: 2.0, psi: 0.7, u: 0.5, ..Default::default() },
            &point(1.0, 2.0, 0.7, 0.5),
        );
        assert_eq!((g.along_track, g.cross_track, g.heading_error, g.speed_error), (0.0, 0.0, 0.0, 0.0));
    }

    #[test]
    fn robot_right_of_path_steers_left_by_atan_of_lookahead() {
        let cfg = LosConfig { lookahead: 2.0, ..Default::default() };
        // Path along +x through the origin; robot 2 m to its right (y = −2), heading +x.
        let g = guidance(&cfg, &RobotState { y: -2.0, ..Default::default() }, &point(0.0, 0.0, 0.0, 0.5));
        assert!((g.cross_track - 2.0).abs() < 1e-12 && g.along_track.abs() < 1e-12);
        assert!((g.los_heading - FRAC_PI_4).abs() < 1e-12 && (g.heading_error - FRAC_PI_4).abs() < 1e-12);
        // The same in a rotated frame: path heading +y, robot to its right (x = +2).
        let g = guidance(
            &cfg,
            &RobotState { x: 2.0, psi: FRAC_PI_2, ..Default::default() },
            &point(0.0, 0.0, FRAC_PI_2, 0.5),
        );
        assert!((g.cross_track - 2.0).abs() < 1e-12 && (g.heading_error - FRAC_PI_4).abs() < 1e-12);
    }

    #[test]
    fn desired_speed_catches_up_and_is_bounded() {
        let cfg = LosConfig { along_track_gain: 0.5, max_speed: 1.0, ..Default::default() };
        let behind =
            guidance(&cfg, &RobotState { x: -1.0, u: 0.2, ..Default::default() }, &point(0.0, 0.0, 0.0, 0.5));
        assert!((behind.along_track - 1.0).abs() < 1e-12 && (behind.desired_speed - 1.0).abs() < 1e-12);
        assert!((behind.speed_error - 0.8).abs() < 1e-12);
        let far_behind =
            guidance(&cfg, &RobotState { x: -10.0, ..Default::default() }, &point(0.0, 0.0, 0.0, 0.5));
        assert_eq!(far_behind.desired_speed, 1.0);
        let ahead = guidance(&cfg, &RobotState { x: 10.0, ..Default::default() }, &point(0.0, 0.0, 0.0, 0.5));
        assert_eq!(ahead.desired_speed, 0.0);
    }

    #[test]
    fn heading_error_is_wrapped() {
        let g = guidance(
            &LosConfig::default(),
            &RobotState { psi: 3.0 + 4.0 * std::f64::consts::PI, ..Default::default() },
            &point(0.0, 0.0, -3.0, 0.5),
        );
        assert!((g.heading_error - (-6.0 + std::f64::consts::TAU)).abs() < 1e-9, "{}", g.heading_error);
    }
}
