//! Kanayama's tracking law with a model-based dynamic inner loop: the strong
//! classical baseline the TD3 controller is measured against (besides the PD).
//!
//! Outer (kinematic) loop, Kanayama et al., "A stable tracking control method for
//! an autonomous mobile robot" (ICRA 1990). With the reference pose error in the
//! robot frame
//!
//! ```text
//!   e_x =  cos ψ (x_ref − x) + sin ψ (y_ref − y)
//!   e_y = −sin ψ (x_ref − x) + cos ψ (y_ref − y)
//!   e_θ = wrap(ψ_ref − ψ)
//! ```
//!
//! the velocity commands are
//!
//! ```text
//!   u_c = U_ref cos e_θ + K_x e_x
//!   r_c = r_ref + U_ref (K_y e_y + K_θ sin e_θ)
//! ```
//!
//! (`K_y = K_θ²/4` makes the linearised lateral error critically damped).
//! Inner (dynamic) loop: feedback linearisation of the surge and yaw equations of
//! [`super::dynamics`] with the known model, plus PI on the velocity errors:
//!
//! ```text
//!   F_u = m (u̇_ref + k_u (u_c − u) + k_iu ∫(u_c − u)) + d_u u + d_uu|u|u − m v r
//!   F_r = I (       k_r (r_c − r) + k_ir ∫(r_c − r)) + d_r r + d_rr|r|r
//! ```
//!
//! The integrators absorb the slowly varying part of the disturbance (a
//! world-frame push turns once per lap in the body frame); they freeze while the
//! output saturates in the direction of the error (conditional anti-windup).

use super::controller::{Reference, TrackingController};
use super::dynamics::{RobotParams, RobotState};
use super::trajectory::{TrajectoryPoint, wrap_angle};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct KanayamaGains {
    /// `K_x` \[1/s\].
    pub kx: f64,
    /// `K_y` \[1/m²\].
    pub ky: f64,
    /// `K_θ` \[1/m\].
    pub ktheta: f64,
    /// `k_u` \[1/s\] and `k_iu` \[1/s²\]: surge PI.
    pub ku: f64,
    pub kiu: f64,
    /// `k_r` \[1/s\] and `k_ir` \[1/s²\]: yaw-rate PI.
    pub kr: f64,
    pub kir: f64,
}

impl Default for KanayamaGains {
    /// At `U_ref` = 0.5 m/s the lateral error loop has ω_n = `U √K_y` = 1 rad/s and
    /// ζ = 1; the inner loops are 5× and 10× faster than that.
    fn default() -> Self {
        Self { kx: 1.0, ky: 4.0, ktheta: 4.0, ku: 5.0, kiu: 5.0, kr: 10.0, kir: 20.0 }
    }
}

/// Kanayama's kinematic law: the velocity commands `(u_c, r_c)` that steer the
/// robot at `s` onto the reference point `pt` (the outer loop of this controller
/// and of [`super::cascade`]).
pub fn kinematic_command(kx: f64, ky: f64, ktheta: f64, s: &RobotState, pt: &TrajectoryPoint) -> (f64, f64) {
    let (sin, cos) = s.psi.sin_cos();
    let (dx, dy) = (pt.x - s.x, pt.y - s.y);
    let e_x = cos * dx + sin * dy;
    let e_y = -sin * dx + cos * dy;
    // The law assumes the robot moves where it points; this one also slides
    // sideways (sway), so steer its course `ψ + β`, `β = atan2(v, u)`, instead
    // of its heading (sideslip compensation; β is only defined while moving).
    let beta = if s.u > 0.05 { s.v.atan2(s.u) } else { 0.0 };
    let e_th = wrap_angle(pt.heading - s.psi - beta);
    let u_c = pt.speed * e_th.cos() + kx * e_x;
    let r_c = pt.yaw_rate + pt.speed * (ky * e_y + ktheta * e_th.sin());
    (u_c, r_c)
}

/// Kanayama's law with a feedback-linearising PI inner loop.
#[derive(Debug, Clone)]
pub struct KanayamaController {
    pub gains: KanayamaGains,
    robot: RobotParams,
    int_u: f64,
    int_r: f64,
}

impl KanayamaController {
    pub fn new(gains: KanayamaGains, robot: &RobotParams) -> Self {
        Self { gains, robot: robot.clone(), int_u: 0.0, int_r: 0.0 }
    }
}

