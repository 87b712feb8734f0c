//! `orchestrator experiment prm`: global planning (docs/paper.md §8) — a PRM whose
//! edges are judged by value-function linkage (eq. 27) with a trained actor and
//! critic (TD3's first critic `Q₁`, or DDPG's one, the paper's), against plain
//! straight-line collision checking, both driven hop by hop by the same actor
//! (`roam_plan::experiment::compare_prm`). Trains a navigation agent (or loads
//! `--checkpoint`), writes `summary.json`.

use anyhow::{Context, Result, bail};
use roam_config::{AlgoKind, Config, EnvKind};
use roam_plan::experiment::{PrmExperimentConfig, StrategyResult, compare_prm};
use roam_plan::{ActionValue, LocalPolicy};
use roam_rl::agent::Agent;
use roam_rl::ddpg::Ddpg;
use roam_rl::nn::Mlp;
use roam_rl::reducer::{Reducer, ReductionKind};
use roam_rl::reduction::StateReducer;
use roam_rl::td3::Td3;
use roam_run::RunDir;
use std::path::PathBuf;

/// The trained actor on raw NavEnv observations (reduced as in training).
pub struct ActorPolicy {
    reducer: Option<Reducer>,
    actor: Mlp,
    buf: Vec<f32>,
}

impl LocalPolicy for ActorPolicy {
    fn act(&mut self, obs: &[f32], action: &mut [f32]) {
        match &self.reducer {
            Some(r) => r.reduce(obs, &mut self.buf),
            None => self.buf.copy_from_slice(obs),
        }
        action.copy_from_slice(self.actor.forward(&self.buf, 1));
    }
}

/// The trained critic (TD3's `Q₁`, DDPG's `Q`) on raw NavEnv observations.
pub struct CriticValue {
    reducer: Option<Reducer>,
    critic: Mlp,
    obs_dim: usize,
    buf: Vec<f32>,
}

impl ActionValue for CriticValue {
    fn q(&mut self, obs: &[f32], action: &[f32]) -> f32 {
        let d = self.obs_dim;
        match &self.reducer {
            Some(r) => r.reduce(obs, &mut self.buf[..d]),
            None => self.buf[..d].copy_from_slice(obs),
        }
        self.buf[d..].copy_from_slice(action);
        self.critic.forward(&self.buf, 1)[0]
    }
}

#[derive(Debug, Clone)]
pub struct PrmExperiment {
    /// Train config (env.kind must be nav, algo td3 or ddpg).
    pub config: Config,
    /// Use this checkpoint instead of training.
    pub checkpoint: Option<PathBuf>,
    pub prm: PrmExperimentConfig,
    pub out: PathBuf,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct PrmReport {
    pub checkpoint: String,
    /// Whose critic judged the links: `td3 (Q1)` or `ddpg`.
    pub critic: String,
    pub scene: u32,
    pub results: Vec<StrategyRow>,
}

/// One strategy's results as the report writes them: plan's result, flattened,
/// and its hop success rate.
#[derive(Debug, Clone, serde::Serialize)]
pub struct StrategyRow {
    #[serde(flatten)]
    pub result: StrategyResult,
    pub hop_success_rate: f64,
}

fn row(s: &StrategyResult) -> StrategyRow {
    StrategyRow { result: s.clone(), hop_success_rate: s.hop_success_rate() }
}

pub fn run(e: &PrmExperiment) -> Result<PrmReport> {
    let cfg = &e.config;
    if cfg.env.kind != EnvKind::Nav || !matches!(cfg.algo.kind, AlgoKind::Td3 | AlgoKind::Ddpg) {
        bail!(
            "experiment prm: needs env.kind = \"nav\" and algo.kind = \"td3\" or \"ddpg\" (got {} / {})",
            cfg.env.kind.as_str(),
            cfg.algo.kind.as_str()
        );
    }
    std::fs::create_dir_all(&e.out).with_context(|| format!("creating {}", e.out.display()))?;
    let env = roam_sim::NavEnv::new(cfg.env.nav.clone()).map_err(|x| anyhow::anyhow!("[env.nav] {x}"))?;
    let raw_dim = env.config().obs_dim();
    let checkpoint = match &e.checkpoint {
        Some(p) => p.clone(),
        None => {
            let dir = RunDir::create_or_open(&e.out.join("train"))?;
            dir.write_config(&cfg.to_toml()?)?;
            let mut c = cfg.clone();
            c.run.checkpoint = true;
            let (summary, _) = crate::train::train_config_run(&c, &dir)?;
            dir.checkpoint_path(summary.updates)
        }
    };
    // NMF: the basis the checkpoint was trained with (fitting one here would only be
    // thrown away); min-pooling is built from the configuration.
    let reducer = match cfg.env.reduction_spec() {
        Some(s) if s.kind == ReductionKind::Nmf => {
            crate::policy::CheckpointPolicy::load(&checkpoint)?.reducer
        }
        _ => cfg.env.reducer(raw_dim).map_err(anyhow::Error::msg)?,
    };
    let obs_dim = reducer.as_ref().map_or(raw_dim, |r| r.out_dim());
    let (actor, critic, critic_name) = actor_and_critic(cfg, obs_dim, &checkpoint)?;
    let mut policy = ActorPolicy { reducer: reducer.clone(), actor, buf: vec![0.0; obs_dim] };
    let mut critic = CriticValue { reducer, critic, obs_dim, buf: vec![0.0; obs_dim + 2] };
    let c = compare_prm(&env, &mut policy, &mut critic, &e.prm)
        .map_err(|x| anyhow::anyhow!("compare_prm: {x}"))?;
    let report = PrmReport {
        checkpoint: checkpoint.display().to_string(),
        critic: critic_name.into(),
        scene: cfg.env.scene,
        results: vec![row(&c.value_linkage), row(&c.straight_line)],
    };
    super::write_file(&e.out.join("summary.json"), &serde_json::to_string_pretty(&report)?)?;
    Ok(report)
}

/// The checkpoint's actor and the critic eq. 27 reads (TD3's first, DDPG's one), and
/// the critic's name for the report.
fn actor_and_critic(
    cfg: &Config,
    obs_dim: usize,
    checkpoint: &std::path::Path,
) -> Result<(Mlp, Mlp, &'static str)> {
    let loading = || format!("loading {} as {}", checkpoint.display(), cfg.algo.kind.as_str());
    Ok(match cfg.algo.kind {
        AlgoKind::Ddpg => {
            let mut a = Ddpg::new(obs_dim, 2, cfg.algo.ddpg.clone(), cfg.run.seed);
            a.load(checkpoint).with_context(loading)?;
            (a.policy().clone(), a.critic().clone(), "ddpg")
        }
        _ => {
            let mut a = Td3::new(obs_dim, 2, cfg.algo.td3.clone(), cfg.run.seed);
            a.load(checkpoint).with_context(loading)?;
            (a.policy().clone(), a.critics().0.clone(), "td3 (Q1)")
        }
    })
}
