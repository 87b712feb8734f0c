//! Errors of the trajectory-tracking simulator.
//!
//! The navigation simulator has its own `SimError`; the two are unified when the
//! branches merge. Every configuration error names the key, the value and the
//! allowed range, so a bad TOML file is fixed from the message alone.

use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum TrackingError {
    /// A configuration value is out of its allowed range.
    #[error("invalid tracking config: `{key}` = {value} (allowed: {allowed})")]
    InvalidConfig { key: String, value: String, allowed: String },
}

impl TrackingError {
    pub(crate) fn invalid(
        key: impl Into<String>,
        value: impl std::fmt::Display,
        allowed: impl Into<String>,
    ) -> Self {
        TrackingError::InvalidConfig { key: key.into(), value: value.to_string(), allowed: allowed.into() }
    }
}

/// `Ok` when `value` is finite and `> 0`.
pub(crate) fn positive(key: &str, value: f64) -> Result<(), TrackingError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(TrackingError::invalid(key, value, "finite and > 0"))
    }
}

/// `Ok` when `value` is finite and `≥ 0`.
pub(crate) fn non_negative(key: &str, value: f64) -> Result<(), TrackingError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(TrackingError::invalid(key, value, "finite and >= 0"))
    }
}

/// `Ok` when `value` is finite.
pub(crate) fn finite(key: &str, value: f64) -> Result<(), TrackingError> {
    if value.is_finite() { Ok(()) } else { Err(TrackingError::invalid(key, value, "a finite number")) }
}