impl TrackingController for KanayamaController {
    fn reset(&mut self) {
        self.int_u = 0.0;
        self.int_r = 0.0;
    }

    fn control(&mut self, s: &RobotState, reference: &Reference, dt: f64) -> [f32; 2] {
        let (g, p, pt) = (&self.gains, &self.robot, &reference.point);
        // Outer loop: Kanayama's kinematic law.
        let (u_c, r_c) = kinematic_command(g.kx, g.ky, g.ktheta, s, pt);

        // Inner loop: feedback linearisation + PI, with conditional anti-windup.
        let (e_u, e_r) = (u_c - s.u, r_c - s.r);
        let surge = |int_u: f64| {
            p.mass * (pt.accel + g.ku * e_u + g.kiu * int_u)
                + p.surge_damping * s.u
                + p.surge_damping_quadratic * s.u.abs() * s.u
                - p.mass * s.v * s.r
        };
        let yaw = |int_r: f64| {
            p.inertia * (g.kr * e_r + g.kir * int_r)
                + p.yaw_damping * s.r
                + p.yaw_damping_quadratic * s.r.abs() * s.r
        };
        let (cand_u, cand_r) = (self.int_u + e_u * dt, self.int_r + e_r * dt);
        let f_u = surge(cand_u);
        if f_u.abs() <= p.max_force || f_u.signum() != e_u.signum() {
            self.int_u = cand_u;
        }
        let f_r = yaw(cand_r);
        if f_r.abs() <= p.max_torque || f_r.signum() != e_r.signum() {
            self.int_r = cand_r;
        }
        let (f_u, f_r) = (surge(self.int_u), yaw(self.int_r));
        [(f_u / p.max_force).clamp(-1.0, 1.0) as f32, (f_r / p.max_torque).clamp(-1.0, 1.0) as f32]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tracking::trajectory::Trajectory;

    #[test]
    fn on_the_reference_it_outputs_the_model_feed_forward() {
        // Robot exactly on the circle with the reference's steady velocities (sway
        // included): no error, so the output is the force that holds the motion,
        // d_u U − m v r and d_r r.
        let robot = RobotParams::default();
        let p = Trajectory::default().at(3.0);
        let v = -robot.mass * p.speed * p.yaw_rate / robot.sway_damping;
        // Point the robot so that its course (heading + sideslip) is the path heading.
        let beta = v.atan2(p.speed);
        let s = RobotState { x: p.x, y: p.y, psi: p.heading - beta, u: p.speed, v, r: p.yaw_rate };
        let mut k = KanayamaController::new(KanayamaGains::default(), &robot);
        let a = k.control(&s, &Reference { point: p, ..Default::default() }, 0.1);
        // u_c = U cos 0 = U, r_c = r_ref: the errors vanish, and so do the integrals.
        let f_u = robot.surge_damping * p.speed - robot.mass * v * p.yaw_rate;
        let f_r = robot.yaw_damping * p.yaw_rate;
        assert!((a[0] as f64 - f_u / robot.max_force).abs() < 1e-6, "{a:?} vs {f_u}");
        assert!((a[1] as f64 - f_r / robot.max_torque).abs() < 1e-6, "{a:?} vs {f_r}");
        assert_eq!((k.int_u, k.int_r), (0.0, 0.0));
    }

    #[test]
    fn lateral_error_turns_toward_the_path_and_integrators_do_not_wind_up() {
        let robot = RobotParams::default();
        let p = Trajectory::Line { start: [0.0, 0.0], heading: 0.0, speed: 0.5 }.at(0.0);
        // Robot 0.3 m right of a +x line, heading +x, at speed: it must turn left.
        let s = RobotState { y: -0.3, u: 0.5, ..Default::default() };
        let mut k = KanayamaController::new(KanayamaGains::default(), &robot);
        let a = k.control(&s, &Reference { point: p, ..Default::default() }, 0.1);
        assert!(a[1] > 0.0, "{a:?}");
        // Far behind the reference: full force; the integrator stops growing while
        // the output is saturated.
        let s = RobotState { x: -50.0, ..Default::default() };
        k.reset();
        for _ in 0..100 {
            assert_eq!(k.control(&s, &Reference { point: p, ..Default::default() }, 0.1)[0], 1.0);
        }
        assert!(k.int_u < 1e-9, "integrator wound up to {}", k.int_u);
    }
}
