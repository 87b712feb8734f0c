//! The tracking reward, paper eqs. 38–40 (docs/paper.md §9).
//!
//! ```text
//!   r1 = λ(2e^{−k1|u_e|} − 1) + (2e^{−k2|ψ_e|} − 1) + (2e^{−k3 √(x_e² + y_e²)} − 1)   (38)
//!   r2 = e^{−k4|σ_u|} + e^{−k4|σ_r|} − 1                                            (39)
//!   r  = r1 + w · r2                                                                 (40)
//! ```
//!
//! The paper writes `w_e` in eq. 38; its text says the term is the heading
//! ("bow") error, so it is `ψ_e`, the LOS heading error. Each `2e^{−k|·|} − 1` term
//! lies in `(−1, 1]` and is 1 at zero error. `σ_u`, `σ_r` are the standard deviations
//! of the last `N` normalised control outputs (the current one included; the
//! population deviation over the samples seen so far in the episode while fewer than
//! `N`): they penalise input jitter. Units: `u_e` m/s, `ψ_e` rad, `x_e, y_e` m,
//! actions normalised to `[−1, 1]`.

use super::error::{TrackingError, finite, non_negative};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RewardConfig {
    /// Weight `λ` of the speed term.
    pub lambda: f64,
    /// `k1` \[s/m\]: speed error scale (each `2e^{−k|e|} − 1` term is 0 at `|e| = ln 2 / k`).
    pub k1: f64,
    /// `k2` \[1/rad\]: heading error scale.
    pub k2: f64,
    /// `k3` \[1/m\]: position error scale.
    pub k3: f64,
    /// `k4`: control jitter scale (actions normalised).
    pub k4: f64,
    /// Weight `w` of the smoothness reward `r2`.
    pub w: f64,
    /// Window `N` of control outputs for `σ` (1..=1000).
    pub window: usize,
}

impl Default for RewardConfig {
    /// Terms reach 0 (the midpoint of `(−1, 1]`) at `|u_e| = 0.14 m/s`,
    /// `|ψ_e| = 0.35 rad` (20°) and a position error of 0.35 m.
    fn default() -> Self {
        Self { lambda: 1.0, k1: 5.0, k2: 2.0, k3: 2.0, k4: 5.0, w: 0.2, window: 10 }
    }
}

impl RewardConfig {
    pub fn validate(&self, prefix: &str) -> Result<(), TrackingError> {
        finite(&format!("{prefix}.lambda"), self.lambda)?;
        non_negative(&format!("{prefix}.k1"), self.k1)?;
        non_negative(&format!("{prefix}.k2"), self.k2)?;
        non_negative(&format!("{prefix}.k3"), self.k3)?;
        non_negative(&format!("{prefix}.k4"), self.k4)?;
        finite(&format!("{prefix}.w"), self.w)?;
        if !(1..=1000).contains(&self.window) {
            return Err(TrackingError::invalid(
                format!("{prefix}.window"),
                self.window,
                "an integer in 1..=1000",
            ));
        }
        Ok(())
    }

    /// Eq. 38.
    pub fn r1(&self, u_e: f64, psi_e: f64, x_e: f64, y_e: f64) -> f64 {
        self.lambda * (2.0 * (-self.k1 * u_e.abs()).exp() - 1.0)
            + (2.0 * (-self.k2 * psi_e.abs()).exp() - 1.0)
            + (2.0 * (-self.k3 * x_e.hypot(y_e)).exp() - 1.0)
    }

    /// Eq. 39.
    pub fn r2(&self, sigma_u: f64, sigma_r: f64) -> f64 {
        (-self.k4 * sigma_u.abs()).exp() + (-self.k4 * sigma_r.abs()).exp() - 1.0
    }

    /// Eq. 40.
    pub fn reward(&self, u_e: f64, psi_e: f64, x_e: f64, y_e: f64, sigma_u: f64, sigma_r: f64) -> f64 {
        self.r1(u_e, psi_e, x_e, y_e) + self.w * self.r2(sigma_u, sigma_r)
    }
}

