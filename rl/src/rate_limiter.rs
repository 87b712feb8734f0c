//! A samples-per-insert rate limiter, as DeepMind Reverb's `SampleToInsertRatio`,
//! so the update-to-data ratio is a setting and not an accident of process speed.
//!
//! Here a "sample" is one learner update (one minibatch) and an "insert" one
//! transition, so `samples_per_insert` is the update-to-data ratio (TD3's usual 1.0:
//! one update per environment step). With `diff = inserts·spi − samples`:
//! - no sampling before `min_size` transitions were inserted;
//! - a sample is allowed while `diff − 1 ≥ spi·min_size − error_buffer`;
//! - an insert is allowed while the buffer is below `min_size` or
//!   `diff + spi ≤ spi·min_size + error_buffer`.
//!
//! The learner blocks (or the single-process trainer steps the env) when it may not
//! sample; actors block (back-pressure) when they may not insert. `error_buffer`
//! must be at least `max(1, spi)` or both sides could wait for each other.

use serde::{Deserialize, Serialize};

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum RateLimiterError {
    #[error("samples_per_insert = {0}: must be a finite number > 0")]
    Ratio(f64),
    #[error(
        "error_buffer = {got}: must be >= max(1, samples_per_insert) = {min}, or learner and actors deadlock"
    )]
    ErrorBuffer { got: f64, min: f64 },
}

/// The limiter's settings (the `[replay]` section of the config holds them).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RateLimiterConfig {
    /// Transitions inserted before the first update.
    pub min_size: usize,
    /// Updates per inserted transition (the update-to-data ratio).
    pub samples_per_insert: f64,
    /// How far the ratio may drift, in updates.
    pub error_buffer: f64,
}

impl Default for RateLimiterConfig {
    fn default() -> Self {
        Self { min_size: 1000, samples_per_insert: 1.0, error_buffer: 100.0 }
    }
}

#[derive(Debug, Clone)]
pub struct RateLimiter {
    cfg: RateLimiterConfig,
    inserts: u64,
    samples: u64,
    min_diff: f64,
    max_diff: f64,
}

impl RateLimiter {
    pub fn new(cfg: RateLimiterConfig) -> Result<Self, RateLimiterError> {
        let spi = cfg.samples_per_insert;
        if !(spi.is_finite() && spi > 0.0) {
            return Err(RateLimiterError::Ratio(spi));
        }
        let min = spi.max(1.0);
        if cfg.error_buffer.is_nan() || cfg.error_buffer < min {
            return Err(RateLimiterError::ErrorBuffer { got: cfg.error_buffer, min });
        }
        let offset = spi * cfg.min_size as f64;
        Ok(Self {
            cfg,
            inserts: 0,
            samples: 0,
            min_diff: offset - cfg.error_buffer,
            max_diff: offset + cfg.error_buffer,
        })
    }

    pub fn config(&self) -> &RateLimiterConfig {
        &self.cfg
    }

    fn diff(&self) -> f64 {
        self.inserts as f64 * self.cfg.samples_per_insert - self.samples as f64
    }

    pub fn can_sample(&self) -> bool {
        self.inserts >= self.cfg.min_size as u64 && self.diff() - 1.0 >= self.min_diff
    }

    pub fn can_insert(&self) -> bool {
        self.inserts < self.cfg.min_size as u64 || self.diff() + self.cfg.samples_per_insert <= self.max_diff
    }

    pub fn on_insert(&mut self, n: u64) {
        self.inserts += n;
    }

    pub fn on_sample(&mut self) {
        self.samples += 1;
    }

    pub fn inserts(&self) -> u64 {
        self.inserts
    }

    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// Restores the counters (checkpoint resume).
    pub fn restore(&mut self, inserts: u64, samples: u64) {
        self.inserts = inserts;
        self.samples = samples;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn drive(cfg: RateLimiterConfig, steps: u64) -> RateLimiter {
        let mut rl = RateLimiter::new(cfg).unwrap();
        for _ in 0..steps {
            assert!(rl.can_insert(), "insert blocked after {} inserts", rl.inserts());
            rl.on_insert(1);
            while rl.can_sample() {
                rl.on_sample();
            }
        }
        rl
    }

    #[test]
    fn ratio_is_held_after_min_size() {
        let rl =
            drive(RateLimiterConfig { min_size: 100, samples_per_insert: 1.0, error_buffer: 10.0 }, 1100);
        // Updates = inserts after min size (+ the error buffer's initial burst).
        assert!((rl.samples() as i64 - 1010).abs() <= 1, "{}", rl.samples());
        let rl =
            drive(RateLimiterConfig { min_size: 100, samples_per_insert: 0.25, error_buffer: 2.0 }, 1100);
        assert!((rl.samples() as f64 - 0.25 * 1000.0).abs() <= 3.0, "{}", rl.samples());
        let rl = drive(RateLimiterConfig { min_size: 10, samples_per_insert: 4.0, error_buffer: 8.0 }, 110);
        assert!((rl.samples() as f64 - 4.0 * 100.0).abs() <= 9.0, "{}", rl.samples());
    }

    #[test]
    fn nothing_before_min_size_and_inserts_block_when_learner_lags() {
        let mut rl =
            RateLimiter::new(RateLimiterConfig { min_size: 5, samples_per_insert: 1.0, error_buffer: 3.0 })
                .unwrap();
        for _ in 0..5 {
            assert!(!rl.can_sample());
            rl.on_insert(1);
        }
        assert!(rl.can_sample());
        let mut n = 0;
        while rl.can_insert() {
            rl.on_insert(1);
            n += 1;
        }
        assert_eq!(n, 3, "actors may run ahead by error_buffer inserts");
        assert!(rl.can_sample());
    }

    #[test]
    fn rejects_deadlocking_settings() {
        let e =
            RateLimiter::new(RateLimiterConfig { min_size: 1, samples_per_insert: 2.0, error_buffer: 1.0 });
        assert_eq!(e.unwrap_err(), RateLimiterError::ErrorBuffer { got: 1.0, min: 2.0 });
        let e =
            RateLimiter::new(RateLimiterConfig { min_size: 1, samples_per_insert: 0.0, error_buffer: 1.0 });
        assert_eq!(e.unwrap_err(), RateLimiterError::Ratio(0.0));
    }
}
