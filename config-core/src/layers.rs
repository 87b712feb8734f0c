//! [`Layers`]: the embedded default ← a file ← each `--set`, merged into one TOML
//! table. Each layer is checked against the schema (the default) before it is
//! merged, and the layer that last set each leaf is remembered, so that an error a
//! section's `validate` returns later can name the file or `--set` it came from.

use crate::schema::{self, Rules};
use crate::{ConfigError, KeyPath, Origin, Problem, nearest, parse_set};
use serde::de::DeserializeOwned;
use std::collections::BTreeMap;
use std::path::Path;

/// The merged configuration table and where each of its leaves came from.
#[derive(Debug, Clone)]
pub struct Layers {
    merged: toml::Table,
    schema: toml::Table,
    rules: Rules,
    /// Leaf path → (layer number, origin); the number orders the layers.
    origins: BTreeMap<String, (usize, Origin)>,
    layer: usize,
}

impl Layers {
    /// Starts from the embedded default, which is also the schema.
    pub fn new(default_toml: &str, rules: Rules) -> Result<Self, ConfigError> {
        let schema: toml::Table = parse(default_toml, &Origin::Default)?;
        let mut layers = Layers {
            merged: toml::Table::new(),
            schema: schema.clone(),
            rules,
            origins: BTreeMap::new(),
            layer: 0,
        };
        layers.merge(schema, Origin::Default);
        Ok(layers)
    }

    /// Adds a TOML file (`--config`, or a run directory's `config.toml`).
    pub fn add_file(&mut self, path: &Path) -> Result<(), ConfigError> {
        let origin = Origin::File(path.to_path_buf());
        let text = std::fs::read_to_string(path).map_err(|e| {
            ConfigError::new(Problem::Unreadable { message: format!("cannot read the file: {e}") })
                .with_origin(origin.clone())
        })?;
        self.add(parse(&text, &origin)?, origin)
    }

    /// Adds one `--set section.key=value`.
    pub fn add_set(&mut self, set: &str) -> Result<(), ConfigError> {
        self.add(parse_set(set)?, Origin::Set(set.to_string()))
    }

    /// Checks `table` against the schema and merges it over the layers so far.
    pub fn add(&mut self, table: toml::Table, origin: Origin) -> Result<(), ConfigError> {
        schema::check(&table, &self.schema, &KeyPath::root(), &self.rules)
            .map_err(|e| e.with_origin(origin.clone()))?;
        self.merge(table, origin);
        Ok(())
    }

    /// The merged table.
    pub fn table(&self) -> &toml::Table {
        &self.merged
    }

    /// Deserializes the subtree at `at` (the root for the whole configuration) into
    /// `T`; serde's complaints become [`ConfigError`]s naming the key and its origin.
    pub fn section<T: DeserializeOwned>(&self, at: &KeyPath) -> Result<T, ConfigError> {
        let sub = self.subtree(at).cloned().unwrap_or_default();
        let text = toml::to_string(&sub).map_err(|e| self.syntax(at, e.to_string()))?;
        toml::from_str(&text).map_err(|e| self.attribute(self.serde_error(at, &sub, &text, &e)))
    }

    /// The layer that last set `key`: the key itself, else the latest layer that set
    /// something under it, else the layer that set the table holding it.
    pub fn origin_of(&self, key: &KeyPath) -> Origin {
        if let Some((_, o)) = self.origins.get(key.as_str()) {
            return o.clone();
        }
        let prefix = format!("{}.", key.as_str());
        let below = self.origins.iter().filter(|(k, _)| k.starts_with(&prefix) || key.is_root());
        if let Some((_, (_, o))) = below.max_by_key(|(_, (n, _))| *n) {
            return o.clone();
        }
        key.parent().map_or(Origin::Default, |p| self.origin_of(&p))
    }

    /// `e` with the origin of its key filled in.
    pub fn attribute(&self, e: ConfigError) -> ConfigError {
        let origin = e.key().map_or(Origin::Default, |k| self.origin_of(k));
        e.with_origin(origin)
    }

    fn subtree(&self, at: &KeyPath) -> Option<&toml::Table> {
        let mut t = &self.merged;
        for seg in at.as_str().split('.').filter(|s| !s.is_empty()) {
            t = t.get(seg)?.as_table()?;
        }
        Some(t)
    }

    fn merge(&mut self, over: toml::Table, origin: Origin) {
        self.layer += 1;
        let mut leaves = Vec::new();
        collect_leaves(&over, &KeyPath::root(), &mut leaves);
        for leaf in leaves {
            self.origins.insert(leaf.as_str().to_string(), (self.layer, origin.clone()));
        }
        merge(&mut self.merged, over);
    }

    fn syntax(&self, at: &KeyPath, message: String) -> ConfigError {
        ConfigError::new(Problem::Syntax { message: format!("[{at}]: {message}") })
            .with_origin(self.origin_of(at))
    }

    /// Maps a serde error on `text` (the subtree `sub` at `at`) to the key it is about.
    fn serde_error(&self, at: &KeyPath, sub: &toml::Table, text: &str, e: &toml::de::Error) -> ConfigError {
        let message = e.message().to_string();
        let spanned = e.span().and_then(|s| key_at(text, s.start)).map(|rel| join_dotted(at, &rel));
        if let Some((field, expected)) = unknown_field(&message) {
            let key = spanned.or_else(|| find_key(sub, at, &field)).unwrap_or_else(|| at.join(&field));
            let suggestion = nearest(&field, expected.iter().map(String::as_str))
                .map(|s| key.parent().unwrap_or_default().join(s));
            return ConfigError::new(Problem::UnknownKey { key, suggestion, allowed: expected });
        }
        let key = spanned.unwrap_or_else(|| at.clone());
        let value = find_value(sub, at, &key).map_or_else(|| "(this section)".to_string(), |v| v.to_string());
        ConfigError::new(Problem::Malformed { key, value, message })
    }
}

