//! The single-process trainer (`roam_rl::trainer`) with a run directory —
//! `episodes.csv`, `learner.csv`, `eval.csv` and a final checkpoint — and a
//! progress line on stderr every few seconds: what `orchestrator train` and the
//! experiments share.

use anyhow::{Context, Result};
use roam_config::{Config, EnvKind};
use roam_rl::agent::Agent;
use roam_rl::reducer::Reducer;
use roam_rl::reduction::StateReducer;
use roam_rl::trainer::{self, EpisodeRecord, EvalRecord, LearnerRecord, Observer, TrainSummary};
use roam_run::tensorboard::RunEvents;
use roam_run::{CheckpointMeta, CsvWriter, EpisodeRow, EvalRow, LearnerRow, OpenMode, RunDir, RunDirError};
use roam_sim::{Env, Pendulum};
use std::path::Path;
use std::time::Instant;

/// Writes the three CSV files as the run directory's typed rows (`learner.csv` with
/// the learner role's columns) and the progress line.
struct RunObserver {
    episodes: CsvWriter<EpisodeRow>,
    learner: CsvWriter<LearnerRow>,
    eval: CsvWriter<EvalRow>,
    /// The TensorBoard scalars of the episode and learner rows.
    events: RunEvents,
    error: Option<RunDirError>,
    start: Instant,
    last_print: Instant,
    total_steps: u64,
    last_eval: Option<f64>,
    success_rate_50: f64,
    navigation: bool,
}

impl RunObserver {
    fn new(dir: &RunDir, total_steps: u64, navigation: bool) -> Result<Self> {
        Ok(Self {
            episodes: dir.episodes_writer(OpenMode::Append)?,
            learner: dir.learner_writer(OpenMode::Append)?,
            eval: dir.eval_writer(OpenMode::Append)?,
            events: dir.events_writer(OpenMode::Append)?,
            error: None,
            start: Instant::now(),
            last_print: Instant::now(),
            total_steps,
            last_eval: None,
            success_rate_50: 0.0,
            navigation,
        })
    }

    fn keep(&mut self, r: Result<(), RunDirError>) {
        if let (Err(e), None) = (r, &self.error) {
            self.error = Some(e);
        }
    }

    fn finish(mut self) -> Result<()> {
        let r =
            self.episodes.flush().and(self.learner.flush()).and(self.eval.flush()).and(self.events.flush());
        self.keep(r);
        match self.error {
            Some(e) => Err(e).context("writing the run's CSV files"),
            None => Ok(()),
        }
    }
}

impl Observer for RunObserver {
    fn on_episode(&mut self, r: &EpisodeRecord) {
        self.success_rate_50 = r.success_rate_50;
        let row = EpisodeRow {
            env_step: r.env_step,
            actor: 0,
            episode: r.episode,
            episode_return: r.ret,
            length: r.length,
            outcome: r.outcome.as_str().to_string(),
            success_rate_50: r.success_rate_50,
            policy_version: r.updates,
            wall_time_s: self.start.elapsed().as_secs_f64(),
        };
        let w = self.episodes.write(&row).and_then(|()| self.events.episode(&row));
        self.keep(w);
    }

    fn on_learner(&mut self, r: &LearnerRecord) {
        let row = LearnerRow {
            env_step: r.env_step,
            updates: r.updates,
            critic_loss: r.critic_loss,
            actor_loss: (!r.actor_loss.is_nan()).then_some(r.actor_loss),
            q_mean: r.q_mean,
            updates_per_s: r.updates_per_sec,
            replay_size: r.replay_size,
            // The single-process trainer's policy changes with every update.
            policy_version: r.updates,
        };
        // The single-process trainer always acts with its newest policy: no lag.
        let w = self.learner.write(&row).and_then(|()| self.events.learner(&row, 0.0));
        self.keep(w);
    }

    fn on_eval(&mut self, r: &EvalRecord) {
        self.last_eval = Some(r.mean_return);
        let w = self.eval.write(&EvalRow {
            env_step: r.env_step,
            updates: r.updates,
            mean_return: r.mean_return,
            std_return: r.std_return,
            mean_length: r.mean_length,
            success_rate: r.success_rate,
        });
        self.keep(w);
    }

