//! The `[env.nav]` and `[env.tracking]` sections as [`Validate`]: the simulators'
//! own range checks ([`NavConfig::validate`], [`TrackingConfig::validate`], which
//! their constructors also run) reported as a [`ConfigError`] at the section's key
//! path, so `env.nav.beams = 0` names `env.nav.beams`, the value and what is allowed.

use crate::error::SimError;
use crate::nav::NavConfig;
use crate::tracking::TrackingConfig;
use roam_config_core::{ConfigError, KeyPath, Validate};

impl Validate for NavConfig {
    fn validate(&self, at: &KeyPath) -> Result<(), ConfigError> {
        NavConfig::validate(self).map_err(|e| at_key(at, e))
    }
}

impl Validate for TrackingConfig {
    fn validate(&self, at: &KeyPath) -> Result<(), ConfigError> {
        TrackingConfig::validate(self).map_err(|e| at_key(at, e.into()))
    }
}

/// The simulator's error at `at`: a range error keeps its key (relative to the
/// section), value and allowed range; anything else is reported at the section.
fn at_key(at: &KeyPath, e: SimError) -> ConfigError {
    match e {
        SimError::Config { key, value, allowed } => ConfigError::invalid(at.join(&key), value, allowed),
        other => ConfigError::invalid(at.clone(), "(this section)", other.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sim_errors_name_the_full_key() {
        let nav = NavConfig { beams: 0, ..NavConfig::default() };
        let e = Validate::validate(&nav, &KeyPath::new("env.nav")).unwrap_err().to_string();
        assert_eq!(e, "`env.nav.beams` = 0; allowed: 1 ..= 4096");
        let mut t = TrackingConfig::default();
        t.robot.mass = -1.0;
        let e = Validate::validate(&t, &KeyPath::new("env.tracking")).unwrap_err().to_string();
        assert!(e.starts_with("`env.tracking.robot.mass` = -1"), "{e}");
        Validate::validate(&NavConfig::default(), &KeyPath::new("env.nav")).unwrap();
    }
}
