//! The differential-drive robot of docs/paper.md §2: a disc (radius 0.2 m, roam's choice) driven by
//! target velocities `(v_l', v_a')` (linear, angular) once per control period.
//!
//! Within a period of `dt` seconds split into `substeps` equal sub-steps, each
//! sub-step first moves the current velocities toward the targets by at most
//! `a_max·dt/substeps` (linear) and `α_max·dt/substeps` (angular) — the
//! acceleration limits — then holds them constant over the sub-step (zero-order
//! hold, like a motor controller updating its set-point at the sub-step rate). A
//! constant `(v, ω)` moves the robot along a circular arc, integrated *exactly*:
//!
//! ```text
//! θ₁ = θ₀ + ω·τ
//! x₁ = x₀ + v/ω·(sin θ₁ − sin θ₀)      y₁ = y₀ − v/ω·(cos θ₁ − cos θ₀)
//! ```
//!
//! For small `|ω·τ|` that form loses precision, so the same displacement is
//! written as chord length × chord direction, `v·τ·(tan h / h)·((cos θ₀ + cos θ₁)/2,
//! (sin θ₀ + sin θ₁)/2)` with `h = ω·τ/2`, using a series for `tan h / h`. Both need
//! only the sine and cosine of the new heading, which the lidar needs anyway, so an
//! exact step costs one `sin_cos`.

use super::geometry::{sin_cos, wrap_angle};

/// Robot parameters (defaults: roam's choices, the paper gives none, docs/paper.md §11; see `NavConfig`).
#[derive(Debug, Clone, PartialEq)]
pub struct DiffDriveConfig {
    pub radius: f64,
    pub dt: f64,
    pub substeps: u32,
    pub max_linear_velocity: f64,
    pub max_angular_velocity: f64,
    pub max_linear_acceleration: f64,
    pub max_angular_acceleration: f64,
}

/// Pose and velocities of the robot.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RobotState {
    pub x: f64,
    pub y: f64,
    /// Heading in `(−π, π]`.
    pub yaw: f64,
    /// Current linear velocity (m/s) and angular velocity (rad/s, CCW positive).
    pub v: f64,
    pub w: f64,
}

/// A differential-drive robot with its cached heading sine and cosine.
#[derive(Debug, Clone)]
pub struct DiffDrive {
    cfg: DiffDriveConfig,
    state: RobotState,
    cos: f64,
    sin: f64,
}

impl DiffDrive {
    pub fn new(cfg: DiffDriveConfig) -> Self {
        Self { cfg, state: RobotState::default(), cos: 1.0, sin: 0.0 }
    }

    pub fn config(&self) -> &DiffDriveConfig {
        &self.cfg
    }
    pub fn state(&self) -> RobotState {
        self.state
    }
    /// `(cos yaw, sin yaw)`.
    pub fn heading_cs(&self) -> (f64, f64) {
        (self.cos, self.sin)
    }

    /// Places the robot (the heading is wrapped to `(−π, π]`).
    pub fn set_state(&mut self, mut s: RobotState) {
        s.yaw = wrap_angle(s.yaw);
        let (sin, cos) = sin_cos(s.yaw);
        self.state = s;
        self.cos = cos;
        self.sin = sin;
    }

