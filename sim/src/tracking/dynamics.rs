//! Planar rigid-body dynamics of the tracking robot (docs/paper.md §9, paper eq. 37).
//!
//! The standard 3-DOF surge / sway / yaw model (Fossen's horizontal-plane model,
//! with the rigid-body Coriolis / centripetal terms), written in the body frame
//! with the pose in the world frame:
//!
//! ```text
//!   ẋ = u cos ψ − v sin ψ
//!   ẏ = u sin ψ + v cos ψ
//!   ψ̇ = r
//!   m (u̇ − v r) = F_u − d_u u − d_uu |u| u + w_u
//!   m (v̇ + u r) =     − d_v v − d_vv |v| v + w_v
//!   I ṙ         = F_r − d_r r − d_rr |r| r + w_r
//! ```
//!
//! `F_u` (longitudinal force) and `F_r` (yaw torque) are the inputs, saturated at
//! `max_force` / `max_torque`; there is no sway actuator, so the robot is
//! under-actuated and the lateral (sway) damping `d_v` is what keeps it from
//! sliding sideways in turns (tyre side force of a wheeled robot). `w` is the
//! external disturbance in the body frame ([`super::disturbance`]). The Coriolis
//! terms do no work: the kinetic energy `½m(u²+v²) + ½I r²` changes only through
//! the inputs, the damping and the disturbance (tested).
//!
//! Integration: classic 4th-order Runge–Kutta with the input held over a control
//! period (zero-order hold) and split into `substeps` RK4 steps.

use super::error::{TrackingError, non_negative, positive};
use serde::{Deserialize, Serialize};

/// Mass, inertia, damping and actuator limits. Defaults: a 10 kg wheeled robot of
/// radius ≈ 0.2 m (the navigation robot's size), top speed `max_force / d_u` =
/// 2 m/s reached with a 1 s time constant, top yaw rate `max_torque / d_r` = 4 rad/s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotParams {
    /// Mass `m` \[kg\].
    pub mass: f64,
    /// Yaw moment of inertia `I` \[kg·m²\] (a 10 kg disc of radius 0.22 m).
    pub inertia: f64,
    /// Linear surge damping `d_u` \[N·s/m\].
    pub surge_damping: f64,
    /// Linear sway (lateral) damping `d_v` \[N·s/m\]: large, a wheeled robot resists side slip.
    pub sway_damping: f64,
    /// Linear yaw damping `d_r` \[N·m·s/rad\].
    pub yaw_damping: f64,
    /// Quadratic surge damping `d_uu` \[N·s²/m²\] (0 = off).
    pub surge_damping_quadratic: f64,
    /// Quadratic sway damping `d_vv` \[N·s²/m²\] (0 = off).
    pub sway_damping_quadratic: f64,
    /// Quadratic yaw damping `d_rr` \[N·m·s²/rad²\] (0 = off).
    pub yaw_damping_quadratic: f64,
    /// Saturation of the longitudinal force `|F_u| ≤ max_force` \[N\].
    pub max_force: f64,
    /// Saturation of the yaw torque `|F_r| ≤ max_torque` \[N·m\].
    pub max_torque: f64,
}

impl Default for RobotParams {
    fn default() -> Self {
        Self {
            mass: 10.0,
            inertia: 0.25,
            surge_damping: 10.0,
            sway_damping: 100.0,
            yaw_damping: 0.5,
            surge_damping_quadratic: 0.0,
            sway_damping_quadratic: 0.0,
            yaw_damping_quadratic: 0.0,
            max_force: 20.0,
            max_torque: 2.0,
        }
    }
}

impl RobotParams {
    pub fn validate(&self, prefix: &str) -> Result<(), TrackingError> {
        let k = |name: &str| format!("{prefix}.{name}");
        positive(&k("mass"), self.mass)?;
        positive(&k("inertia"), self.inertia)?;
        // Linear damping > 0: the observation normalises speeds by `max_force / d_u`.
        positive(&k("surge_damping"), self.surge_damping)?;
        non_negative(&k("sway_damping"), self.sway_damping)?;
        positive(&k("yaw_damping"), self.yaw_damping)?;
        non_negative(&k("surge_damping_quadratic"), self.surge_damping_quadratic)?;
        non_negative(&k("sway_damping_quadratic"), self.sway_damping_quadratic)?;
        non_negative(&k("yaw_damping_quadratic"), self.yaw_damping_quadratic)?;
        positive(&k("max_force"), self.max_force)?;
        positive(&k("max_torque"), self.max_torque)?;
        Ok(())
    }

