//! The paper's PD baseline as it describes it: a kinematic + dynamic controller
//! cascade. An outer kinematic controller turns the pose error into the desired
//! surge speed and yaw rate; an inner dynamic controller — a PD on each wheel's
//! speed error, no model, no integrator — turns those into wheel torques, which
//! the differential drive sums into the longitudinal force and yaw torque of
//! [`super::dynamics`].
//!
//! Outer loop: Kanayama's kinematic law ([`super::kanayama::kinematic_command`]),
//! `(u_c, r_c)`. Inner loop, with the wheel speeds of [`super::wheels`]
//! (`ω_c = wheels(u_c, r_c)`, `ω = wheels(u, r)`, `e = ω_c − ω`, per wheel):
//!
//! ```text
//!   τ_i = K_p e_i + K_d ė_i                       (i = L, R; backward difference)
//!   F_u = (τ_L + τ_R) / ρ,     F_r = (τ_R − τ_L) b / (2ρ)
//! ```
//!
//! In body terms the wheel PD is a surge gain `2 K_p / ρ²` and a yaw-rate gain
//! `K_p b² / (2ρ²)`. The default `K_p` = 0.1 N·m·s/rad makes them 80 N/(m/s) and
//! 1.8 N·m·s/rad on the default robot (ρ = 0.05 m, b = 0.3 m): closed-loop surge
//! and yaw-rate bandwidths `(d_u + 80)/m` = 9 rad/s and `(d_r + 1.8)/I` = 9.2 rad/s,
//! balanced (one gain serves both wheels) and ≈ 9× the outer loop's lateral
//! bandwidth `U √K_y` = 1 rad/s, as cascade design asks, while the full 20 N is
//! reached at a 0.25 m/s speed error. Being a PD it holds the cruise force `d_u U`
//! only with a standing speed error `d_u U ρ² / (2 K_p)` ≈ 6 cm/s, which the outer
//! law turns into an along-track lag `≈ 6 cm / K_x`. `K_d` is kept small (0.002,
//! 0.02 s of derivative time): the wheel speed error's derivative is the wheel
//! acceleration, noisy under the random disturbance.
//!
//! Checked on the default disturbance with episode seed 7 (not one of the
//! tracking experiment's evaluation seeds 0–2), 60 s, errors for t ≥ 30 s:
//! `K_p` = 0.05 / 0.1 / 0.2 / 0.4 (`K_d` = 0) give RMS position errors 0.129 /
//! 0.065 / 0.033 / 0.060 m and wheel-speed error RMS 0.22 / 0.12 / 0.08 / 2.0 rad/s:
//! 0.4 chatters, because the 0.1 s control period limits the loop gain (a
//! bandwidth of 17 rad/s at `K_p` = 0.2 is already 1.7 per period); 0.1 keeps a
//! factor 2–4 of margin. `K_d` ∈ {0, 0.002, 0.005} changes the error by < 0.5 %
//! at `K_p` = 0.1 and only adds acceleration reversals (4.2 / 5.1 / 6.2 per second);
//! 0.01 chatters.

use super::controller::{Reference, TrackingController};
use super::dynamics::{RobotParams, RobotState};
use super::kanayama::kinematic_command;
use super::wheels::WheelGeometry;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CascadeGains {
    /// Outer (kinematic) loop: Kanayama's `K_x` \[1/s\], `K_y` \[1/m²\], `K_θ` \[1/m\].
    pub kx: f64,
    pub ky: f64,
    pub ktheta: f64,
    /// Inner (dynamic) loop: wheel-speed PD, `K_p` \[N·m·s/rad\] and `K_d` \[N·m·s²/rad\].
    pub kp_wheel: f64,
    pub kd_wheel: f64,
}

impl Default for CascadeGains {
    /// The outer gains are Kanayama's defaults ([`super::KanayamaGains`]); the
    /// inner ones are argued in the module comment.
    fn default() -> Self {
        Self { kx: 1.0, ky: 4.0, ktheta: 4.0, kp_wheel: 0.1, kd_wheel: 0.002 }
    }
}

/// The kinematic + dynamic PD cascade.
#[derive(Debug, Clone)]
pub struct CascadeController {
    pub gains: CascadeGains,
    wheels: WheelGeometry,
    max_force: f64,
    max_torque: f64,
    prev: Option<[f64; 2]>,
}

