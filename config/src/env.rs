//! `[env]`: which environment (`kind`), the navigation scene and the laser
//! reduction; the simulators' own sections `[env.nav]` / `[env.tracking]` are
//! `roam_sim`'s structs, validated there (`roam_sim::config`).

use roam_config_core::check::{ensure, in_range};
use roam_config_core::{ConfigError, KeyPath, Validate};
use roam_rl::nmf::NmfConfig;
use roam_rl::reducer::{Reducer, ReductionKind, ReductionSpec};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum EnvKind {
    Pendulum,
    Nav,
    Tracking,
}

impl EnvKind {
    pub fn as_str(self) -> &'static str {
        match self {
            EnvKind::Pendulum => "pendulum",
            EnvKind::Nav => "nav",
            EnvKind::Tracking => "tracking",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvConfig {
    pub kind: EnvKind,
    /// Navigation scene (1, 2, 3 or 4); copied into `nav.scene`.
    pub scene: u32,
    /// Reduce the first `laser_beams` observation entries to this many numbers (0 = off):
    /// min-pooled bins or NMF features (`reduction`).
    pub laser_bins: usize,
    /// 0 = every lidar beam (`env.nav.beams`) for navigation.
    pub laser_beams: usize,
    /// How the laser is reduced to `laser_bins` numbers: `minpool` or `nmf`.
    #[serde(default)]
    pub reduction: ReductionKind,
    /// `[env.nmf]`: the NMF basis fit and encoder (`roam_rl::nmf`), used with `reduction = "nmf"`.
    #[serde(default)]
    pub nmf: NmfConfig,
    /// `[env.nav]`: the lidar navigation environment (`roam_sim::nav`), every key
    /// optional with the simulator's documented defaults; `env.scene` sets its scene.
    #[serde(default)]
    pub nav: roam_sim::nav::NavConfig,
    /// `[env.tracking]`: the trajectory-tracking environment (`roam_sim::tracking`),
    /// every key optional with the simulator's documented defaults.
    #[serde(default)]
    pub tracking: roam_sim::tracking::TrackingConfig,
}

impl EnvConfig {
    /// Beams the laser reduction pools: `laser_beams`, or for navigation with
    /// `laser_beams = 0` the lidar's `nav.beams`.
    pub fn laser_beams(&self) -> usize {
        if self.laser_beams == 0 && self.kind == EnvKind::Nav { self.nav.beams } else { self.laser_beams }
    }

    /// Bins the laser is min-pooled into: `laser_bins`, except for an environment
    /// without a lidar (pendulum, tracking) with `laser_beams = 0`, where there is
    /// nothing to pool and the reduction is off.
    pub fn laser_bins(&self) -> usize {
        if self.kind != EnvKind::Nav && self.laser_beams == 0 { 0 } else { self.laser_bins }
    }

    /// The laser reduction, `None` when off (`laser_bins() == 0`).
    pub fn reduction_spec(&self) -> Option<ReductionSpec> {
        (self.laser_bins() > 0).then(|| ReductionSpec {
            kind: self.reduction,
            beams: self.laser_beams(),
            bins: self.laser_bins(),
            nmf: self.nmf.clone(),
        })
    }

    /// The reducer for observations of `raw_obs_dim` entries, `None` when off; with
    /// `reduction = "nmf"` its basis is fitted on scans of `[env.nav]`'s env, the same
    /// bits in every process (`roam_rl::nmf::fit`).
    pub fn reducer(&self, raw_obs_dim: usize) -> Result<Option<Reducer>, String> {
        let Some(spec) = self.reduction_spec() else { return Ok(None) };
        let built = match self.kind {
            EnvKind::Nav => {
                let mut env =
                    roam_sim::NavEnv::new(self.nav.clone()).map_err(|e| format!("[env.nav] {e}"))?;
                Reducer::build(&spec, raw_obs_dim, &mut env)
            }
            _ => Reducer::build(&spec, raw_obs_dim, &mut roam_sim::Pendulum::default()),
        };
        Ok(Some(built.map_err(|e| format!("[env] reduction / laser_bins / laser_beams: {e}"))?))
    }
}

impl Validate for EnvConfig {
    /// The simulator section of the chosen `kind` is checked (the other one is unused).
    fn validate(&self, at: &KeyPath) -> Result<(), ConfigError> {
        in_range(at, "scene", self.scene, 1, 4)?;
        // The simulator first: the laser check below reads its beams.
        match self.kind {
            // The simulators also have an inherent `validate()`: call the trait's.
            EnvKind::Nav => Validate::validate(&self.nav, &at.join("nav"))?,
            EnvKind::Tracking => Validate::validate(&self.tracking, &at.join("tracking"))?,
            EnvKind::Pendulum => {}
        }
        let beams = self.laser_beams();
        let allowed = format!("<= the laser beams ({beams}: env.laser_beams, or env.nav.beams when 0)");
        ensure(self.laser_bins() <= beams, at, "laser_bins", self.laser_bins, &allowed)?;
        let nav = self.kind == EnvKind::Nav;
        roam_rl::reducer::validate_keys(at, self.reduction, nav, self.laser_bins, &self.nmf)
    }
}
