//! [`Spec`]: which environment to build and with which settings, resolved by roam's
//! own configuration layering ([`EnvSection::load`]: the embedded
//! `config/default.toml` ← an optional TOML file ← one `--set` per keyword), so the
//! Python keywords are exactly the `[env]` / `[env.nav]` / `[env.tracking]` keys of
//! the TOML config, with the same defaults, validation and error messages (the key,
//! the value, what is allowed, the nearest known key). Pure Rust: the Python classes
//! only turn keyword arguments into `(key, toml::Value)` pairs.

use crate::env_section::{EnvKind, EnvSection};
use crate::envs::AnyEnv;
use roam_rl::reducer::{Reducer, ReductionSpec};
use roam_rl::reduction::StateReducer;
use roam_sim::tracking::TrackingEnv;
use roam_sim::{BoxSpace, Env, NavEnv, Pendulum, PendulumConfig};
use std::path::Path;

/// Keys of `[env]` itself (`nmf` is the `[env.nmf]` table: `nmf={"scans": 300}`);
/// every other keyword belongs to the simulator's section.
const ENV_KEYS: [&str; 5] = ["scene", "laser_bins", "laser_beams", "reduction", "nmf"];

/// A resolved environment configuration: what to build, how to reduce its
/// observation, and the spaces the Python side declares.
#[derive(Debug, Clone)]
pub struct Spec {
    pub kind: EnvKind,
    pub config: EnvSection,
    /// The laser reduction (`env.laser_bins` > 0, `env.reduction`), as the actor role applies it.
    pub pool: Option<Reducer>,
    /// Observation space after the reduction, from `roam_sim::bounds` (true bounds).
    pub obs_space: BoxSpace,
    /// The env's own action space (what it clips actions to).
    pub act_space: BoxSpace,
}

/// The full key path of a keyword for an env of `kind`: `env.*` as given, the
/// `[env]` keys under `env`, anything else under the simulator's section.
pub fn key_path(kind: EnvKind, key: &str) -> String {
    if key.starts_with("env.") {
        key.to_string()
    } else if ENV_KEYS.contains(&key) || kind == EnvKind::Pendulum {
        format!("env.{key}")
    } else {
        format!("env.{}.{key}", kind.as_str())
    }
}

impl Spec {
    /// Loads the configuration for `kind` from `file` (if any) and `overrides`
    /// (keyword, value), validates it and checks that the env can be built.
    pub fn resolve(
        kind: EnvKind,
        file: Option<&Path>,
        overrides: &[(String, toml::Value)],
    ) -> Result<Spec, String> {
        let mut sets = vec![format!("env.kind={}", kind.as_str())];
        for (key, value) in overrides {
            if key == "kind" || key == "env.kind" {
                return Err(format!("`env.kind` is fixed by the environment id ({})", kind.as_str()));
            }
            sets.push(format!("{}={value}", key_path(kind, key)));
        }
        let config = EnvSection::load(file, &sets).map_err(|e| e.to_string())?;
        let probe = build_one(kind, &config)?;
        let raw = probe.observation_space().dim();
        let spec = (config.laser_bins() > 0).then(|| ReductionSpec {
            kind: config.reduction,
            beams: config.laser_beams(),
            bins: config.laser_bins(),
            nmf: config.nmf.clone(),
        });
        // NMF fits its basis on scans of a fresh env: the same bits as every role's fit.
        let pool = match spec {
            None => None,
            Some(spec) => Some(
                Reducer::build(&spec, raw, &mut build_one(kind, &config)?)
                    .map_err(|e| format!("`env.reduction` / `env.laser_bins` / `env.laser_beams`: {e}"))?,
            ),
        };
        let bounds = match kind {
            EnvKind::Nav => config.nav.bounds(),
            EnvKind::Tracking => config.tracking.bounds(),
            EnvKind::Pendulum => PendulumConfig::default().bounds(),
        };
        let obs_space = pool.as_ref().map_or_else(|| bounds.obs.clone(), |p| p.reduce_space(&bounds.obs));
        let act_space = probe.action_space().clone();
        Ok(Spec { kind, config, pool, obs_space, act_space })
    }

    /// Dimension of the observation the Python side sees (after the reduction).
    pub fn obs_dim(&self) -> usize {
        self.obs_space.dim()
    }

