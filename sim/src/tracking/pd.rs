//! The paper's PD controller (§6), the baseline the TD3 controller beats.
//!
//! Two decoupled PD loops on the LOS guidance errors ([`super::los`]):
//!
//! ```text
//!   F_u = K_pu u_e + K_du du_e/dt        (speed: u_e = u_d − u)
//!   F_r = K_pψ ψ_e + K_dψ dψ_e/dt        (heading: ψ_e = wrap(ψ_los − ψ))
//! ```
//!
//! with backward-difference derivatives (zero on the first call), saturated and
//! normalised to the env's action space. It has no model feed-forward and no
//! integral action — what "a PD controller" means — so it holds the cruise force
//! `d_u U` only with a standing speed error `d_u U / K_pu` (which the LOS speed law
//! turns into an along-track lag `d_u U / (K_pu k_x)`), the turning torque `d_r r`
//! only with a standing heading error, and it rejects a disturbance only in
//! proportion to its gains. The default gains are not detuned: the heading loop
//! `I s² + (d_r + K_dψ) s + K_pψ` has ω_n = 4 rad/s and ζ ≈ 0.8 on the default
//! robot, the speed loop a 0.2 s time constant, both far faster than the LOS
//! outer loops (`U/Δ` = 0.5 rad/s) as cascade design asks.

use super::controller::{Reference, TrackingController};
use super::dynamics::{RobotParams, RobotState};
use super::trajectory::wrap_angle;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PdGains {
    /// `K_pu` \[N/(m/s)\].
    pub kp_speed: f64,
    /// `K_du` \[N/(m/s²)\].
    pub kd_speed: f64,
    /// `K_pψ` \[N·m/rad\].
    pub kp_heading: f64,
    /// `K_dψ` \[N·m·s/rad\].
    pub kd_heading: f64,
}

impl Default for PdGains {
    fn default() -> Self {
        Self { kp_speed: 40.0, kd_speed: 0.5, kp_heading: 4.0, kd_heading: 1.1 }
    }
}

/// The PD tracking controller.
#[derive(Debug, Clone)]
pub struct PdController {
    pub gains: PdGains,
    max_force: f64,
    max_torque: f64,
    prev: Option<(f64, f64)>,
}

impl PdController {
    pub fn new(gains: PdGains, robot: &RobotParams) -> Self {
        Self { gains, max_force: robot.max_force, max_torque: robot.max_torque, prev: None }
    }
}

impl TrackingController for PdController {
    fn reset(&mut self) {
        self.prev = None;
    }

    fn control(&mut self, _state: &RobotState, reference: &Reference, dt: f64) -> [f32; 2] {
        let (u_e, psi_e) = (reference.guidance.speed_error, reference.guidance.heading_error);
        let (du, dpsi) = match self.prev {
            Some((pu, ppsi)) if dt > 0.0 => ((u_e - pu) / dt, wrap_angle(psi_e - ppsi) / dt),
            _ => (0.0, 0.0),
        };
        self.prev = Some((u_e, psi_e));
        let g = &self.gains;
        let f_u = g.kp_speed * u_e + g.kd_speed * du;
        let f_r = g.kp_heading * psi_e + g.kd_heading * dpsi;
        [(f_u / self.max_force).clamp(-1.0, 1.0) as f32, (f_r / self.max_torque).clamp(-1.0, 1.0) as f32]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tracking::los::Guidance;

    fn reference(speed_error: f64, heading_error: f64) -> Reference {
        Reference {
            guidance: Guidance { speed_error, heading_error, ..Default::default() },
            ..Default::default()
        }
    }

    #[test]
    fn pd_law_signs_derivative_and_saturation() {
        let robot = RobotParams::default();
        let gains = PdGains { kp_speed: 10.0, kd_speed: 1.0, kp_heading: 1.0, kd_heading: 0.5 };
        let mut pd = PdController::new(gains.clone(), &robot);
        let s = RobotState::default();
        // First call: P only. F_u = 10·0.5 = 5 N → 0.25; F_r = 1·0.2 → 0.1.
        let a = pd.control(&s, &reference(0.5, 0.2), 0.1);
        assert!((a[0] - 0.25).abs() < 1e-6 && (a[1] - 0.1).abs() < 1e-6, "{a:?}");
        // Second call: errors fell by 0.1 and 0.1 in 0.1 s → D terms −1 N and −0.5 N·m.
        let a = pd.control(&s, &reference(0.4, 0.1), 0.1);
        assert!((a[0] - (4.0 - 1.0) / 20.0).abs() < 1e-6 && (a[1] - (0.1 - 0.5) / 2.0).abs() < 1e-6, "{a:?}");
        // Saturates at ±1 and reset forgets the previous error.
        pd.reset();
        assert_eq!(pd.control(&s, &reference(-100.0, 100.0), 0.1), [-1.0, 1.0]);
        // The heading derivative wraps: from +3.1 to −3.1 is a change of +0.083, not −6.2.
        let mut pd = PdController::new(PdGains { kp_heading: 0.1, ..gains }, &robot);
        pd.control(&s, &reference(0.0, 3.1), 0.1);
        let a = pd.control(&s, &reference(0.0, -3.1), 0.1);
        let expect = (0.1 * -3.1 + 0.5 * (std::f64::consts::TAU - 6.2) / 0.1) / 2.0;
        assert!(expect > 0.0 && expect < 1.0);
        assert!((a[1] as f64 - expect).abs() < 1e-5, "{a:?} vs {expect}");
    }
}
