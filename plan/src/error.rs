//! The one error type of `roam-plan`: bad configuration values and impossible
//! requests (a roadmap that cannot be sampled, a query point inside an obstacle,
//! matrices of the wrong shape). Every variant names the key/value and what would
//! have been allowed.

#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// A configuration value is outside its allowed range.
    #[error("invalid configuration: `{key}` = {value}; allowed: {allowed}")]
    Config { key: String, value: String, allowed: String },

    /// Free-space sampling ran out of attempts.
    #[error("roadmap sampling failed: {0}")]
    Sampling(String),

    /// A query point is not in free space.
    #[error("{what} {x:.3}, {y:.3} is not in free space (robot radius {radius} + clearance)")]
    NotFree { what: &'static str, x: f64, y: f64, radius: f64 },

    /// Matrix / vector dimensions disagree.
    #[error("shape mismatch: {what}: expected {expected}, got {got}")]
    Shape { what: String, expected: usize, got: usize },

    /// A probability table does not sum to one (or has negative entries).
    #[error("invalid distribution: {0}")]
    Distribution(String),
}

impl PlanError {
    pub(crate) fn config(key: &str, value: impl std::fmt::Display, allowed: &str) -> Self {
        PlanError::Config { key: key.to_string(), value: value.to_string(), allowed: allowed.to_string() }
    }
    pub(crate) fn shape(what: &str, expected: usize, got: usize) -> Self {
        PlanError::Shape { what: what.to_string(), expected, got }
    }
}