    fn on_progress(&mut self, env_step: u64, updates: u64) {
        if self.last_print.elapsed().as_secs_f64() < 3.0 {
            return;
        }
        self.last_print = Instant::now();
        // Keep the CSV files current for whoever tails them during a long run.
        let r =
            self.episodes.flush().and(self.learner.flush()).and(self.eval.flush()).and(self.events.flush());
        self.keep(r);
        let eval = self.last_eval.map_or("-".to_string(), |v| format!("{v:.1}"));
        let sr = if self.navigation {
            format!("  success(50) {:.0}%", 100.0 * self.success_rate_50)
        } else {
            String::new()
        };
        tracing::info!(
            "step {env_step}/{}  updates {updates}  last eval {eval}{sr}  {:.1} s",
            self.total_steps,
            self.start.elapsed().as_secs_f64()
        );
    }
}

/// `--run-dir DIR` as given, else `runs/<run.name>` (or `runs/<UTC time>`).
pub fn run_dir(cfg: &Config, explicit: Option<&Path>) -> Result<RunDir> {
    Ok(match explicit {
        Some(p) => RunDir::create_or_open(p)?,
        None => {
            let name = if cfg.run.name.is_empty() { None } else { Some(cfg.run.name.as_str()) };
            RunDir::create(Path::new("runs"), name)?
        }
    })
}

/// The run's laser reduction (`None` when off). NMF: the basis is fitted from the
/// configuration, and the run directory's saved one (when it has one: a resumed
/// run) is used instead; either is saved as `nmf_basis.safetensors` and attached
/// to `dir`, so every checkpoint carries it (`RunDir::settle_nmf_basis`).
pub fn run_reducer(cfg: &Config, raw_dim: usize, dir: &mut RunDir) -> Result<Option<Reducer>> {
    let Some(fitted) = cfg.env.reducer(raw_dim).map_err(anyhow::Error::msg)? else { return Ok(None) };
    let (Some(basis), Some(spec)) = (fitted.nmf_basis(), cfg.env.reduction_spec()) else {
        return Ok(Some(fitted));
    };
    let basis = dir.settle_nmf_basis((**basis).clone())?;
    let reducer = Reducer::with_basis(&spec, raw_dim, basis)
        .map_err(|e| anyhow::anyhow!("{}: {e}", dir.nmf_basis_path().display()))?;
    Ok(Some(reducer))
}

/// Trains on a concrete environment type (the generic half of `run`).
pub fn train_on<E: Env>(
    cfg: &Config,
    mut env: E,
    mut eval_env: E,
    dir: &mut RunDir,
    navigation: bool,
) -> Result<(TrainSummary, Box<dyn Agent>)> {
    let raw_dim = env.observation_space().dim();
    let act_dim = env.action_space().dim();
    let reducer = run_reducer(cfg, raw_dim, dir)?;
    let obs_dim = reducer.as_ref().map_or(raw_dim, |r| r.out_dim());
    let mut agent = cfg.agent_spec(obs_dim, act_dim).build();
    let mut obs = RunObserver::new(dir, cfg.run.steps, navigation)?;
    let summary = trainer::train(
        &mut env,
        &mut eval_env,
        agent.as_mut(),
        reducer.as_ref().map(|r| r as &dyn StateReducer),
        &cfg.trainer_config(),
        &mut obs,
    )?;
    obs.finish()?;
    Ok((summary, agent))
}

/// Trains `cfg` into `dir` on its environment and saves the final checkpoint when
/// `run.checkpoint` (what `train` and the experiments share).
pub fn train_config_run(cfg: &Config, dir: &RunDir) -> Result<(TrainSummary, Box<dyn Agent>)> {
    // A copy that carries the run's NMF basis into its checkpoints (`run_reducer`).
    let dir = &mut dir.clone();
    let (summary, agent) = match cfg.env.kind {
        EnvKind::Pendulum => train_on(cfg, Pendulum::default(), Pendulum::default(), dir, false)?,
        EnvKind::Nav => {
            let mk =
                || roam_sim::NavEnv::new(cfg.env.nav.clone()).map_err(|e| anyhow::anyhow!("[env.nav] {e}"));
            train_on(cfg, mk()?, mk()?, dir, true)?
        }
        EnvKind::Tracking => {
            let mk = || {
                roam_sim::tracking::TrackingEnv::new(cfg.env.tracking.clone())
                    .map_err(|e| anyhow::anyhow!("[env.tracking] {e}"))
            };
            train_on(cfg, mk()?, mk()?, dir, false)?
        }
    };
    if cfg.run.checkpoint {
        let mut meta = CheckpointMeta::for_agent(agent.as_ref());
        let (observation, env) = crate::describe::describe(&cfg.env)?;
        meta.observation = observation;
        meta.env = env;
        dir.write_checkpoint(summary.updates, agent.as_ref(), &meta)?;
    }
    Ok((summary, agent))
}
