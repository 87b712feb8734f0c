//! External disturbance acting on the tracking robot (docs/paper.md §9, paper §6).
//!
//! Per component `[F_x, F_y, τ]` the disturbance is
//!
//! ```text
//!   w_i(t) = c_i + a_i sin(2π f_i t + φ_i) + b_i(t)
//! ```
//!
//! a constant part `c`, a sinusoid and a first-order Gauss–Markov process `b`
//! (an Ornstein–Uhlenbeck process with stationary standard deviation
//! `random_std` and correlation time `random_time_constant`, sampled once per
//! control period with the exact discretisation
//! `b ← b·e^{−Δt/T} + σ·√(1 − e^{−2Δt/T})·n`, `n ~ N(0, 1)`, and held during the
//! RK4 sub-steps). The two force components are in the world frame by default
//! (a slope, wind or a dragged cable pushes the same way whatever the robot's
//! heading) and are rotated into the body frame inside the integrator; with
//! `frame = "body"` they are surge / sway forces. The torque needs no frame.
//!
//! Default magnitudes (all documented in `docs/architecture.md`): a constant push of
//! (1.5 N, −1.0 N), 1.8 N on the 10 kg robot — what a floor slope of about 1° exerts —
//! 0.5 N sinusoids, 0.3 N of coloured noise, and a 0.05 N·m yaw torque bias (uneven
//! wheel friction): the constant parts are 9 % of the force limit and 2.5 % of the
//! torque limit.

use super::error::{TrackingError, finite, non_negative, positive};
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, TAU};

/// Frame of the two force components of a [`Disturbance`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DisturbanceFrame {
    /// `[F_x, F_y]` in the world frame (rotated into the body frame by the heading).
    World,
    /// `[F_u, F_v]` along the robot's surge and sway axes.
    Body,
}

/// Configuration of the external disturbance; every array is `[F_x, F_y, τ]`
/// in N, N, N·m.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Disturbance {
    pub frame: DisturbanceFrame,
    /// Constant part `c`.
    pub constant: [f64; 3],
    /// Sinusoid amplitude `a`.
    pub amplitude: [f64; 3],
    /// Sinusoid frequency `f` \[Hz\].
    pub frequency: [f64; 3],
    /// Sinusoid phase `φ` \[rad\].
    pub phase: [f64; 3],
    /// Stationary standard deviation `σ` of the random (Gauss–Markov) part.
    pub random_std: [f64; 3],
    /// Correlation time `T` of the random part \[s\].
    pub random_time_constant: f64,
}

impl Default for Disturbance {
    fn default() -> Self {
        Self {
            frame: DisturbanceFrame::World,
            constant: [1.5, -1.0, 0.05],
            amplitude: [0.5, 0.5, 0.02],
            frequency: [0.1, 0.07, 0.2],
            phase: [0.0, FRAC_PI_2, 0.0],
            random_std: [0.3, 0.3, 0.02],
            random_time_constant: 1.0,
        }
    }
}

impl Disturbance {
    /// No disturbance at all.
    pub fn none() -> Self {
        Self {
            frame: DisturbanceFrame::World,
            constant: [0.0; 3],
            amplitude: [0.0; 3],
            frequency: [0.0; 3],
            phase: [0.0; 3],
            random_std: [0.0; 3],
            random_time_constant: 1.0,
        }
    }

    pub fn validate(&self, prefix: &str) -> Result<(), TrackingError> {
        for i in 0..3 {
            finite(&format!("{prefix}.constant[{i}]"), self.constant[i])?;
            non_negative(&format!("{prefix}.amplitude[{i}]"), self.amplitude[i])?;
            non_negative(&format!("{prefix}.frequency[{i}]"), self.frequency[i])?;
            finite(&format!("{prefix}.phase[{i}]"), self.phase[i])?;
            non_negative(&format!("{prefix}.random_std[{i}]"), self.random_std[i])?;
        }
        positive(&format!("{prefix}.random_time_constant"), self.random_time_constant)
    }