impl CascadeController {
    pub fn new(gains: CascadeGains, robot: &RobotParams, wheels: &WheelGeometry) -> Self {
        Self {
            gains,
            wheels: wheels.clone(),
            max_force: robot.max_force,
            max_torque: robot.max_torque,
            prev: None,
        }
    }

    /// Body force and torque `(F_u, F_r)` of wheel torques `[τ_L, τ_R]`.
    fn body_effort(&self, tau: [f64; 2]) -> (f64, f64) {
        let (rho, b) = (self.wheels.radius, self.wheels.track_width);
        ((tau[0] + tau[1]) / rho, (tau[1] - tau[0]) * b / (2.0 * rho))
    }
}

impl TrackingController for CascadeController {
    fn reset(&mut self) {
        self.prev = None;
    }

    fn control(&mut self, s: &RobotState, reference: &Reference, dt: f64) -> [f32; 2] {
        let g = &self.gains;
        let (u_c, r_c) = kinematic_command(g.kx, g.ky, g.ktheta, s, &reference.point);
        let (want, have) = (self.wheels.wheel_speeds(u_c, r_c), self.wheels.wheel_speeds(s.u, s.r));
        let e = [want[0] - have[0], want[1] - have[1]];
        let de = match self.prev {
            Some(p) if dt > 0.0 => [(e[0] - p[0]) / dt, (e[1] - p[1]) / dt],
            _ => [0.0; 2],
        };
        self.prev = Some(e);
        let tau = [g.kp_wheel * e[0] + g.kd_wheel * de[0], g.kp_wheel * e[1] + g.kd_wheel * de[1]];
        let (f_u, f_r) = self.body_effort(tau);
        [(f_u / self.max_force).clamp(-1.0, 1.0) as f32, (f_r / self.max_torque).clamp(-1.0, 1.0) as f32]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tracking::evaluate::{EvalOptions, evaluate};
    use crate::tracking::{Disturbance, TrackingConfig, Trajectory};

    #[test]
    fn wheel_pd_maps_to_body_gains() {
        // Robot on a +x line at the reference point, 0.1 m/s too slow, not turning:
        // only the surge error remains, F_u = 2 K_p e_u / ρ² = 2·0.1·0.1/0.0025 = 8 N.
        let robot = RobotParams::default();
        let wheels = WheelGeometry::default();
        let gains = CascadeGains { kd_wheel: 0.0, ..Default::default() };
        let mut c = CascadeController::new(gains, &robot, &wheels);
        let p = Trajectory::Line { start: [0.0, 0.0], heading: 0.0, speed: 0.5 }.at(0.0);
        let s = RobotState { u: 0.4, ..Default::default() };
        let a = c.control(&s, &Reference { point: p, ..Default::default() }, 0.1);
        assert!((a[0] as f64 - 8.0 / robot.max_force).abs() < 1e-6 && a[1].abs() < 1e-6, "{a:?}");
        // A yaw-rate error of 0.5 rad/s alone: F_r = K_p b² e_r / (2ρ²) = 1.8 · 0.5 N·m.
        let s = RobotState { u: 0.5, r: -0.5, ..Default::default() };
        c.reset();
        let a = c.control(&s, &Reference { point: p, ..Default::default() }, 0.1);
        assert!(a[0].abs() < 1e-6 && (a[1] as f64 - 0.9 / robot.max_torque).abs() < 1e-6, "{a:?}");
    }

    /// The cascade tracks the undisturbed circle: after 30 s the position error
    /// stays within 8 cm (measured: RMS and max 0.064 m, the PD's standing
    /// along-track lag, see the module comment) and the radius error within 1 cm
    /// (measured 3.4 mm).
    #[test]
    fn cascade_tracks_the_undisturbed_circle() {
        let cfg = TrackingConfig { disturbance: Disturbance::none(), ..Default::default() };
        let mut c = CascadeController::new(CascadeGains::default(), &cfg.robot, &cfg.wheels);
        let ev = evaluate(&cfg, &mut c, &EvalOptions::default()).unwrap();
        let e = ev.errors;
        eprintln!("cascade, no disturbance: {e:?}");
        assert!(e.max_position < 0.08, "max position error {}", e.max_position);
        assert!(e.radius_error_rms < 0.01, "radius error RMS {}", e.radius_error_rms);
    }
}
