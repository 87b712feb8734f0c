//! Wheel-speed vibration of an evaluated run: the paper's TD3 controller, which
//! keeps learning online, shows wheel-speed vibration; these figures measure it for
//! any controller from its [`TrackingSample`]s after the convergence time.
//!
//! - `wheel_error_rms`: RMS of both wheels' speed errors (reference − actual).
//! - `wheel_accel_reversals_per_s`: sign changes per second of each wheel speed's
//!   first difference `ω_k − ω_{k−1}` (the wheel acceleration reversing), mean of
//!   the two wheels. A smooth run reverses a few times per lap; a chattering one up
//!   to once per control period (10/s at 0.1 s).
//! - `command_reversals_per_s`: the same for the wheel commands, the normalised
//!   action seen per wheel (`a_u ∓ a_r`, left / right): how often the controller
//!   reverses the change of what it asks of each wheel.
//! - `wheel_error_high_freq_share`: the share of the wheel-speed errors' variance
//!   (mean removed, both wheels) at frequencies ≥ 1 Hz, from their discrete Fourier
//!   transform (the Nyquist frequency is 5 Hz at 0.1 s): a spectrum summary, 0 for
//!   a slow drift, near 1 for chatter.
//!
//! Differences with `|d| ≤ 1e-12` count as no change (they keep the previous sign),
//! so a constant signal has no sign change.

use super::evaluate::TrackingSample;

/// Frequency above which wheel-speed error power counts as vibration \[Hz\].
pub const HIGH_FREQ_HZ: f64 = 1.0;

/// A difference at most this large (in absolute value) has no sign.
const ZERO: f64 = 1e-12;

#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Vibration {
    pub wheel_error_rms: f64,
    pub wheel_accel_reversals_per_s: f64,
    pub command_reversals_per_s: f64,
    pub wheel_error_high_freq_share: f64,
}

/// Sign changes of the first difference of `xs` (differences of magnitude ≤ 1e-12
/// keep the previous sign).
pub fn difference_sign_changes(xs: &[f64]) -> usize {
    let mut last = 0.0f64;
    let mut changes = 0;
    for w in xs.windows(2) {
        let d = w[1] - w[0];
        if d.abs() <= ZERO {
            continue;
        }
        if last != 0.0 && d.signum() != last {
            changes += 1;
        }
        last = d.signum();
    }
    changes
}

/// The share of the variance of `xs` (mean removed) at frequencies ≥ `f_min` \[Hz\]
/// for samples `dt` apart, by a direct DFT (O(n²): a few hundred samples here);
/// 0 for fewer than 2 samples or a constant signal.
pub fn high_frequency_share(xs: &[f64], dt: f64, f_min: f64) -> f64 {
    let n = xs.len();
    if n < 2 {
        return 0.0;
    }
    let mean = xs.iter().sum::<f64>() / n as f64;
    let (mut total, mut high) = (0.0, 0.0);
    // One-sided spectrum: bins 1..=n/2 (bin 0 is the removed mean).
    for k in 1..=n / 2 {
        let (mut re, mut im) = (0.0, 0.0);
        for (j, x) in xs.iter().enumerate() {
            let phase = std::f64::consts::TAU * (k * j) as f64 / n as f64;
            re += (x - mean) * phase.cos();
            im -= (x - mean) * phase.sin();
        }
        let power = re * re + im * im;
        total += power;
        if k as f64 / (n as f64 * dt) >= f_min {
            high += power;
        }
    }
    if total <= 0.0 { 0.0 } else { high / total }
}

