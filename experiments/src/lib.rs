//! `orchestrator experiment <name>`: the paper's experiments, one command each.
//! `tracking` (§6, Figs. 12–17) trains TD3 and compares it with PD and Kanayama on
//! the same disturbance; `table1`, `table2` and `baseline` (§5) train navigation
//! variants from a spec file under `orchestrator/config/experiments/` and plot their
//! sliding-50 success rates; `nmf` and `pomdp` measure the state-space reductions
//! (§3.1.1); `prm` the global planner (§3.2). Figures go through [`crate::plot`].

pub mod nmf;
pub mod pomdp;
pub mod prm;
pub mod table;
pub mod tracking;

use crate::config::Config;
use anyhow::{Context, Result};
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
    /// Scan reduction: NMF features vs min-pooling, reconstruction error on held-out NavEnv scans.
    Nmf(NmfArgs),
    /// PRM with value-function linkage (trained TD3 actor + critic) vs straight-line checking.
    Prm(PrmArgs),
    /// POMDP belief-space reduction: factored model, pruning (eqs. 14–17), VDC and VDC-NMF vs eq. 18.
    Pomdp(PomdpArgs),
}

#[derive(Debug, Args)]
pub struct PomdpArgs {
    /// Corridor cells (the model has 2 × length states, length observations).
    #[arg(long, default_value_t = 16)]
    pub length: usize,
    /// VDC-NMF ranks (compressed dimensions), comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "2,4,8,12,16")]
    pub ranks: Vec<usize>,
    /// Random conditional plans evaluated per compression.
    #[arg(long, default_value_t = 10)]
    pub plans: usize,
    /// Depth of those plans (the t of eq. 18; 1..=4).
    #[arg(long, default_value_t = 3)]
    pub plan_depth: usize,
    /// Steps of the simulated episode whose beliefs are compressed.
    #[arg(long, default_value_t = 40)]
    pub steps: usize,
    /// Lee–Seung sweeps of VDC-NMF.
    #[arg(long, default_value_t = 2000)]
    pub nmf_iters: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output directory (default runs/pomdp-seed<S>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct PrmArgs {
    /// PrmExperimentConfig TOML (default orchestrator/config/experiments/prm.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Train config of the TD3 policy (default orchestrator/config/nav_scene1.toml).
    #[arg(long)]
    pub train_config: Option<PathBuf>,
    /// Scene of training and planning.
    #[arg(long, default_value_t = 2)]
    pub scene: u32,
    /// Training steps (overrides run.steps).
    #[arg(long)]
    pub steps: Option<u64>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Use this TD3 checkpoint (trained with the same config) instead of training.
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Override any train key: --set section.key=value (repeatable).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub set: Vec<String>,
    /// Output directory (default runs/prm-scene<N>-seed<S>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct NmfArgs {
    /// Navigation scene the scans are recorded in (1, 2 or 3).
    #[arg(long, default_value_t = 2)]
    pub scene: u32,
    /// Lidar beams of a scan.
    #[arg(long, default_value_t = 60)]
    pub beams: usize,
    /// Feature counts (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "5,10,20,30")]
    pub features: Vec<usize>,
    #[arg(long, default_value_t = 300)]
    pub train_scans: usize,
    #[arg(long, default_value_t = 100)]
    pub test_scans: usize,
    /// Lee–Seung iterations of the fit.
    #[arg(long, default_value_t = 150)]
    pub iters: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output directory (default runs/nmf-scene<N>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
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

/// Writes one output file of an experiment; the error names the file.
pub(crate) fn write_file(path: &std::path::Path, text: &str) -> Result<()> {
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

pub fn run(args: ExperimentArgs) -> Result<()> {
    match args.command {
        ExperimentCommand::Tracking(a) => run_tracking(a),
        ExperimentCommand::Table1(a) => run_table("table1", a),
        ExperimentCommand::Table2(a) => run_table("table2", a),
        ExperimentCommand::Baseline(a) => run_table("baseline", a),
        ExperimentCommand::Nmf(a) => run_nmf(a),
        ExperimentCommand::Prm(a) => run_prm(a),
        ExperimentCommand::Pomdp(a) => run_pomdp(a),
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

fn run_nmf(a: NmfArgs) -> Result<()> {
    let e = nmf::NmfExperiment {
        scene: a.scene,
        beams: a.beams,
        features: a.features,
        train_scans: a.train_scans,
        test_scans: a.test_scans,
        iters: a.iters,
        seed: a.seed,
        out: a.out.unwrap_or_else(|| PathBuf::from(format!("runs/nmf-scene{}", a.scene))),
    };
    let rows = nmf::run(&e)?;
    if a.json {
        println!("{}", serde_json::to_string(&rows)?);
    } else {
        println!("features  NMF error  min-pool error  (scene {}, {} beams)", e.scene, e.beams);
        for r in &rows {
            println!("{:>8}  {:>9.4}  {:>14.4}", r.features, r.nmf_error, r.min_pool_error);
        }
    }
    Ok(())
}

fn run_pomdp(a: PomdpArgs) -> Result<()> {
    let e = pomdp::PomdpExperiment {
        study: roam_plan::pomdp::study::StudyConfig {
            length: a.length,
            ranks: a.ranks,
            plans: a.plans,
            plan_depth: a.plan_depth,
            steps: a.steps,
            nmf_iters: a.nmf_iters,
            seed: a.seed,
        },
        out: a.out.unwrap_or_else(|| PathBuf::from(format!("runs/pomdp-seed{}", a.seed))),
    };
    let study = pomdp::run(&e)?;
    if a.json {
        println!("{}", serde_json::to_string(&study)?);
    } else {
        print!("{}", pomdp::format_summary(&study));
    }
    Ok(())
}

fn run_prm(a: PrmArgs) -> Result<()> {
    let spec = table::spec_path("prm", a.config.as_deref());
    let text = std::fs::read_to_string(&spec).with_context(|| format!("reading {}", spec.display()))?;
    let prm = roam_plan::experiment::PrmExperimentConfig::from_toml_str(&text)
        .map_err(|e| anyhow::anyhow!("{}: {e}", spec.display()))?;
    let train = a
        .train_config
        .unwrap_or_else(|| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/nav_scene1.toml"));
    let mut sets = vec![format!("env.scene={}", a.scene), format!("run.seed={}", a.seed)];
    if let Some(s) = a.steps {
        sets.push(format!("run.steps={s}"));
    }
    sets.extend(a.set);
    let config = Config::load(Some(&train), &sets)?;
    let out = a.out.unwrap_or_else(|| PathBuf::from(format!("runs/prm-scene{}-seed{}", a.scene, a.seed)));
    let r = prm::run(&prm::PrmExperiment { config, checkpoint: a.checkpoint, prm, out })?;
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        println!("PRM on scene {} with {}", r.scene, r.checkpoint);
        for s in &r.results {
            println!(
                "{:<14} edges {:>5}  paths {}/{}  hops {}/{} ({:.0}%)  goals {}",
                s.strategy,
                s.edges,
                s.paths_found,
                s.queries,
                s.hop_successes,
                s.hops,
                100.0 * s.hop_success_rate,
                s.goals_reached
            );
        }
    }
    Ok(())
}