    /// One control period toward the targets `(v_target, w_target)`, which are
    /// first clipped to the velocity bounds.
    pub fn step(&mut self, v_target: f64, w_target: f64) {
        let c = &self.cfg;
        let v_t = v_target.clamp(-c.max_linear_velocity, c.max_linear_velocity);
        let w_t = w_target.clamp(-c.max_angular_velocity, c.max_angular_velocity);
        let tau = c.dt / c.substeps as f64;
        let dv_max = c.max_linear_acceleration * tau;
        let dw_max = c.max_angular_acceleration * tau;
        let s = &mut self.state;
        for _ in 0..c.substeps {
            s.v += (v_t - s.v).clamp(-dv_max, dv_max);
            s.w += (w_t - s.w).clamp(-dw_max, dw_max);
            // Exact arc for constant (v, ω) over τ.
            let yaw1 = s.yaw + s.w * tau;
            let (sin1, cos1) = sin_cos(yaw1);
            let h = 0.5 * s.w * tau;
            if h.abs() > 1e-3 {
                let k = s.v / s.w;
                s.x += k * (sin1 - self.sin);
                s.y -= k * (cos1 - self.cos);
            } else {
                // tan h / h = 1 + h²/3 + 2h⁴/15 + O(h⁶); |h| ≤ 1e-3 → error < 1e-19.
                let h2 = h * h;
                let k = s.v * tau * (1.0 + h2 * (1.0 / 3.0 + h2 * (2.0 / 15.0))) * 0.5;
                s.x += k * (self.cos + cos1);
                s.y += k * (self.sin + sin1);
            }
            s.yaw = yaw1;
            self.cos = cos1;
            self.sin = sin1;
        }
        // Keep the heading in (−π, π]; sin/cos are unchanged by the 2π shift.
        if s.yaw > std::f64::consts::PI || s.yaw <= -std::f64::consts::PI {
            s.yaw = wrap_angle(s.yaw);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn robot(substeps: u32) -> DiffDrive {
        DiffDrive::new(DiffDriveConfig {
            radius: 0.2,
            dt: 0.1,
            substeps,
            max_linear_velocity: 1.0,
            max_angular_velocity: 2.0,
            max_linear_acceleration: 1e9,
            max_angular_acceleration: 1e9,
        })
    }

    #[test]
    fn constant_velocities_follow_the_closed_form_circle() {
        for substeps in [1, 4] {
            let mut r = robot(substeps);
            r.set_state(RobotState { x: 1.0, y: 2.0, yaw: 0.3, v: 0.0, w: 0.0 });
            let (v, w) = (0.8, 1.1);
            for _ in 0..500 {
                r.step(v, w);
            }
            // Closed form after t = 50 s on the circle of radius v/ω.
            let t = 50.0;
            let yaw = 0.3 + w * t;
            let x = 1.0 + v / w * (yaw.sin() - 0.3f64.sin());
            let y = 2.0 - v / w * (yaw.cos() - 0.3f64.cos());
            let s = r.state();
            assert!((s.x - x).abs() < 1e-9 && (s.y - y).abs() < 1e-9, "{s:?} vs ({x}, {y})");
            assert!((wrap_angle(s.yaw - yaw)).abs() < 1e-9);
            // It stays on the circle: distance to the centre is v/ω.
            let centre = (1.0 - v / w * 0.3f64.sin(), 2.0 + v / w * 0.3f64.cos());
            assert!((((s.x - centre.0).powi(2) + (s.y - centre.1).powi(2)).sqrt() - v / w).abs() < 1e-9);
        }
    }

    #[test]
    fn straight_and_nearly_straight_motion() {
        let mut r = robot(1);
        r.set_state(RobotState { x: 0.0, y: 0.0, yaw: PI / 2.0, v: 0.0, w: 0.0 });
        for _ in 0..10 {
            r.step(0.5, 0.0);
        }
        let s = r.state();
        assert!(s.x.abs() < 1e-12 && (s.y - 0.5).abs() < 1e-12);
        // A tiny ω (series branch) agrees with the arc formula's limit.
        let mut a = robot(1);
        a.set_state(RobotState::default());
        a.step(1.0, 1e-4);
        let (v, w, t) = (1.0f64, 1e-4f64, 0.1f64);
        let x = v / w * (w * t).sin();
        let y = v / w * (1.0 - (w * t).cos());
        assert!((a.state().x - x).abs() < 1e-13 && (a.state().y - y).abs() < 1e-13);
    }

    #[test]
    fn acceleration_limits_ramp_velocities() {
        let mut r = DiffDrive::new(DiffDriveConfig {
            radius: 0.2,
            dt: 0.1,
            substeps: 2,
            max_linear_velocity: 1.0,
            max_angular_velocity: 2.0,
            max_linear_acceleration: 2.0,
            max_angular_acceleration: 5.0,
        });
        r.set_state(RobotState::default());
        r.step(1.0, -2.0);
        assert!((r.state().v - 0.2).abs() < 1e-12 && (r.state().w + 0.5).abs() < 1e-12);
        for _ in 0..3 {
            r.step(1.0, -2.0);
        }
        assert!((r.state().v - 0.8).abs() < 1e-12 && (r.state().w + 2.0).abs() < 1e-12);
        r.step(5.0, 0.0); // target clipped to 1.0
        assert!((r.state().v - 1.0).abs() < 1e-12 && (r.state().w + 1.5).abs() < 1e-12);
        // Distance covered in the first step with two sub-steps: 0.1·0.05 + 0.2·0.05.
        let mut r2 = robot(2);
        r2.cfg.max_linear_acceleration = 2.0;
        r2.set_state(RobotState::default());
        r2.step(1.0, 0.0);
        assert!((r2.state().x - 0.015).abs() < 1e-12);
    }
}