fn parse(text: &str, origin: &Origin) -> Result<toml::Table, ConfigError> {
    toml::from_str(text).map_err(|e| {
        ConfigError::new(Problem::Syntax { message: format!("not valid TOML: {e}") })
            .with_origin(origin.clone())
    })
}

/// Deep-merges `over` into `base` (tables merge key by key, anything else replaces).
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

fn collect_leaves(t: &toml::Table, at: &KeyPath, out: &mut Vec<KeyPath>) {
    for (k, v) in t {
        match v {
            toml::Value::Table(sub) => collect_leaves(sub, &at.join(k), out),
            _ => out.push(at.join(k)),
        }
    }
}

/// The full path of the first key named `leaf` under `at` (depth first).
fn find_key(t: &toml::Table, at: &KeyPath, leaf: &str) -> Option<KeyPath> {
    if t.contains_key(leaf) {
        return Some(at.join(leaf));
    }
    t.iter().find_map(|(k, v)| v.as_table().and_then(|sub| find_key(sub, &at.join(k), leaf)))
}

fn find_value<'a>(t: &'a toml::Table, at: &KeyPath, key: &KeyPath) -> Option<&'a toml::Value> {
    let rest = key.as_str().strip_prefix(at.as_str()).unwrap_or(key.as_str()).trim_start_matches('.');
    let mut segs = rest.split('.');
    let mut v = t.get(segs.next()?)?;
    for s in segs {
        v = v.as_table()?.get(s)?;
    }
    Some(v)
}

/// The dotted key (relative to the text's top) of the `key = value` line holding
/// byte `pos` of `text`, as `toml::to_string` writes tables: `[a.b]` headers, then
/// `key = value` lines.
fn key_at(text: &str, pos: usize) -> Option<String> {
    let pos = pos.min(text.len());
    let start = text[..pos].rfind('\n').map_or(0, |i| i + 1);
    let line = text[start..].lines().next()?;
    let (key, _) = line.split_once('=')?;
    let key = key.trim().trim_matches('"');
    let header = text[..start].lines().rev().find_map(|l| {
        let l = l.trim();
        l.strip_prefix('[').and_then(|h| h.strip_suffix(']')).map(|h| h.trim_matches(['[', ']']).to_string())
    });
    Some(match header {
        Some(h) if !h.is_empty() => format!("{h}.{key}"),
        _ => key.to_string(),
    })
}

fn join_dotted(at: &KeyPath, rel: &str) -> KeyPath {
    rel.split('.').fold(at.clone(), |p, seg| p.join(seg.trim_matches('"')))
}

/// serde's "unknown field `x`, expected one of `a`, `b`" (or "expected `a`").
fn unknown_field(message: &str) -> Option<(String, Vec<String>)> {
    let rest = message.strip_prefix("unknown field `")?;
    let (field, rest) = rest.split_once('`')?;
    let expected = rest.split('`').skip(1).step_by(2).map(str::to_string).collect();
    Some((field.to_string(), expected))
}

#[cfg(test)]
mod tests {
    use super::*;

    const DEFAULT: &str = "[run]\nsteps = 10\nseed = 0\n[env]\nkind = \"nav\"\n[env.nav]\nbeams = 60\n";

    #[derive(serde::Deserialize, Debug)]
    #[serde(deny_unknown_fields)]
    struct Nav {
        beams: usize,
        #[serde(default)]
        map: Option<String>,
    }

    fn layers() -> Layers {
        Layers::new(DEFAULT, Rules { open: vec!["env.nav".into()], keys: vec![] }).unwrap()
    }

    #[test]
    fn later_layers_win_and_remember_their_origin() {
        let mut l = layers();
        l.add_set("run.steps=20").unwrap();
        l.add(toml::from_str("[env.nav]\nmap = \"m.yaml\"").unwrap(), Origin::File("c.toml".into())).unwrap();
        assert_eq!(l.table()["run"]["steps"].as_integer(), Some(20));
        assert_eq!(l.origin_of(&KeyPath::new("run.steps")), Origin::Set("run.steps=20".into()));
        assert_eq!(l.origin_of(&KeyPath::new("run.seed")), Origin::Default);
        assert_eq!(l.origin_of(&KeyPath::new("env.nav")), Origin::File("c.toml".into()));
        let nav: Nav = l.section(&KeyPath::new("env.nav")).unwrap();
        assert_eq!((nav.beams, nav.map.as_deref()), (60, Some("m.yaml")));
    }

    #[test]
    fn serde_errors_in_open_subtrees_name_the_key_and_the_origin() {
        let mut l = layers();
        l.add_set("env.nav.beamz=3").unwrap();
        let e = l.section::<Nav>(&KeyPath::new("env.nav")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "unknown key `env.nav.beamz` in --set env.nav.beamz=3; did you mean `env.nav.beams`?"
        );
        let mut l = layers();
        l.add_set("env.nav.map=3").unwrap();
        let e = l.section::<Nav>(&KeyPath::new("env.nav")).unwrap_err().to_string();
        assert!(e.starts_with("--set env.nav.map=3: `env.nav.map` = 3: invalid type"), "{e}");
    }

    #[test]
    fn a_file_that_is_not_toml_or_not_there_is_named() {
        let mut l = layers();
        let e = l.add_file(Path::new("/nonexistent/roam.toml")).unwrap_err().to_string();
        assert!(e.starts_with("/nonexistent/roam.toml: cannot read"), "{e}");
        let e = Layers::new("[run", Rules::default()).unwrap_err().to_string();
        assert!(e.starts_with("embedded default: not valid TOML"), "{e}");
    }
}
