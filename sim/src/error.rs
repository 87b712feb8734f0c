//! The one error type of `roam-sim`: bad configuration, unreadable or malformed
//! scene / map files, and impossible episode set-ups. Every variant names what was
//! wrong (file, key, value) and what would have been allowed, so a user can fix the
//! input without reading the source. Variants are only ever added, never changed.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A configuration value is outside its allowed range.
    #[error("invalid configuration: `{key}` = {value}; allowed: {allowed}")]
    Config { key: String, value: String, allowed: String },

    /// A file could not be read at all.
    #[error("cannot read `{path}`: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// A file was read but its content is malformed; `key` names the field, line or
    /// element that is wrong.
    #[error("`{path}`: `{key}`: {message}")]
    Format { path: PathBuf, key: String, message: String },

    /// Buffers handed to a batched env have the wrong length, or envs disagree on
    /// their spaces.
    #[error("shape mismatch: {what}: expected {expected}, got {got}")]
    Shape { what: String, expected: usize, got: usize },

    /// Start/goal sampling found no valid pair (the scene is too cluttered for the
    /// clearance and distance bounds asked for).
    #[error("episode sampling failed: {0}")]
    Sampling(String),
}

impl SimError {
    pub(crate) fn config(key: &str, value: impl std::fmt::Display, allowed: &str) -> Self {
        SimError::Config { key: key.to_string(), value: value.to_string(), allowed: allowed.to_string() }
    }

    pub(crate) fn format(
        path: impl Into<PathBuf>,
        key: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        SimError::Format { path: path.into(), key: key.into(), message: message.into() }
    }
}

/// The tracking simulator's configuration errors are configuration errors of the
/// crate: `?` turns one into the other, key, value and allowed range intact.
impl From<crate::tracking::TrackingError> for SimError {
    fn from(e: crate::tracking::TrackingError) -> Self {
        match e {
            crate::tracking::TrackingError::InvalidConfig { key, value, allowed } => {
                SimError::Config { key, value, allowed }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracking_errors_convert_keeping_key_value_range() {
        let t = crate::tracking::TrackingError::InvalidConfig {
            key: "mass".into(),
            value: "-1".into(),
            allowed: "finite and > 0".into(),
        };
        let s: SimError = t.into();
        assert_eq!(s.to_string(), "invalid configuration: `mass` = -1; allowed: finite and > 0");
    }
}
