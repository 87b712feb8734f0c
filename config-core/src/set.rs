//! `--set section.key=value`: one override as a nested TOML table.

use crate::{ConfigError, Origin, Problem};

/// Parses `section.key=value` into `{section = {key = value}}`. The value is read as
/// a TOML value (`3`, `1e-3`, `true`, `"text"`, `[64, 64]`); anything else, such as a
/// bare word, is taken as a string (`--set env.kind=nav`).
pub fn parse_set(s: &str) -> Result<toml::Table, ConfigError> {
    let syntax = |m: &str| {
        ConfigError::new(Problem::Syntax { message: m.to_string() }).with_origin(Origin::Set(s.to_string()))
    };
    let (key, value) = s.split_once('=').ok_or_else(|| syntax("expected section.key=value"))?;
    let (key, value) = (key.trim(), value.trim());
    let parsed = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
        Ok(mut t) => t.remove("v").unwrap_or_else(|| toml::Value::String(value.to_string())),
        Err(_) => toml::Value::String(value.to_string()),
    };
    let parts: Vec<&str> = key.split('.').collect();
    if parts.len() < 2 || parts.iter().any(|p| p.is_empty()) {
        return Err(syntax("the key must be section.key (e.g. algo.td3.actor_lr)"));
    }
    let mut value = parsed;
    for p in parts.iter().rev() {
        let mut outer = toml::Table::new();
        outer.insert(p.to_string(), value);
        value = toml::Value::Table(outer);
    }
    match value {
        toml::Value::Table(t) => Ok(t),
        _ => Err(syntax("expected section.key=value")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_nest_and_bare_words_are_strings() {
        let t = parse_set("algo.td3.actor_lr=1e-3").unwrap();
        assert_eq!(t["algo"]["td3"]["actor_lr"].as_float(), Some(1e-3));
        let t = parse_set("env.kind = nav").unwrap();
        assert_eq!(t["env"]["kind"].as_str(), Some("nav"));
        let t = parse_set("network.hidden=[32, 32]").unwrap();
        assert_eq!(t["network"]["hidden"].as_array().map(Vec::len), Some(2));
        let e = parse_set("steps=3").unwrap_err().to_string();
        assert!(e.starts_with("--set steps=3: ") && e.contains("section.key"), "{e}");
        assert!(parse_set("run.steps").is_err());
    }
}
