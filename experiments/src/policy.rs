//! A checkpoint's policy on its own, rebuilt from its metadata alone
//! (`docs/checkpoints.md`): the served network (TD3/DDPG actor, Double DQN
//! Q-network) with the activations the file names, the min-pooling it was trained
//! behind, and the map from its output to the env's action. `orchestrator eval`
//! runs it; `orchestrator export` writes it as ONNX; `python/roam/policy.py` is the
//! same computation in numpy.

use anyhow::{Context, Result, bail};
use rand::SeedableRng;
use roam_rl::action_grid::ActionGrid;
use roam_rl::agent::scale_action;
use roam_rl::checkpoint::Checkpoint;
use roam_rl::nmf::{EncodeParams, NmfBasis, NmfReducer};
use roam_rl::nn::{Activation, Mlp, Workspace};
use roam_rl::reducer::Reducer;
use roam_rl::reduction::{MinPool, StateReducer};
use roam_run::ObservationLayout;
use roam_run::{ActionMapping, CheckpointMeta, RunDir};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The network, reduction and action mapping of one checkpoint.
pub struct CheckpointPolicy {
    pub path: PathBuf,
    pub meta: CheckpointMeta,
    pub net: Mlp,
    /// Double DQN: the output is one Q-value per grid action.
    pub grid: Option<ActionGrid>,
    pub reducer: Option<Reducer>,
    /// The env's action bounds (`[-1, 1]` per dimension when the file lacks them).
    pub action_low: Vec<f32>,
    pub action_high: Vec<f32>,
    ws: Workspace,
    reduced: Vec<f32>,
    normalised: Vec<f32>,
}

/// The checkpoint a `--checkpoint` argument names: a file as is, a run directory's
/// `checkpoints/latest`, and that pointer itself (`<run>/checkpoints/latest`, a
/// text file) the checkpoint it names.
pub fn resolve(arg: &Path) -> Result<PathBuf> {
    if let Some(run) = run_of_latest_pointer(arg) {
        return resolve(&run);
    }
    if arg.is_file() {
        return Ok(arg.to_owned());
    }
    let run = RunDir::open(arg)
        .with_context(|| format!("--checkpoint {}: neither a file nor a run directory", arg.display()))?;
    match run.latest_checkpoint()? {
        Some((_, path)) => Ok(path),
        None => bail!("run directory {} has no checkpoint yet (checkpoints/latest)", arg.display()),
    }
}

/// The run directory of a `<run>/checkpoints/latest` path (`.` for a relative
/// `checkpoints/latest`); `None` for any other path.
fn run_of_latest_pointer(arg: &Path) -> Option<PathBuf> {
    let dir = arg.parent()?;
    if arg.file_name()? != "latest" || dir.file_name()? != "checkpoints" {
        return None;
    }
    let run = dir.parent()?;
    Some(if run.as_os_str().is_empty() { PathBuf::from(".") } else { run.to_owned() })
}

/// The laser reduction a checkpoint names: min-pooling, or NMF with the file's own
/// basis (tensor `reduction.nmf.basis`) and encoder settings.
fn checkpoint_reducer(
    ck: &Checkpoint,
    obs: &ObservationLayout,
    raw: usize,
    beams: usize,
    bins: usize,
) -> Result<Reducer> {
    let path = ck.path.display();
    match obs.reduction.as_deref() {
        None | Some("minpool") => Ok(Reducer::MinPool(MinPool::new(raw, beams, bins)?)),
        Some("nmf") => {
            let Some(enc) = obs.nmf_encoder else {
                bail!("{path}: NMF reduction without its encoder settings")
            };
            let Some(basis) = NmfBasis::from_checkpoint(ck)? else {
                bail!("{path}: NMF reduction but no basis tensor `{}`", roam_rl::nmf::BASIS_TENSOR)
            };
            basis.check_shape(beams, bins).with_context(|| format!("{path}: its NMF basis"))?;
            let params = EncodeParams { iters: enc.iters, tol: enc.tol };
            Ok(Reducer::Nmf(NmfReducer::new(raw, Arc::new(basis), params)?))
        }
        Some(other) => bail!("{path}: unknown laser reduction `{other}` (this roam knows minpool, nmf)"),
    }
}

