//! `orchestrator train`: the single-process trainer (`roam_rl::trainer`) with a run
//! directory — the resolved `config.toml`, `episodes.csv`, `learner.csv`,
//! `eval.csv` and a final checkpoint — a progress line on stderr every few seconds,
//! and with `--json` one object with the final figures on stdout.

use crate::cli::TrainArgs;
use crate::config::{Config, EnvKind};
use crate::run_dir::{CsvWriter, EpisodeRow, EpisodeWriter, RunDir, RunDirError};
use anyhow::{Context, Result};
use roam_rl::agent::Agent;
use roam_rl::reduction::{MinPool, StateReducer};
use roam_rl::trainer::{self, EpisodeRecord, EvalRecord, LearnerRecord, Observer, TrainSummary};
use roam_sim::{Env, Pendulum};
use std::path::Path;
use std::time::Instant;

/// Columns of `learner.csv` and `eval.csv` (episodes.csv uses the run directory's
/// shared `EPISODE_COLUMNS`).
const LEARNER_COLUMNS: [&str; 7] =
    ["env_step", "updates", "critic_loss", "actor_loss", "q_mean", "updates_per_sec", "replay_size"];
const EVAL_COLUMNS: [&str; 6] =
    ["env_step", "updates", "mean_return", "std_return", "mean_length", "success_rate"];

/// Writes the three CSV files (through the shared run directory) and the progress line.
struct RunObserver {
    episodes: EpisodeWriter,
    learner: CsvWriter,
    eval: CsvWriter,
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
            episodes: dir.episodes_writer()?,
            learner: dir.learner_writer(&LEARNER_COLUMNS)?,
            eval: CsvWriter::open(&dir.path().join("eval.csv"), &EVAL_COLUMNS)?,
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
        let r = self.episodes.flush().and(self.learner.flush()).and(self.eval.flush());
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
        let w = self.episodes.write(&EpisodeRow {
            env_step: r.env_step,
            actor: 0,
            episode: r.episode,
            episode_return: r.ret,
            length: r.length,
            outcome: r.outcome.as_str().to_string(),
            success_rate_50: r.success_rate_50,
            policy_version: r.updates,
            wall_time_s: self.start.elapsed().as_secs_f64(),
        });
        self.keep(w);
    }

    fn on_learner(&mut self, r: &LearnerRecord) {
        let w = self.learner.write_row(&[
            &r.env_step,
            &r.updates,
            &format_args!("{:.6}", r.critic_loss),
            &format_args!("{:.6}", r.actor_loss),
            &format_args!("{:.6}", r.q_mean),
            &format_args!("{:.1}", r.updates_per_sec),
            &r.replay_size,
        ]);
        self.keep(w);
    }

    fn on_eval(&mut self, r: &EvalRecord) {
        self.last_eval = Some(r.mean_return);
        let w = self.eval.write_row(&[
            &r.env_step,
            &r.updates,
            &format_args!("{:.6}", r.mean_return),
            &format_args!("{:.6}", r.std_return),
            &format_args!("{:.2}", r.mean_length),
            &format_args!("{:.4}", r.success_rate),
        ]);
        self.keep(w);
    }

    fn on_progress(&mut self, env_step: u64, updates: u64) {
        if self.last_print.elapsed().as_secs_f64() < 3.0 {
            return;
        }
        self.last_print = Instant::now();
        // Keep the CSV files current for whoever tails them during a long run.
        let r = self.episodes.flush().and(self.learner.flush()).and(self.eval.flush());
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

/// Trains on a concrete environment type (the generic half of `run`).
pub fn train_on<E: Env>(
    cfg: &Config,
    mut env: E,
    mut eval_env: E,
    dir: &RunDir,
    navigation: bool,
) -> Result<(TrainSummary, Box<dyn Agent>)> {
    let raw_dim = env.observation_space().dim();
    let act_dim = env.action_space().dim();
    let reducer: Option<MinPool> = if cfg.laser_bins() > 0 {
        Some(
            MinPool::new(raw_dim, cfg.laser_beams(), cfg.laser_bins())
                .map_err(|e| anyhow::anyhow!("[env] laser_bins/laser_beams: {e}"))?,
        )
    } else {
        None
    };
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
        agent.save(&dir.checkpoint_path(summary.updates))?;
        dir.set_latest(summary.updates)?;
    }
    Ok((summary, agent))
}

pub fn run(args: TrainArgs) -> Result<()> {
    let mut sets = args.set.clone();
    if let Some(e) = args.env {
        sets.push(format!("env.kind=\"{}\"", e.as_str()));
    }
    if let Some(s) = args.scene {
        sets.push(format!("env.scene={s}"));
    }
    if let Some(a) = args.algo {
        sets.push(format!("algo.kind=\"{}\"", a.as_str()));
    }
    if let Some(s) = args.steps {
        sets.push(format!("run.steps={s}"));
    }
    if let Some(s) = args.seed {
        sets.push(format!("run.seed={s}"));
    }
    let cfg = Config::load(args.config.as_deref(), &sets)?;
    let dir = run_dir(&cfg, args.run_dir.as_deref())?;
    dir.write_config(&cfg.to_toml()?)?;
    tracing::info!(
        "training {} on {} for {} steps (seed {}), run directory {}",
        cfg.algo.kind.as_str(),
        cfg.env.kind.as_str(),
        cfg.run.steps,
        cfg.run.seed,
        dir.path().display()
    );

    let (summary, _agent) = train_config_run(&cfg, &dir)?;
    let navigation = cfg.env.kind == EnvKind::Nav;
    let fe = &summary.final_eval;
    tracing::info!(
        "done: final eval return {:.1} ± {:.1} over {} episodes, {} env steps, {} updates, {:.1} s",
        fe.mean_return,
        fe.std_return,
        cfg.run.eval_episodes,
        summary.env_steps,
        summary.updates,
        summary.wall_seconds
    );
    if args.json {
        let out = serde_json::json!({
            "env": cfg.env.kind.as_str(),
            "algo": cfg.algo.kind.as_str(),
            "seed": cfg.run.seed,
            "final_eval_return": fe.mean_return,
            "final_eval_std": fe.std_return,
            "success_rate": if navigation { Some(summary.success_rate_50) } else { None },
            "wall_seconds": summary.wall_seconds,
            "env_steps": summary.env_steps,
            "updates": summary.updates,
            "episodes": summary.episodes,
            "run_dir": dir.path().display().to_string(),
        });
        println!("{out}");
    }
    Ok(())
}