/// The last `N` control outputs, for `σ_u` and `σ_r` of eq. 39. Allocated once.
#[derive(Debug, Clone)]
pub struct ControlWindow {
    buf: Vec<[f64; 2]>,
    head: usize,
    len: usize,
}

impl ControlWindow {
    pub fn new(capacity: usize) -> Self {
        Self { buf: vec![[0.0; 2]; capacity.max(1)], head: 0, len: 0 }
    }

    pub fn clear(&mut self) {
        self.head = 0;
        self.len = 0;
    }

    pub fn push(&mut self, a: [f64; 2]) {
        self.buf[self.head] = a;
        self.head = (self.head + 1) % self.buf.len();
        self.len = (self.len + 1).min(self.buf.len());
    }

    /// Population standard deviations `[σ_u, σ_r]` over the stored outputs (0 when empty).
    pub fn std(&self) -> [f64; 2] {
        if self.len == 0 {
            return [0.0; 2];
        }
        let n = self.len as f64;
        let items = &self.buf[..self.len.min(self.buf.len())];
        // While filling, the stored items are buf[0..len]; once full, all of buf.
        let mean: [f64; 2] = std::array::from_fn(|k| items.iter().map(|a| a[k]).sum::<f64>() / n);
        std::array::from_fn(|k| (items.iter().map(|a| (a[k] - mean[k]).powi(2)).sum::<f64>() / n).sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reward_formula_values() {
        let c = RewardConfig { lambda: 0.5, k1: 2.0, k2: 1.0, k3: 3.0, k4: 4.0, w: 0.3, window: 5 };
        // Perfect tracking, no jitter: r1 = λ + 1 + 1, r2 = 1.
        assert!((c.r1(0.0, 0.0, 0.0, 0.0) - 2.5).abs() < 1e-12);
        assert!((c.r2(0.0, 0.0) - 1.0).abs() < 1e-12);
        assert!((c.reward(0.0, 0.0, 0.0, 0.0, 0.0, 0.0) - 2.8).abs() < 1e-12);
        // Hand-computed: u_e = −0.1, ψ_e = 0.2, (x_e, y_e) = (0.3, −0.4) (distance 0.5).
        let r1 = 0.5 * (2.0 * (-0.2f64).exp() - 1.0)
            + (2.0 * (-0.2f64).exp() - 1.0)
            + (2.0 * (-1.5f64).exp() - 1.0);
        assert!((c.r1(-0.1, 0.2, 0.3, -0.4) - r1).abs() < 1e-12);
        assert!((r1 - 0.402_452_58).abs() < 1e-7, "{r1}");
        let r2 = (-0.4f64).exp() + (-0.8f64).exp() - 1.0;
        assert!((c.r2(0.1, -0.2) - r2).abs() < 1e-12);
        assert!((c.reward(-0.1, 0.2, 0.3, -0.4, 0.1, 0.2) - (r1 + 0.3 * r2)).abs() < 1e-12);
        // Huge errors: every term tends to −1.
        assert!((c.r1(1e3, 1e3, 1e3, 1e3) + 2.5).abs() < 1e-9);
    }

    #[test]
    fn control_window_std() {
        let mut w = ControlWindow::new(4);
        assert_eq!(w.std(), [0.0, 0.0]);
        w.push([1.0, 0.5]);
        assert_eq!(w.std(), [0.0, 0.0]);
        w.push([-1.0, 0.5]);
        assert!((w.std()[0] - 1.0).abs() < 1e-12 && w.std()[1] == 0.0);
        for a in [[0.2, 1.0], [0.4, -1.0], [0.6, 1.0], [0.8, -1.0]] {
            w.push(a);
        }
        // Only the last 4 remain: u = 0.2, 0.4, 0.6, 0.8 (σ = √0.05), r = ±1 (σ = 1).
        let s = w.std();
        assert!((s[0] - 0.05f64.sqrt()).abs() < 1e-12 && (s[1] - 1.0).abs() < 1e-12, "{s:?}");
        w.clear();
        assert_eq!(w.std(), [0.0, 0.0]);
    }
}
