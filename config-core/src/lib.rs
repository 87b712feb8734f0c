//! roam's configuration machinery, shared by every crate that owns a section.
//!
//! * [`ConfigError`]: the one error type of configuration. It names where the value
//!   came from ([`Origin`]: a file, a `--set k=v`, the embedded default), the key path
//!   (`algo.td3.actor_lr`), the value and what is allowed.
//! * [`Validate`]: each crate implements it for its section (`roam_rl::config`,
//!   `roam_learner::LearnerConfig`, …) with the helpers of [`check`]; the composite
//!   configuration (`roam-config`) calls it with the section's [`KeyPath`].
//! * [`Layers`]: the embedded default (which doubles as the schema) ← a file ← each
//!   `--set`, with unknown keys, renamed keys and wrong types rejected while layering,
//!   and every leaf's [`Origin`] remembered so a later range error names its source.
//!
//! No roam dependency: the sections' crates depend on this one (docs/architecture.md).

pub mod check;
mod error;
mod key_path;
mod layers;
mod schema;
mod set;
mod suggest;

pub use error::{ConfigError, Origin, Problem};
pub use key_path::KeyPath;
pub use layers::Layers;
pub use schema::{KeyRule, Rules};
pub use set::parse_set;
pub use suggest::nearest;

/// A configuration section that checks its own values.
pub trait Validate {
    /// Checks every value of the section found at `at` (e.g. `algo`); an error names
    /// `at.join(key)`, the value and what is allowed.
    fn validate(&self, at: &KeyPath) -> Result<(), ConfigError>;
}
