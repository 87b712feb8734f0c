//! A checkpoint's policy as an ONNX model (`orchestrator export --onnx`): fills
//! `roam_onnx::PolicySpec` from a [`CheckpointPolicy`] and its metadata. For
//! navigation the model takes the lidar ranges in metres (`scan`) and ρ, θ, v, ω
//! (`state`), and folds in what roam does between the sensor and the network:
//! the range clamp and normalisation of the simulator and the laser reduction
//! (min-pooling, or the NMF encoder with the checkpoint's basis and settings);
//! other envs take their observation (`obs`). The output is the env's action.

use crate::policy::CheckpointPolicy;
use anyhow::{Context, Result, bail};
use roam_config::{EnvConfig, EnvKind};
use roam_onnx::ScanReduction;
use roam_rl::nmf::NmfReducer;
use roam_rl::nn::Activation;
use roam_rl::reducer::Reducer;
use roam_rl::reduction::StateReducer;

/// The graph description of `policy`.
pub fn onnx_spec(policy: &CheckpointPolicy) -> Result<roam_onnx::PolicySpec> {
    let net = &policy.net;
    let params = net.params();
    let layout = net.tensor_layout();
    let layers = net
        .activations()
        .iter()
        .enumerate()
        .map(|(l, a)| roam_onnx::Dense {
            in_dim: net.dims()[l],
            out_dim: net.dims()[l + 1],
            weight: params[layout[2 * l].2.clone()].to_vec(),
            bias: params[layout[2 * l + 1].2.clone()].to_vec(),
            activation: match a {
                Activation::Relu => roam_onnx::Activation::Relu,
                Activation::Tanh => roam_onnx::Activation::Tanh,
                Activation::Identity => roam_onnx::Activation::Identity,
            },
        })
        .collect();
    let scan = scan_input(policy)?;
    let raw = policy.raw_obs_dim();
    let state_dim = scan.as_ref().map_or(raw, |s| raw - s.beams);
    let head = match &policy.grid {
        None => roam_onnx::Head::Continuous,
        Some(g) => {
            let mut table = vec![0.0; g.n_actions() * g.act_dim()];
            for (k, row) in table.chunks_exact_mut(g.act_dim()).enumerate() {
                g.action_of(k, row);
            }
            roam_onnx::Head::Grid { table }
        }
    };
    let meta = serde_json::to_string(&policy.meta)?;
    Ok(roam_onnx::PolicySpec {
        layers,
        scan,
        state_dim,
        head,
        action_low: policy.action_low.clone(),
        action_high: policy.action_high.clone(),
        doc: format!("roam {} policy from {}", policy.meta.algorithm, policy.path.display()),
        metadata: vec![(roam_run::CheckpointMeta::KEY.into(), meta)],
    })
}

/// The model's bytes.
pub fn onnx_model(policy: &CheckpointPolicy) -> Result<Vec<u8>> {
    let spec = onnx_spec(policy)?;
    roam_onnx::model_bytes(&spec).with_context(|| format!("{}: ONNX graph", policy.path.display()))
}

/// Navigation: the lidar input, from the `[env.nav]` the checkpoint records.
fn scan_input(policy: &CheckpointPolicy) -> Result<Option<roam_onnx::ScanInput>> {
    let Some(json) = &policy.meta.env.config else {
        if policy.reducer.is_some() {
            bail!(
                "{}: the checkpoint pools its laser but does not record its env (an older roam): the lidar's \
                 range cannot be folded into the model",
                policy.path.display()
            );
        }
        return Ok(None);
    };
    let env: EnvConfig = serde_json::from_value(json.clone())
        .with_context(|| format!("{}: metadata env.config", policy.path.display()))?;
    if env.kind != EnvKind::Nav {
        return Ok(None);
    }
    let beams = env.nav.beams;
    if let Some(r) = &policy.reducer
        && r.in_dim() != env.nav.obs_dim()
    {
        bail!(
            "{}: pooling takes {} entries, the nav observation has {}",
            policy.path.display(),
            r.in_dim(),
            env.nav.obs_dim()
        );
    }
    let reduction = match (&policy.reducer, &policy.meta.observation.pool_bounds) {
        (Some(Reducer::Nmf(r)), _) => ScanReduction::Nmf(nmf_encoder(policy, r, beams)?),
        (_, Some(b)) => ScanReduction::MinPool(b.clone()),
        (Some(Reducer::MinPool(_)), None) => {
            bail!("{}: pooling without its sector bounds", policy.path.display())
        }
        (None, None) => ScanReduction::None,
    };
    Ok(Some(roam_onnx::ScanInput {
        beams,
        min_range: env.nav.min_range as f32,
        max_range: env.nav.max_range as f32,
        reduction,
    }))
}

/// The NMF encoder of the checkpoint: its basis, roam's Gram matrix of it and the
/// encoder's settings, for a basis that covers every beam of the scan.
fn nmf_encoder(policy: &CheckpointPolicy, r: &NmfReducer, beams: usize) -> Result<roam_onnx::NmfEncoder> {
    let basis = r.basis();
    if basis.beams() != beams {
        bail!(
            "{}: the NMF basis covers {} beams, the scan has {beams} (env.laser_beams): the model's \
             scan input would not be the encoder's",
            policy.path.display(),
            basis.beams()
        );
    }
    let params = r.params();
    Ok(roam_onnx::NmfEncoder {
        rank: basis.rank(),
        basis: basis.w().to_vec(),
        gram: basis.gram().to_vec(),
        iters: params.iters,
        tol: params.tol,
    })
}