    /// Disturbance `[F_1, F_2, τ]` at time `t` with the current value `random` of the
    /// Gauss–Markov part, in this disturbance's [`frame`](Self::frame).
    #[inline]
    pub fn force_at(&self, t: f64, random: &[f64; 3]) -> [f64; 3] {
        std::array::from_fn(|i| {
            let sine = if self.amplitude[i] != 0.0 {
                self.amplitude[i] * (TAU * self.frequency[i] * t + self.phase[i]).sin()
            } else {
                0.0
            };
            self.constant[i] + sine + random[i]
        })
    }

    /// Disturbance `[w_u, w_v, w_r]` in the body frame at time `t`, heading `psi`.
    pub fn body_force(&self, t: f64, psi: f64, random: &[f64; 3]) -> [f64; 3] {
        let w = self.force_at(t, random);
        match self.frame {
            DisturbanceFrame::Body => w,
            DisturbanceFrame::World => {
                let (s, c) = psi.sin_cos();
                [c * w[0] + s * w[1], -s * w[0] + c * w[1], w[2]]
            }
        }
    }
}

/// The random (Gauss–Markov) part's state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RandomDisturbance {
    pub value: [f64; 3],
}

impl RandomDisturbance {
    /// Draws the value from the stationary distribution `N(0, σ²)`.
    pub fn reset(&mut self, d: &Disturbance, rng: &mut impl Rng) {
        for i in 0..3 {
            let n: f64 = rng.sample(StandardNormal);
            self.value[i] = d.random_std[i] * n;
        }
    }

    /// Advances by `dt` with the exact Ornstein–Uhlenbeck discretisation.
    pub fn advance(&mut self, d: &Disturbance, dt: f64, rng: &mut impl Rng) {
        let decay = (-dt / d.random_time_constant).exp();
        let gain = (1.0 - decay * decay).sqrt();
        for i in 0..3 {
            // Always draw, so the stream (and with it every later episode) does not
            // depend on which components are switched on.
            let n: f64 = rng.sample(StandardNormal);
            self.value[i] = self.value[i] * decay + d.random_std[i] * gain * n;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn world_force_is_rotated_into_body_frame() {
        let d = Disturbance { constant: [2.0, 0.0, 0.1], ..Disturbance::none() };
        let w = d.body_force(0.0, FRAC_PI_2, &[0.0; 3]);
        // Heading +y: a world +x push is a rightward (negative sway) push.
        assert!(w[0].abs() < 1e-12 && (w[1] + 2.0).abs() < 1e-12 && w[2] == 0.1, "{w:?}");
        let b = Disturbance { frame: DisturbanceFrame::Body, ..d };
        assert_eq!(b.body_force(0.0, FRAC_PI_2, &[0.0; 3]), [2.0, 0.0, 0.1]);
    }

    #[test]
    fn sinusoid_has_configured_amplitude_and_frequency() {
        let d = Disturbance {
            frame: DisturbanceFrame::Body,
            amplitude: [1.0, 0.0, 0.0],
            frequency: [0.5, 0.0, 0.0],
            ..Disturbance::none()
        };
        assert!((d.body_force(0.5, 0.0, &[0.0; 3])[0] - 1.0).abs() < 1e-12); // quarter period
        assert!(d.body_force(1.0, 0.0, &[0.0; 3])[0].abs() < 1e-12);
    }

    #[test]
    fn gauss_markov_has_stationary_std_and_correlation() {
        let d = Disturbance { random_std: [0.3, 0.0, 0.0], random_time_constant: 1.0, ..Disturbance::none() };
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut g = RandomDisturbance::default();
        g.reset(&d, &mut rng);
        let (n, dt) = (200_000, 0.1);
        let (mut sum2, mut lag) = (0.0, 0.0);
        let mut prev = g.value[0];
        for _ in 0..n {
            g.advance(&d, dt, &mut rng);
            sum2 += g.value[0] * g.value[0];
            lag += g.value[0] * prev;
            prev = g.value[0];
        }
        let var = sum2 / n as f64;
        assert!((var.sqrt() - 0.3).abs() < 0.01, "std {}", var.sqrt());
        let rho = lag / n as f64 / var;
        assert!((rho - (-dt).exp()).abs() < 0.01, "lag-1 correlation {rho}");
        assert_eq!(g.value[1], 0.0);
    }
}