/// The network activation a checkpoint names.
pub fn activation(name: &str) -> Result<Activation> {
    match name {
        "relu" => Ok(Activation::Relu),
        "tanh" => Ok(Activation::Tanh),
        "identity" => Ok(Activation::Identity),
        other => bail!("unknown activation `{other}` (this roam knows relu, tanh, identity)"),
    }
}

impl CheckpointPolicy {
    /// Loads `path` (format 1 metadata required: it says what to build).
    pub fn load(path: &Path) -> Result<Self> {
        let ck = Checkpoint::load(path)?;
        let meta = CheckpointMeta::read(&ck)?;
        let acts: Vec<Activation> =
            meta.network.activations.iter().map(|a| activation(a)).collect::<Result<_>>()?;
        let dims = &meta.network.layers;
        let mut net = Mlp::with_activations(dims, &acts, &mut rand_chacha::ChaCha8Rng::seed_from_u64(0))
            .with_context(|| format!("{}: network {dims:?} with activations {acts:?}", path.display()))?;
        let prefix = if meta.algorithm == "ddqn" { "q" } else { "actor" };
        ck.load_mlp(prefix, &mut net)?;
        let (grid, act_dim) = match meta.action {
            ActionMapping::Continuous { act_dim } => (None, act_dim),
            ActionMapping::Grid { act_dim, bins } => (Some(ActionGrid::new(bins, act_dim)), act_dim),
        };
        let obs = &meta.observation;
        let reducer = match (obs.laser_beams, obs.laser_bins, obs.raw_obs_dim) {
            (Some(beams), Some(bins), Some(raw)) => Some(checkpoint_reducer(&ck, obs, raw, beams, bins)?),
            (None, None, _) => None,
            _ => bail!(
                "{}: observation {obs:?} names laser pooling without beams, bins and raw width",
                path.display()
            ),
        };
        let action_low = meta.env.action_low.clone().unwrap_or_else(|| vec![-1.0; act_dim]);
        let action_high = meta.env.action_high.clone().unwrap_or_else(|| vec![1.0; act_dim]);
        if action_low.len() != act_dim || action_high.len() != act_dim {
            bail!(
                "{}: action bounds {action_low:?}..{action_high:?} for {act_dim} action dimensions",
                path.display()
            );
        }
        let ws = net.workspace(1);
        Ok(CheckpointPolicy {
            path: path.to_owned(),
            reduced: vec![0.0; meta.observation.obs_dim],
            normalised: vec![0.0; act_dim],
            meta,
            net,
            grid,
            reducer,
            action_low,
            action_high,
            ws,
        })
    }

    /// The raw observation width the policy takes (before pooling).
    pub fn raw_obs_dim(&self) -> usize {
        self.reducer.as_ref().map_or(self.net.in_dim(), |r| r.in_dim())
    }

    pub fn act_dim(&self) -> usize {
        self.action_low.len()
    }

    /// The env action for one raw observation (`raw.len() == raw_obs_dim()`,
    /// `out.len() == act_dim()`): pool, forward, argmax over the grid (Double DQN),
    /// scale to the env's bounds.
    pub fn act(&mut self, raw: &[f32], out: &mut [f32]) {
        let x: &[f32] = match &self.reducer {
            Some(r) => {
                r.reduce(raw, &mut self.reduced);
                &self.reduced
            }
            None => raw,
        };
        let y = self.net.forward_in(&mut self.ws, x, 1);
        match &self.grid {
            Some(g) => {
                g.greedy(y, &mut self.normalised);
            }
            None => self.normalised.copy_from_slice(y),
        }
        scale_action(&self.normalised, &self.action_low, &self.action_high, out);
    }
}
