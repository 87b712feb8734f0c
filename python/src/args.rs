//! Python keyword arguments → roam configuration overrides: each value becomes the
//! TOML value its `--set` would carry (bool, int, float, str, lists and dicts of
//! them), so `beams=20` is exactly `--set env.nav.beams=20`. Anything else is a
//! `TypeError` naming the key.

use crate::env_section::EnvKind;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

/// The env kind named by `kind` (`nav`, `tracking`, `pendulum`).
pub fn kind(kind: &str) -> PyResult<EnvKind> {
    match kind {
        "nav" => Ok(EnvKind::Nav),
        "tracking" => Ok(EnvKind::Tracking),
        "pendulum" => Ok(EnvKind::Pendulum),
        other => Err(PyValueError::new_err(format!("env kind {other:?}; allowed: nav, tracking, pendulum"))),
    }
}

/// `(key, value)` for every item of `overrides` (keys as given).
pub fn overrides(overrides: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<(String, toml::Value)>> {
    let Some(d) = overrides else { return Ok(Vec::new()) };
    let mut out = Vec::with_capacity(d.len());
    for (k, v) in d.iter() {
        let key: String =
            k.extract().map_err(|_| PyTypeError::new_err("configuration keys must be strings"))?;
        let value = to_toml(&v).map_err(|what| {
            PyTypeError::new_err(format!(
                "`{key}` = {what}: allowed: bool, int, float, str, or lists/dicts of them"
            ))
        })?;
        out.push((key, value));
    }
    Ok(out)
}

/// The TOML value of a Python value; on failure, what the value was.
fn to_toml(v: &Bound<'_, PyAny>) -> Result<toml::Value, String> {
    let bad = || v.repr().map(|r| r.to_string()).unwrap_or_else(|_| "(unprintable)".into());
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract().map_err(|_| bad())?));
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(toml::Value::Integer(v.extract().map_err(|_| bad())?));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract().map_err(|_| bad())?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract().map_err(|_| bad())?));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items: Vec<Bound<'_, PyAny>> = v.extract().map_err(|_| bad())?;
        return items.iter().map(to_toml).collect::<Result<Vec<_>, _>>().map(toml::Value::Array);
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, x) in d.iter() {
            t.insert(k.extract().map_err(|_| bad())?, to_toml(&x)?);
        }
        return Ok(toml::Value::Table(t));
    }
    Err(bad())
}