/// The vibration figures of `samples` with `t ≥ convergence_time`, `dt` apart.
pub fn vibration(samples: &[TrackingSample], convergence_time: f64, dt: f64) -> Vibration {
    let kept: Vec<&TrackingSample> = samples.iter().filter(|s| s.t >= convergence_time - 1e-9).collect();
    if kept.len() < 2 {
        return Vibration::default();
    }
    let seconds = (kept.len() - 1) as f64 * dt;
    let col = |f: fn(&TrackingSample) -> f64| kept.iter().map(|s| f(s)).collect::<Vec<f64>>();
    let (err_l, err_r) =
        (col(|s| s.wheel_left_ref - s.wheel_left), col(|s| s.wheel_right_ref - s.wheel_right));
    let rms = ((err_l.iter().chain(&err_r).map(|e| e * e).sum::<f64>()) / (2 * kept.len()) as f64).sqrt();
    let per_s = |a: &[f64], b: &[f64]| {
        (difference_sign_changes(a) + difference_sign_changes(b)) as f64 / (2.0 * seconds)
    };
    let (cmd_l, cmd_r) = (col(|s| s.action_u - s.action_r), col(|s| s.action_u + s.action_r));
    let high = 0.5
        * (high_frequency_share(&err_l, dt, HIGH_FREQ_HZ) + high_frequency_share(&err_r, dt, HIGH_FREQ_HZ));
    Vibration {
        wheel_error_rms: rms,
        wheel_accel_reversals_per_s: per_s(&col(|s| s.wheel_left), &col(|s| s.wheel_right)),
        command_reversals_per_s: per_s(&cmd_l, &cmd_r),
        wheel_error_high_freq_share: high,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sign_changes_of_known_signals() {
        // Constant and monotone: none.
        assert_eq!(difference_sign_changes(&[1.0; 10]), 0);
        assert_eq!(difference_sign_changes(&[0.0, 1.0, 2.0, 2.0, 3.0]), 0);
        // Alternating ±1: every difference flips, n − 2 changes.
        let alt: Vec<f64> = (0..20).map(|k| if k % 2 == 0 { 1.0 } else { -1.0 }).collect();
        assert_eq!(difference_sign_changes(&alt), 18);
        // A flat stretch keeps the sign: up, flat, down is one change.
        assert_eq!(difference_sign_changes(&[0.0, 1.0, 1.0, 1.0, 0.0]), 1);
        // A 0.5 Hz sine at 10 Hz over 10 s (the phase keeps samples off the extrema):
        // its difference reverses at each of the 10 extrema.
        let sine: Vec<f64> =
            (0..=100).map(|k| (std::f64::consts::TAU * 0.5 * k as f64 * 0.1 + 0.3).sin()).collect();
        assert_eq!(difference_sign_changes(&sine), 10);
    }

    #[test]
    fn high_frequency_share_separates_drift_from_chatter() {
        let dt = 0.1;
        let t = |k: usize| k as f64 * dt;
        // 0.2 Hz (2 cycles in 10 s, on a bin) only: no power at ≥ 1 Hz.
        let slow: Vec<f64> = (0..100).map(|k| (std::f64::consts::TAU * 0.2 * t(k)).sin()).collect();
        assert!(high_frequency_share(&slow, dt, 1.0) < 1e-12);
        // Alternating ±1 is all at 5 Hz.
        let alt: Vec<f64> = (0..100).map(|k| if k % 2 == 0 { 1.0 } else { -1.0 }).collect();
        assert!((high_frequency_share(&alt, dt, 1.0) - 1.0).abs() < 1e-12);
        // Equal amplitudes at 0.2 Hz and 2 Hz: half the power each.
        let mix: Vec<f64> = (0..100)
            .map(|k| (std::f64::consts::TAU * 0.2 * t(k)).sin() + (std::f64::consts::TAU * 2.0 * t(k)).sin())
            .collect();
        assert!((high_frequency_share(&mix, dt, 1.0) - 0.5).abs() < 1e-9);
        assert_eq!(high_frequency_share(&[3.0; 50], dt, 1.0), 0.0);
    }

    #[test]
    fn vibration_of_synthetic_samples() {
        // 11 samples 0.1 s apart (1 s): the left wheel alternates around the
        // reference, the right one is exact; the command alternates too.
        let samples: Vec<TrackingSample> = (0..11)
            .map(|k| {
                let s = if k % 2 == 0 { 1.0 } else { -1.0 };
                TrackingSample {
                    t: k as f64 * 0.1,
                    wheel_left: 10.0 + s,
                    wheel_left_ref: 10.0,
                    wheel_right: 10.0,
                    wheel_right_ref: 10.0,
                    action_u: 0.5 * s,
                    ..Default::default()
                }
            })
            .collect();
        let v = vibration(&samples, 0.0, 0.1);
        // Left: 9 changes in 1 s, right: none → mean 4.5/s. Commands: both wheels 9/s.
        assert!((v.wheel_accel_reversals_per_s - 4.5).abs() < 1e-9, "{v:?}");
        assert!((v.command_reversals_per_s - 9.0).abs() < 1e-9, "{v:?}");
        // Errors: left ±1, right 0 → RMS √(11 / 22).
        assert!((v.wheel_error_rms - 0.5f64.sqrt()).abs() < 1e-12, "{v:?}");
        // Convergence time drops the first half: 6 samples, 0.5 s.
        let v = vibration(&samples, 0.5, 0.1);
        assert!((v.wheel_accel_reversals_per_s - 4.0 / (2.0 * 0.5)).abs() < 1e-9, "{v:?}");
    }
}
