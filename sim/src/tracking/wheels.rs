//! Left and right wheel speeds of the differential-drive robot (paper Figs. 16–17).
//!
//! A differential drive with wheel radius `ρ` and track width `b` (distance
//! between the wheel contact points) moving with surge speed `u` and yaw rate `r`
//! turns its wheels at
//!
//! ```text
//!   ω_L = (u − r b / 2) / ρ,    ω_R = (u + r b / 2) / ρ      [rad/s]
//! ```
//!
//! (sway `v` is side slip, which the wheels do not see). The paper's wheel speed
//! error curves are the reference's wheel speeds — from the trajectory's `(U, r)` —
//! minus the robot's.

use super::error::{TrackingError, positive};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WheelGeometry {
    /// Wheel radius `ρ` \[m\].
    pub radius: f64,
    /// Track width `b` \[m\].
    pub track_width: f64,
}

impl Default for WheelGeometry {
    /// A robot of radius 0.2 m: 5 cm wheels, 0.3 m apart.
    fn default() -> Self {
        Self { radius: 0.05, track_width: 0.3 }
    }
}

impl WheelGeometry {
    pub fn validate(&self, prefix: &str) -> Result<(), TrackingError> {
        positive(&format!("{prefix}.radius"), self.radius)?;
        positive(&format!("{prefix}.track_width"), self.track_width)
    }

    /// `[ω_L, ω_R]` \[rad/s\] for surge speed `u` \[m/s\] and yaw rate `r` \[rad/s\].
    #[inline]
    pub fn wheel_speeds(&self, u: f64, r: f64) -> [f64; 2] {
        let half = 0.5 * r * self.track_width;
        [(u - half) / self.radius, (u + half) / self.radius]
    }

    /// The inverse: `(u, r)` from `[ω_L, ω_R]`.
    pub fn body_speeds(&self, wheels: [f64; 2]) -> (f64, f64) {
        let (l, r) = (wheels[0] * self.radius, wheels[1] * self.radius);
        (0.5 * (l + r), (r - l) / self.track_width)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wheel_speed_formula() {
        let g = WheelGeometry { radius: 0.05, track_width: 0.3 };
        // Straight at 0.5 m/s: both wheels 10 rad/s.
        assert_eq!(g.wheel_speeds(0.5, 0.0), [10.0, 10.0]);
        // Turning in place at 1 rad/s: wheels at ∓ 0.15 m/s = ∓ 3 rad/s.
        let w = g.wheel_speeds(0.0, 1.0);
        assert!((w[0] + 3.0).abs() < 1e-12 && (w[1] - 3.0).abs() < 1e-12);
        // The paper's circle: R = 2 m at 0.5 m/s, r = 0.25 rad/s: the outer (right for a
        // CCW turn) wheel runs on radius R + b/2.
        let w = g.wheel_speeds(0.5, 0.25);
        assert!((w[1] - 0.25 * 2.15 / 0.05).abs() < 1e-12 && (w[0] - 0.25 * 1.85 / 0.05).abs() < 1e-12);
        let (u, r) = g.body_speeds(w);
        assert!((u - 0.5).abs() < 1e-12 && (r - 0.25).abs() < 1e-12);
    }
}
