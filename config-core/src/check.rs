//! Small range checks for [`crate::Validate`] implementations. Each takes the
//! section's path and the key, and on failure returns a [`ConfigError`] naming
//! `section.key`, the value and the allowed range, in one wording across crates.

use crate::{ConfigError, KeyPath};
use std::fmt::Display;

/// `Err(invalid)` unless `ok`.
pub fn ensure(
    ok: bool,
    at: &KeyPath,
    key: &str,
    value: impl Display,
    allowed: &str,
) -> Result<(), ConfigError> {
    if ok { Ok(()) } else { Err(ConfigError::invalid(at.join(key), value, allowed)) }
}

/// `lo <= v <= hi` (integers).
pub fn in_range<T: PartialOrd + Display + Copy>(
    at: &KeyPath,
    key: &str,
    v: T,
    lo: T,
    hi: T,
) -> Result<(), ConfigError> {
    ensure(lo <= v && v <= hi, at, key, v, &format!("{lo}..={hi}"))
}

/// `v >= min` (integers).
pub fn at_least<T: PartialOrd + Display + Copy>(
    at: &KeyPath,
    key: &str,
    v: T,
    min: T,
) -> Result<(), ConfigError> {
    ensure(v >= min, at, key, v, &format!(">= {min}"))
}

/// A finite number > 0.
pub fn positive<T: Into<f64> + Display + Copy>(at: &KeyPath, key: &str, v: T) -> Result<(), ConfigError> {
    let x: f64 = v.into();
    ensure(x.is_finite() && x > 0.0, at, key, v, "a finite number > 0")
}

/// A finite number >= 0.
pub fn non_negative<T: Into<f64> + Display + Copy>(at: &KeyPath, key: &str, v: T) -> Result<(), ConfigError> {
    let x: f64 = v.into();
    ensure(x.is_finite() && x >= 0.0, at, key, v, "a finite number >= 0")
}

/// A finite number in `[lo, hi]`.
pub fn within<T: Into<f64> + Display + Copy>(
    at: &KeyPath,
    key: &str,
    v: T,
    lo: f64,
    hi: f64,
) -> Result<(), ConfigError> {
    let x: f64 = v.into();
    ensure(x.is_finite() && lo <= x && x <= hi, at, key, v, &format!("[{lo}, {hi}]"))
}

/// A fraction: `[0, 1]`, or `(0, 1]` with `open_low`.
pub fn unit<T: Into<f64> + Display + Copy>(
    at: &KeyPath,
    key: &str,
    v: T,
    open_low: bool,
) -> Result<(), ConfigError> {
    let x: f64 = v.into();
    let low_ok = if open_low { x > 0.0 } else { x >= 0.0 };
    ensure(x.is_finite() && low_ok && x <= 1.0, at, key, v, if open_low { "(0, 1]" } else { "[0, 1]" })
}

/// An `IP:port` socket address.
pub fn socket_addr(at: &KeyPath, key: &str, v: &str) -> Result<(), ConfigError> {
    let ok = v.parse::<std::net::SocketAddr>().is_ok();
    ensure(ok, at, key, format!("{v:?}"), "an IP:port socket address, e.g. 127.0.0.1:9464")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_check_names_the_key_and_the_range() {
        let at = KeyPath::new("algo.td3");
        assert!(in_range(&at, "batch_size", 256, 1, 65536).is_ok());
        let e = in_range(&at, "policy_delay", 0u32, 1, 100).unwrap_err().to_string();
        assert_eq!(e, "`algo.td3.policy_delay` = 0; allowed: 1..=100");
        let e = unit(&at, "gamma", 1.5f32, false).unwrap_err().to_string();
        assert_eq!(e, "`algo.td3.gamma` = 1.5; allowed: [0, 1]");
        assert!(unit(&at, "tau", 0.0f32, true).is_err());
        assert!(positive(&at, "actor_lr", f32::NAN).is_err());
        assert!(non_negative(&at, "noise_clip", 0.0f32).is_ok());
        assert!(within(&at, "x", 2.0f64, 0.0, 1.0).is_err());
        assert!(at_least(&at, "n", 3u64, 1).is_ok());
        let e = socket_addr(&KeyPath::new("metrics"), "addr", "nowhere").unwrap_err().to_string();
        assert!(e.contains("`metrics.addr` = \"nowhere\""), "{e}");
    }
}
