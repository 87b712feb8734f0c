//! Key checks of one layer against the schema (the embedded default): unknown keys
//! (with the nearest valid key), renamed keys, keys owned by another section, and
//! values of the wrong TOML type.
//!
//! Subtrees listed as *open* are left to the owning crate's serde type
//! (`deny_unknown_fields` there): their keys are optional and not all in the default
//! (`env.nav.map`, `transport.act`, …); [`crate::Layers::section`] turns serde's
//! complaints into the same errors.

use crate::{ConfigError, KeyPath, Problem, nearest};

/// What a key rule says about the keys it matches.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum KeyRule {
    /// The key was renamed to this one (`metrics.token_env` → `auth.token_env`).
    Renamed(String),
    /// The key belongs to another section (`algo.td3.hidden` → `network.hidden`).
    SetElsewhere(String),
    /// The key was removed; the text says why (`learner.ingest_threads`: nothing read it).
    Removed(String),
}

/// The schema's exceptions: open subtrees and rules for particular keys.
#[derive(Debug, Clone, Default)]
pub struct Rules {
    /// Subtrees whose keys the owning crate's serde type checks.
    pub open: Vec<String>,
    /// `(pattern, rule)`: a pattern is a dotted key where `*` matches one segment.
    pub keys: Vec<(String, KeyRule)>,
}

impl Rules {
    fn rule_for(&self, key: &KeyPath) -> Option<&KeyRule> {
        let segs: Vec<&str> = key.as_str().split('.').collect();
        self.keys.iter().find_map(|(pattern, rule)| {
            let pat: Vec<&str> = pattern.split('.').collect();
            let hit = pat.len() == segs.len() && pat.iter().zip(&segs).all(|(p, s)| *p == "*" || p == s);
            hit.then_some(rule)
        })
    }

    /// `key` is an open subtree or lies anywhere below one (`transport.shm.prefix`
    /// is below `transport`): the owning crate's serde type checks it.
    pub(crate) fn is_open(&self, key: &KeyPath) -> bool {
        let k = key.as_str();
        self.open
            .iter()
            .any(|o| k == o || k.strip_prefix(o.as_str()).is_some_and(|rest| rest.starts_with('.')))
    }
}

/// Checks every key of `user` (found at `at`) against `schema`.
pub(crate) fn check(
    user: &toml::Table,
    schema: &toml::Table,
    at: &KeyPath,
    rules: &Rules,
) -> Result<(), ConfigError> {
    for (k, v) in user {
        let key = at.join(k);
        match rules.rule_for(&key) {
            Some(KeyRule::Renamed(new)) => {
                return Err(ConfigError::new(Problem::Renamed { old: key, new: KeyPath::new(new.as_str()) }));
            }
            Some(KeyRule::SetElsewhere(owner)) => {
                let owner = KeyPath::new(owner.as_str());
                return Err(ConfigError::new(Problem::SetElsewhere { key, owner }));
            }
            Some(KeyRule::Removed(why)) => {
                return Err(ConfigError::new(Problem::Removed { key, why: why.clone() }));
            }
            None => {}
        }
        match schema.get(k) {
            // Inside an open subtree, or an open subtree the default leaves out.
            None if rules.is_open(at) => {}
            None if rules.is_open(&key) && v.is_table() => {}
            None if rules.is_open(&key) => return Err(wrong_type(&key, v, "a table (section)")),
            None => return Err(unknown(key, schema, at)),
            Some(expected) => check_value(v, expected, &key, rules)?,
        }
    }
    Ok(())
}

fn check_value(
    v: &toml::Value,
    expected: &toml::Value,
    key: &KeyPath,
    rules: &Rules,
) -> Result<(), ConfigError> {
    match (expected, v) {
        (toml::Value::Table(s), toml::Value::Table(u)) => check(u, s, key, rules),
        (toml::Value::Table(_), _) => Err(wrong_type(key, v, "a table (section)")),
        _ if same_type(expected, v) => Ok(()),
        _ => Err(wrong_type(key, v, &describe(expected))),
    }
}

