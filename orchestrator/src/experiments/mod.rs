//! `orchestrator experiment <name>`: the paper's experiments, one command each.
//! `tracking` (§6, Figs. 12–17) trains TD3 and compares it with PD and Kanayama on
//! the same disturbance; `table1`, `table2` and `baseline` (§5) train navigation
//! variants from a spec file under `orchestrator/config/experiments/` and plot their
//! sliding-50 success rates. Figures go through [`crate::plot`].

pub mod table;
pub mod tracking;

use crate::config::Config;
use anyhow::Result;
use clap::{Args, Subcommand};
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct ExperimentArgs {
    #[command(subcommand)]
    pub command: ExperimentCommand,
}

#[derive(Debug, Subcommand)]
pub enum ExperimentCommand {
    /// §6: TD3 tracking controller vs PD and Kanayama on the circle under disturbance.
    Tracking(TrackingArgs),
    /// Table 1: TD3 / DDPG with three- and four-layer networks, Double DQN (Scene 1, 300 episodes).
    Table1(TableArgs),
    /// Table 2: laser dimension 80 / 20 / 5 by min-pooling (Scene 1 300 and Scene 3 500 episodes).
    Table2(TableArgs),
    /// Baseline: TD3 on Scene 2 for 1000 episodes; first episode at 80 % and 90 % success.
    Baseline(TableArgs),
}

#[derive(Debug, Args)]
pub struct TrackingArgs {
    /// Train config (default orchestrator/config/experiments/tracking.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Training steps (overrides run.steps).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Seed of training and of the evaluation episode (same for all three controllers).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Evaluation length [s].
    #[arg(long, default_value_t = 60.0)]
    pub duration: f64,
    /// Errors are measured for t >= this [s].
    #[arg(long, default_value_t = 30.0)]
    pub convergence_time: f64,
    /// Override any train key: --set section.key=value (repeatable).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub set: Vec<String>,
    /// Output directory (default runs/tracking-seed<S>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct TableArgs {
    /// Spec file (default orchestrator/config/experiments/<name>.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Episodes per variant (overrides the spec's budgets).
    #[arg(long)]
    pub episodes: Option<u64>,
    #[arg(long)]
    pub seed: Option<u64>,
    /// Override any train key of every variant: --set section.key=value (repeatable).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub set: Vec<String>,
    /// Output directory (default runs/<name>-seed<S>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: ExperimentArgs) -> Result<()> {
    match args.command {
        ExperimentCommand::Tracking(a) => run_tracking(a),
        ExperimentCommand::Table1(a) => run_table("table1", a),
        ExperimentCommand::Table2(a) => run_table("table2", a),
        ExperimentCommand::Baseline(a) => run_table("baseline", a),
    }
}

fn run_tracking(a: TrackingArgs) -> Result<()> {
    let path = table::spec_path("tracking", a.config.as_deref());
    let mut sets = vec![format!("run.seed={}", a.seed)];
    if let Some(s) = a.steps {
        sets.push(format!("run.steps={s}"));
    }
    sets.extend(a.set);
    let config = Config::load(Some(&path), &sets)?;
    let out = a.out.unwrap_or_else(|| PathBuf::from(format!("runs/tracking-seed{}", a.seed)));
    let exp = tracking::TrackingExperiment {
        config,
        out,
        eval: roam_sim::tracking::EvalOptions {
            duration: a.duration,
            convergence_time: a.convergence_time,
            seed: a.seed,
        },
    };
    let report = tracking::run(&exp)?;
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{}", tracking::format_table(&report));
    }
    Ok(())
}

fn run_table(name: &str, a: TableArgs) -> Result<()> {
    let path = table::spec_path(name, a.config.as_deref());
    let spec = table::TableSpec::load(&path)?;
    let out = a.out.unwrap_or_else(|| PathBuf::from(format!("runs/{name}-seed{}", a.seed.unwrap_or(0))));
    let ov = table::TableOverrides { episodes: a.episodes, seed: a.seed, set: a.set };
    let report = table::run(&path, &spec, &ov, &out)?;
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{}", table::format_table(&report));
    }
    Ok(())
}
