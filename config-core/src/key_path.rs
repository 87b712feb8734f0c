//! [`KeyPath`]: the dotted path of a configuration key (`algo.td3.actor_lr`), as the
//! user writes it in `--set` and as every [`crate::ConfigError`] names it.

use std::fmt;

/// A dotted key path; the empty path is the top level of the configuration.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct KeyPath(String);

impl KeyPath {
    /// The top level.
    pub fn root() -> Self {
        KeyPath(String::new())
    }

    /// A path from its dotted form (`"algo.td3"`).
    pub fn new(dotted: impl Into<String>) -> Self {
        KeyPath(dotted.into())
    }

    /// The path of `key` inside this one (`algo` + `kind` = `algo.kind`).
    pub fn join(&self, key: &str) -> KeyPath {
        if self.0.is_empty() { KeyPath(key.to_string()) } else { KeyPath(format!("{}.{key}", self.0)) }
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    pub fn is_root(&self) -> bool {
        self.0.is_empty()
    }

    /// The enclosing path (`algo.td3.gamma` → `algo.td3`); the root has none.
    pub fn parent(&self) -> Option<KeyPath> {
        if self.0.is_empty() {
            return None;
        }
        Some(self.0.rsplit_once('.').map_or_else(KeyPath::root, |(p, _)| KeyPath(p.to_string())))
    }

    /// The last segment (`algo.td3.gamma` → `gamma`).
    pub fn leaf(&self) -> &str {
        self.0.rsplit_once('.').map_or(self.0.as_str(), |(_, l)| l)
    }
}

impl fmt::Display for KeyPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(if self.0.is_empty() { "(top level)" } else { &self.0 })
    }
}

impl From<&str> for KeyPath {
    fn from(s: &str) -> Self {
        KeyPath::new(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn join_parent_leaf() {
        let p = KeyPath::root().join("algo").join("td3").join("gamma");
        assert_eq!(p.as_str(), "algo.td3.gamma");
        assert_eq!(p.leaf(), "gamma");
        assert_eq!(p.parent().unwrap().as_str(), "algo.td3");
        assert_eq!(KeyPath::new("algo").parent(), Some(KeyPath::root()));
        assert_eq!(KeyPath::root().parent(), None);
    }
}