fn unknown(key: KeyPath, schema: &toml::Table, at: &KeyPath) -> ConfigError {
    let allowed: Vec<String> = schema.keys().cloned().collect();
    let suggestion = nearest(key.leaf(), allowed.iter().map(String::as_str)).map(|s| at.join(s));
    ConfigError::new(Problem::UnknownKey { key, suggestion, allowed })
}

fn wrong_type(key: &KeyPath, v: &toml::Value, expected: &str) -> ConfigError {
    ConfigError::new(Problem::WrongType { key: key.clone(), value: v.to_string(), expected: expected.into() })
}

/// Whether `v` has the TOML type of the schema's `expected` (an integer is a number too).
fn same_type(expected: &toml::Value, v: &toml::Value) -> bool {
    use toml::Value::*;
    match (expected, v) {
        (Float(_), Integer(_) | Float(_)) => true,
        (Array(e), Array(a)) => e.first().is_none_or(|first| a.iter().all(|x| same_type(first, x))),
        _ => std::mem::discriminant(expected) == std::mem::discriminant(v),
    }
}

fn describe(expected: &toml::Value) -> String {
    let kind = match expected {
        toml::Value::String(_) => "a string",
        toml::Value::Integer(_) => "an integer",
        toml::Value::Float(_) => "a number",
        toml::Value::Boolean(_) => "true or false",
        toml::Value::Datetime(_) => "a date-time",
        toml::Value::Array(_) => "an array",
        toml::Value::Table(_) => "a table (section)",
    };
    format!("{kind}, like the default {expected}")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(s: &str) -> toml::Table {
        toml::from_str(s).unwrap()
    }

    #[test]
    fn unknown_renamed_elsewhere_and_wrong_type() {
        let schema = table(
            "[learner]\npublish_every = 50\nlog_every = 1\n[algo.td3]\ngamma = 0.99\n[env]\nkind = \"nav\"\n[metrics]\naddr = \"\"",
        );
        let rules = Rules {
            open: vec!["env.nav".into()],
            keys: vec![
                ("metrics.token_env".into(), KeyRule::Renamed("auth.token_env".into())),
                ("algo.*.hidden".into(), KeyRule::SetElsewhere("network.hidden".into())),
            ],
        };
        let root = KeyPath::root();
        let e = check(&table("[learner]\npublish_evry = 3"), &schema, &root, &rules).unwrap_err();
        assert_eq!(
            e.to_string(),
            "unknown key `learner.publish_evry`; did you mean `learner.publish_every`?"
        );
        let e = check(&table("[metrics]\ntoken_env = \"\""), &schema, &root, &rules).unwrap_err();
        assert_eq!(e.to_string(), "`metrics.token_env` was renamed to `auth.token_env`");
        let e = check(&table("[algo.td3]\nhidden = [3]"), &schema, &root, &rules).unwrap_err();
        assert!(e.to_string().contains("`network.hidden`"), "{e}");
        let e = check(&table("[learner]\nlog_every = \"many\""), &schema, &root, &rules).unwrap_err();
        assert!(e.to_string().contains("`learner.log_every` = \"many\": expected an integer"), "{e}");
        // A number where a float belongs, and any key in an open subtree, pass.
        check(&table("[algo.td3]\ngamma = 1\n[env.nav]\nbeams = 80"), &schema, &root, &rules).unwrap();
        // So does a key in a table nested below an open subtree (`transport.shm.prefix`
        // below `transport`), but not one in a sibling whose name starts the same.
        check(&table("[env.nav.map]\nyaml = \"m.yaml\""), &schema, &root, &rules).unwrap();
        let e = check(&table("[env.navx]\nbeams = 80"), &schema, &root, &rules).unwrap_err();
        assert!(matches!(e.problem, Problem::UnknownKey { .. }), "{e}");
        let e = check(&table("[env]\nnav = 3"), &schema, &root, &rules).unwrap_err();
        assert!(e.to_string().contains("expected a table"), "{e}");
        let e = check(&table("[env]\nkindd = 3"), &schema, &root, &rules).unwrap_err();
        assert!(matches!(e.problem, Problem::UnknownKey { .. }), "{e}");
    }
}