    /// Steady surge speed at full force with linear damping only: `max_force / d_u`.
    pub fn top_speed(&self) -> f64 {
        self.max_force / self.surge_damping
    }

    /// Steady yaw rate at full torque with linear damping only: `max_torque / d_r`.
    pub fn top_yaw_rate(&self) -> f64 {
        self.max_torque / self.yaw_damping
    }
}

/// Pose in the world frame and velocities in the body frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RobotState {
    /// World position \[m\].
    pub x: f64,
    pub y: f64,
    /// Heading \[rad\], counter-clockwise from the world x axis (not wrapped).
    pub psi: f64,
    /// Surge (forward) speed \[m/s\].
    pub u: f64,
    /// Sway (leftward) speed \[m/s\].
    pub v: f64,
    /// Yaw rate \[rad/s\], positive counter-clockwise.
    pub r: f64,
}

impl RobotState {
    fn to_array(self) -> [f64; 6] {
        [self.x, self.y, self.psi, self.u, self.v, self.r]
    }

    fn from_array(a: [f64; 6]) -> Self {
        Self { x: a[0], y: a[1], psi: a[2], u: a[3], v: a[4], r: a[5] }
    }

    /// Kinetic energy `½m(u²+v²) + ½I r²` \[J\].
    pub fn kinetic_energy(&self, p: &RobotParams) -> f64 {
        0.5 * p.mass * (self.u * self.u + self.v * self.v) + 0.5 * p.inertia * self.r * self.r
    }
}

/// Time derivative of `[x, y, ψ, u, v, r]` for inputs `(f_u, f_r)` (already saturated)
/// and disturbance `w = [w_1, w_2, w_r]`, whose force part is `[F_x, F_y]` in the
/// world frame when `world` (rotated into the body frame here, reusing ψ's sine and
/// cosine) or `[w_u, w_v]` in the body frame otherwise.
#[inline]
fn derivative(p: &RobotParams, s: &[f64; 6], f_u: f64, f_r: f64, w: [f64; 3], world: bool) -> [f64; 6] {
    let [_, _, psi, u, v, r] = *s;
    let (sin, cos) = psi.sin_cos();
    let (w_u, w_v) = if world { (cos * w[0] + sin * w[1], -sin * w[0] + cos * w[1]) } else { (w[0], w[1]) };
    let damp_u = p.surge_damping * u + p.surge_damping_quadratic * u.abs() * u;
    let damp_v = p.sway_damping * v + p.sway_damping_quadratic * v.abs() * v;
    let damp_r = p.yaw_damping * r + p.yaw_damping_quadratic * r.abs() * r;
    [
        u * cos - v * sin,
        u * sin + v * cos,
        r,
        (f_u - damp_u + w_u) / p.mass + v * r,
        (-damp_v + w_v) / p.mass - u * r,
        (f_r - damp_r + w[2]) / p.inertia,
    ]
}

/// Saturates `(F_u, F_r)` at the actuator limits.
pub fn saturate(p: &RobotParams, f_u: f64, f_r: f64) -> (f64, f64) {
    (f_u.clamp(-p.max_force, p.max_force), f_r.clamp(-p.max_torque, p.max_torque))
}

