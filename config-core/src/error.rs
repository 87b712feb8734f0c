//! [`ConfigError`]: what is wrong with a configuration, and where it came from.
//!
//! A section's `validate` does not know which layer set a value, so it returns an
//! error without an [`Origin`]; [`crate::Layers::attribute`] fills it in from the
//! layer that last set the key. Errors of the layering itself (unknown key, wrong
//! type, unreadable file) carry their origin from the start.

use crate::KeyPath;
use std::fmt;
use std::path::PathBuf;

/// Where a configuration value came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Origin {
    /// The `default.toml` embedded in the binary.
    Default,
    /// A file given with `--config` (or a run directory's `config.toml`).
    File(PathBuf),
    /// One `--set key=value` argument, as given.
    Set(String),
}

impl fmt::Display for Origin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Origin::Default => f.write_str("embedded default"),
            Origin::File(p) => write!(f, "{}", p.display()),
            Origin::Set(s) => write!(f, "--set {s}"),
        }
    }
}

/// What is wrong.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Problem {
    /// A value outside what the key allows.
    Invalid { key: KeyPath, value: String, allowed: String },
    /// A key the schema does not have; `suggestion` is the nearest valid key.
    UnknownKey { key: KeyPath, suggestion: Option<KeyPath>, allowed: Vec<String> },
    /// A key that was renamed: the configuration must use `new`.
    Renamed { old: KeyPath, new: KeyPath },
    /// A key of another section's struct that is set through `owner` instead.
    SetElsewhere { key: KeyPath, owner: KeyPath },
    /// A key that no longer exists; `why` says what to do instead.
    Removed { key: KeyPath, why: String },
    /// A value of the wrong TOML type (a string where a number belongs, …).
    WrongType { key: KeyPath, value: String, expected: String },
    /// A value the section's type cannot take (serde's `message`: an unknown enum
    /// variant, a number where a string belongs inside an open subtree, …).
    Malformed { key: KeyPath, value: String, message: String },
    /// The text is not TOML, or a `--set` is not `section.key=value`.
    Syntax { message: String },
    /// The file could not be read.
    Unreadable { message: String },
}

/// The one configuration error of roam.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigError {
    /// Where the offending value came from, once known.
    pub origin: Option<Origin>,
    pub problem: Problem,
}

impl ConfigError {
    /// `key` = `value` is outside `allowed` (e.g. "1..=1024", "a finite number > 0").
    pub fn invalid(key: KeyPath, value: impl fmt::Display, allowed: impl Into<String>) -> Self {
        Self::new(Problem::Invalid { key, value: value.to_string(), allowed: allowed.into() })
    }

    pub fn new(problem: Problem) -> Self {
        ConfigError { origin: None, problem }
    }

    /// The error with `origin` filled in, unless it already names one.
    pub fn with_origin(mut self, origin: Origin) -> Self {
        self.origin.get_or_insert(origin);
        self
    }

    /// The key the error is about, if it is about one.
    pub fn key(&self) -> Option<&KeyPath> {
        match &self.problem {
            Problem::Invalid { key, .. }
            | Problem::UnknownKey { key, .. }
            | Problem::SetElsewhere { key, .. }
            | Problem::WrongType { key, .. }
            | Problem::Malformed { key, .. }
            | Problem::Removed { key, .. } => Some(key),
            Problem::Renamed { old, .. } => Some(old),
            Problem::Syntax { .. } | Problem::Unreadable { .. } => None,
        }
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let from = |f: &mut fmt::Formatter<'_>| match &self.origin {
            Some(o) => write!(f, "{o}: "),
            None => Ok(()),
        };
        match &self.problem {
            Problem::UnknownKey { key, suggestion, allowed } => {
                write!(f, "unknown key `{key}`")?;
                if let Some(o) = &self.origin {
                    write!(f, " in {o}")?;
                }
                match suggestion {
                    Some(s) => write!(f, "; did you mean `{s}`?"),
                    None => write!(f, "; allowed here: {}", allowed.join(", ")),
                }
            }
            Problem::Invalid { key, value, allowed } => {
                from(f)?;
                write!(f, "`{key}` = {value}; allowed: {allowed}")
            }
            Problem::Renamed { old, new } => {
                from(f)?;
                write!(f, "`{old}` was renamed to `{new}`")
            }
            Problem::SetElsewhere { key, owner } => {
                from(f)?;
                write!(f, "`{key}` is set through `{owner}` (one value for every algorithm)")
            }
            Problem::WrongType { key, value, expected } => {
                from(f)?;
                write!(f, "`{key}` = {value}: expected {expected}")
            }
            Problem::Removed { key, why } => {
                from(f)?;
                write!(f, "`{key}` was removed: {why}")
            }
            Problem::Malformed { key, value, message } => {
                from(f)?;
                write!(f, "`{key}` = {value}: {message}")
            }
            Problem::Syntax { message } | Problem::Unreadable { message } => {
                from(f)?;
                f.write_str(message)
            }
        }
    }
}

impl std::error::Error for ConfigError {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_origin_key_value_and_allowed() {
        let e = ConfigError::invalid(KeyPath::new("algo.td3.gamma"), 1.5, "[0, 1]")
            .with_origin(Origin::Set("algo.td3.gamma=1.5".into()));
        assert_eq!(e.to_string(), "--set algo.td3.gamma=1.5: `algo.td3.gamma` = 1.5; allowed: [0, 1]");
        let e = ConfigError::new(Problem::UnknownKey {
            key: KeyPath::new("learner.publish_evry"),
            suggestion: Some(KeyPath::new("learner.publish_every")),
            allowed: vec![],
        })
        .with_origin(Origin::File("run.toml".into()));
        assert_eq!(
            e.to_string(),
            "unknown key `learner.publish_evry` in run.toml; did you mean `learner.publish_every`?"
        );
        let e = ConfigError::new(Problem::Renamed {
            old: KeyPath::new("metrics.token_env"),
            new: KeyPath::new("auth.token_env"),
        });
        assert_eq!(e.to_string(), "`metrics.token_env` was renamed to `auth.token_env`");
        // An origin once known is not overwritten by a later guess.
        let e = e.with_origin(Origin::Default).with_origin(Origin::Set("x=1".into()));
        assert_eq!(e.origin, Some(Origin::Default));
    }
}