    pub fn act_dim(&self) -> usize {
        self.act_space.dim()
    }

    /// Dimension of the env's own observation (before the reduction).
    pub fn raw_obs_dim(&self) -> usize {
        self.pool.as_ref().map_or(self.obs_dim(), |p| p.in_dim())
    }

    /// `n` fresh environments; a navigation scene or map is loaded once.
    pub fn build(&self, n: usize) -> Result<Vec<AnyEnv>, String> {
        if self.kind != EnvKind::Nav {
            return (0..n).map(|_| build_one(self.kind, &self.config)).collect();
        }
        let nav = &self.config.nav;
        let scene = nav.load_scene().map_err(|e| format!("[env.nav] {e}"))?;
        (0..n)
            .map(|_| {
                NavEnv::with_scene(nav.clone(), scene.clone())
                    .map(|e| AnyEnv::Nav(Box::new(e)))
                    .map_err(|e| format!("[env.nav] {e}"))
            })
            .collect()
    }

    /// Writes the reduced form of the raw observation `raw` into `out`.
    #[inline]
    pub fn reduce(&self, raw: &[f32], out: &mut [f32]) {
        match &self.pool {
            Some(p) => p.reduce(raw, out),
            None => out.copy_from_slice(raw),
        }
    }
}

/// One environment of `kind` from a validated configuration.
fn build_one(kind: EnvKind, config: &EnvSection) -> Result<AnyEnv, String> {
    Ok(match kind {
        EnvKind::Nav => {
            AnyEnv::Nav(Box::new(NavEnv::new(config.nav.clone()).map_err(|e| format!("[env.nav] {e}"))?))
        }
        EnvKind::Tracking => AnyEnv::Tracking(Box::new(
            TrackingEnv::new(config.tracking.clone()).map_err(|e| format!("[env.tracking] {e}"))?,
        )),
        EnvKind::Pendulum => AnyEnv::Pendulum(Box::new(Pendulum::new(PendulumConfig::default()))),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn int(v: i64) -> toml::Value {
        toml::Value::Integer(v)
    }

    #[test]
    fn defaults_are_the_configs_and_pool_sixty_beams_into_twenty_bins() {
        let s = Spec::resolve(EnvKind::Nav, None, &[]).unwrap();
        assert_eq!((s.raw_obs_dim(), s.obs_dim(), s.act_dim()), (64, 24, 2));
        assert_eq!(s.config.nav.progress_weight, 30.0);
        let bounds = s.config.nav.bounds();
        assert!(s.obs_space.low.iter().zip(&s.obs_space.high).all(|(l, h)| l < h));
        assert_eq!(s.obs_space.high[20], bounds.obs.high[60], "ρ passes through the reduction");
        let p = Spec::resolve(EnvKind::Pendulum, None, &[]).unwrap();
        assert_eq!((p.obs_dim(), p.act_dim(), p.act_space.high[0]), (3, 1, 2.0));
        let t = Spec::resolve(EnvKind::Tracking, None, &[]).unwrap();
        assert_eq!((t.obs_dim(), t.act_dim()), (10, 2));
    }

    #[test]
    fn keywords_are_config_keys_and_errors_name_them() {
        let s = Spec::resolve(EnvKind::Nav, None, &[("beams".into(), int(20)), ("scene".into(), int(1))])
            .unwrap();
        assert_eq!((s.config.nav.beams, s.config.nav.scene, s.obs_dim()), (20, 1, 24));
        let e = Spec::resolve(EnvKind::Nav, None, &[("beams".into(), int(0))]).unwrap_err();
        assert!(e.contains("`env.nav.beams` = 0"), "{e}");
        let e = Spec::resolve(EnvKind::Nav, None, &[("scene".into(), int(7))]).unwrap_err();
        assert!(e.contains("env.scene"), "{e}");
        let e = Spec::resolve(EnvKind::Nav, None, &[("beems".into(), int(20))]).unwrap_err();
        assert!(e.contains("env.nav.beems") && e.contains("beams"), "{e}");
        assert_eq!(key_path(EnvKind::Nav, "nmf"), "env.nmf");
        let map = toml::Value::String("/nonexistent/map.yaml".into());
        let e = Spec::resolve(EnvKind::Nav, None, &[("map".into(), map)]).unwrap_err();
        assert!(e.contains("/nonexistent/map.yaml"), "{e}");
    }
}