/// Integrates the model from time `t0` over `duration` with `substeps` RK4 steps,
/// inputs `(f_u, f_r)` held (saturated first). `disturbance(t)` returns the
/// disturbance `[F_1, F_2, τ]` at time `t`; its forces are world-frame `[F_x, F_y]`
/// when `world_frame` (a world-frame force turns relative to the robot, so the
/// rotation happens at every RK4 stage) and body-frame `[F_u, F_v]` otherwise.
/// Each time point is evaluated once (RK4's two midpoint stages share one, and a
/// sub-step's end is the next one's start).
#[allow(clippy::too_many_arguments)]
pub fn integrate(
    p: &RobotParams,
    state: &RobotState,
    f_u: f64,
    f_r: f64,
    t0: f64,
    duration: f64,
    substeps: u32,
    world_frame: bool,
    disturbance: impl Fn(f64) -> [f64; 3],
) -> RobotState {
    let (f_u, f_r) = saturate(p, f_u, f_r);
    let n = substeps.max(1);
    let h = duration / n as f64;
    let mut s = state.to_array();
    let add = |a: &[f64; 6], k: &[f64; 6], c: f64| -> [f64; 6] { std::array::from_fn(|i| a[i] + c * k[i]) };
    let mut w_start = disturbance(t0);
    for i in 0..n {
        let t = t0 + i as f64 * h;
        let (w_mid, w_end) = (disturbance(t + 0.5 * h), disturbance(t + h));
        let k1 = derivative(p, &s, f_u, f_r, w_start, world_frame);
        let k2 = derivative(p, &add(&s, &k1, 0.5 * h), f_u, f_r, w_mid, world_frame);
        let k3 = derivative(p, &add(&s, &k2, 0.5 * h), f_u, f_r, w_mid, world_frame);
        let k4 = derivative(p, &add(&s, &k3, h), f_u, f_r, w_end, world_frame);
        for j in 0..6 {
            s[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
        }
        w_start = w_end;
    }
    RobotState::from_array(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn none(_: f64) -> [f64; 3] {
        [0.0; 3]
    }

    #[test]
    fn steady_surge_speed_is_force_over_damping() {
        let p = RobotParams::default();
        let mut s = RobotState::default();
        for k in 0..300 {
            s = integrate(&p, &s, 7.0, 0.0, k as f64 * 0.1, 0.1, 10, false, none);
        }
        // 30 s = 30 time constants m/d_u = 1 s.
        assert!((s.u - 7.0 / p.surge_damping).abs() < 1e-9, "u = {}", s.u);
        assert_eq!((s.v, s.r, s.y), (0.0, 0.0, 0.0));
        assert!((s.x - (0.7 * 30.0 - 0.7 * (1.0 - (-30.0f64).exp()))).abs() < 1e-6, "x = {}", s.x);
    }

    #[test]
    fn input_saturates() {
        let p = RobotParams::default();
        let a = integrate(&p, &RobotState::default(), 1e6, -1e6, 0.0, 0.5, 10, false, none);
        let b = integrate(&p, &RobotState::default(), p.max_force, -p.max_torque, 0.0, 0.5, 10, false, none);
        assert_eq!(a, b);
    }

    #[test]
    fn zero_input_decays_and_energy_never_grows() {
        let p =
            RobotParams { surge_damping_quadratic: 2.0, yaw_damping_quadratic: 0.3, ..Default::default() };
        let mut s = RobotState { x: 1.0, y: -2.0, psi: 0.3, u: 1.5, v: -0.4, r: 2.0 };
        let mut e = s.kinetic_energy(&p);
        for k in 0..200 {
            s = integrate(&p, &s, 0.0, 0.0, k as f64 * 0.1, 0.1, 10, false, none);
            let e2 = s.kinetic_energy(&p);
            assert!(e2 <= e + 1e-12, "energy grew at step {k}: {e} -> {e2}");
            e = e2;
        }
        assert!(s.u.abs() < 1e-6 && s.v.abs() < 1e-6 && s.r.abs() < 1e-6, "{s:?}");
    }

    #[test]
    fn steady_turn_has_outward_sway() {
        // Turning left at speed u: m(v̇ + u r) = −d_v v  ⇒  v = −m u r / d_v (slides outward).
        let p = RobotParams::default();
        let mut s = RobotState::default();
        for k in 0..400 {
            s = integrate(&p, &s, 5.0, 0.125, k as f64 * 0.1, 0.1, 10, false, none);
        }
        let expect_v = -p.mass * s.u * s.r / p.sway_damping;
        assert!(s.r > 0.2 && s.u > 0.4, "{s:?}");
        assert!((s.v - expect_v).abs() < 1e-6, "v = {} expected {expect_v}", s.v);
    }

    #[test]
    fn rk4_converges_with_fourth_order() {
        // A smooth case: turning, accelerating, with a smooth time-varying disturbance.
        let p = RobotParams::default();
        let s0 = RobotState { x: 0.0, y: 0.0, psi: 0.2, u: 0.3, v: 0.05, r: 0.1 };
        // A world-frame force, so the state-dependent rotation is part of the check.
        let dist = |t: f64| [0.8 * (1.3 * t).sin(), -0.8, 0.1 * (0.7 * t).cos()];
        let run = |n: u32| integrate(&p, &s0, 6.0, 0.8, 0.0, 2.0, n, true, dist);
        let exact = run(4096);
        let err = |s: RobotState| {
            let (a, b) = (s.to_array(), exact.to_array());
            (0..6).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max)
        };
        let (e1, e2, e3) = (err(run(20)), err(run(40)), err(run(80)));
        let (o1, o2) = ((e1 / e2).log2(), (e2 / e3).log2());
        eprintln!("RK4 errors {e1:e} {e2:e} {e3:e}, observed orders {o1:.3} {o2:.3}");
        assert!(o1 > 3.7 && o2 > 3.7, "observed orders {o1:.2}, {o2:.2} (errors {e1:e} {e2:e} {e3:e})");
    }
}
