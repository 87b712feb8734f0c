//! What a checkpoint records of the env its policy runs in (`docs/checkpoints.md`):
//! the observation layout (order, widths, min-pooling sectors or the NMF encoder), the action bounds and
//! the whole `[env]` section, computed from the `[env]` section ([`EnvConfig`]). `orchestrator train`, the
//! learner role (through `LearnerParams`) and `orchestrator eval` all describe the
//! env here, so a checkpoint's description and an eval env's compare field by field
//! (`CheckpointMeta::check_env`).

use anyhow::{Context, Result};
use roam_config::{EnvConfig, EnvKind};
use roam_rl::reducer::ReductionKind;
use roam_run::{EnvSettings, NmfEncoderMeta, ObservationLayout};
use roam_sim::Env;

/// The observation layout and env settings of `cfg`'s environment (the env is
/// built once, to read its spaces).
pub fn describe(cfg: &EnvConfig) -> Result<(ObservationLayout, EnvSettings)> {
    let (raw_obs_dim, act, order) = match cfg.kind {
        EnvKind::Nav => {
            let e = roam_sim::NavEnv::new(cfg.nav.clone()).context("[env.nav]")?;
            let beams = cfg.nav.beams;
            let order =
                vec![format!("scan[{beams}]"), "rho".into(), "theta".into(), "v".into(), "omega".into()];
            (e.observation_space().dim(), e.action_space().clone(), order)
        }
        EnvKind::Pendulum => {
            let e = roam_sim::Pendulum::default();
            let order = vec!["cos_theta".into(), "sin_theta".into(), "theta_dot".into()];
            (e.observation_space().dim(), e.action_space().clone(), order)
        }
        EnvKind::Tracking => {
            let e = roam_sim::tracking::TrackingEnv::new(cfg.tracking.clone()).context("[env.tracking]")?;
            let order = ["x_e", "y_e", "psi", "psi_e", "u", "v", "r", "u_e", "tau_u_prev", "tau_r_prev"];
            (e.observation_space().dim(), e.action_space().clone(), order.map(String::from).to_vec())
        }
    };
    let (beams, bins) = (cfg.laser_beams(), cfg.laser_bins());
    let pooled = bins > 0;
    let nmf = cfg.reduction == ReductionKind::Nmf;
    let obs = ObservationLayout {
        obs_dim: if pooled { raw_obs_dim - beams + bins } else { raw_obs_dim },
        raw_obs_dim: Some(raw_obs_dim),
        laser_beams: pooled.then_some(beams),
        laser_bins: pooled.then_some(bins),
        order: Some(order),
        // The sectors of `rl::reduction::MinPool::new`.
        pool_bounds: (pooled && !nmf).then(|| (0..=bins).map(|j| j * beams / bins).collect()),
        reduction: pooled.then(|| cfg.reduction.as_str().to_string()),
        nmf_encoder: (pooled && nmf)
            .then_some(NmfEncoderMeta { iters: cfg.nmf.encode_iters, tol: cfg.nmf.encode_tol }),
    };
    let env = EnvSettings {
        kind: Some(cfg.kind.as_str().into()),
        scene: Some(cfg.scene),
        action_low: Some(act.low),
        action_high: Some(act.high),
        config: Some(serde_json::to_value(cfg).context("[env] as JSON")?),
    };
    Ok((obs, env))
}
