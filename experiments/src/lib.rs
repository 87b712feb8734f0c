//! The paper's experiments, callable from Rust with a plain options struct per
//! experiment ([`Experiment`], [`run`]; `orchestrator experiment <name>` parses its
//! flags into them), and the single-process trainer they share with `orchestrator
//! train` ([`train`]).
//! `tracking` (§6, Figs. 12–17) trains TD3 and compares it with PD and Kanayama on
//! the same disturbance; `table1`, `table2` and `baseline` (§5) train navigation
//! variants from a spec file under `orchestrator/config/experiments/` and plot their
//! sliding-50 success rates; `nmf` and `pomdp` measure the state-space reductions
//! (§3.1.1); `prm` the global planner (§3.2). Figures go through [`plot`].

pub mod curves;
pub mod describe;
pub mod eval;
pub mod export;
pub mod nmf;
pub mod plot;
pub mod policy;
pub mod pomdp;
pub mod prm;
pub mod seeds;
pub mod table;
pub mod tracking;
pub mod tracking_online;
pub mod tracking_seeds;
pub mod train;

use anyhow::{Context, Result};
use roam_config::Config;
use std::path::PathBuf;

/// The train configs and experiment specs shipped with the repository, where the
/// defaults of the options below are found.
pub const CONFIG_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../orchestrator/config");

/// One experiment with its options (what `orchestrator experiment <name>` parses).
#[derive(Debug, Clone, PartialEq)]
pub enum Experiment {
    /// §6: TD3 tracking controller vs PD and Kanayama on the circle under disturbance.
    Tracking(TrackingOptions),
    /// Table 1: TD3 / DDPG with three- and four-layer networks, Double DQN (Scene 1, 300 episodes).
    Table1(TableOptions),
    /// Table 2: laser dimension 80 / 20 / 5 by min-pooling (Scene 1 300 and Scene 3 500 episodes).
    Table2(TableOptions),
    /// Baseline: TD3 on Scene 2 for 1000 episodes; first episode at 80 % and 90 % success.
    Baseline(TableOptions),
    /// Scan reduction: NMF features vs min-pooling, reconstruction error on held-out NavEnv scans.
    Nmf(NmfOptions),
    /// PRM with value-function linkage (trained TD3 actor + critic) vs straight-line checking.
    Prm(PrmOptions),
    /// POMDP belief-space reduction: factored model, pruning (eqs. 14–17), VDC and VDC-NMF vs eq. 18.
    Pomdp(PomdpOptions),
}

#[derive(Debug, Clone, PartialEq)]
pub struct PomdpOptions {
    /// Corridor cells (the model has 2 × length states, length observations).
    pub length: usize,
    /// VDC-NMF ranks (compressed dimensions), comma-separated.
    pub ranks: Vec<usize>,
    /// Random conditional plans evaluated per compression.
    pub plans: usize,
    /// Depth of those plans (the t of eq. 18; 1..=4).
    pub plan_depth: usize,
    /// Steps of the simulated episode whose beliefs are compressed.
    pub steps: usize,
    /// Lee–Seung sweeps of VDC-NMF.
    pub nmf_iters: usize,
    pub seed: u64,
    /// Output directory (default runs/pomdp-seed<S>).
    pub out: Option<PathBuf>,
    pub json: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub struct PrmOptions {
    /// PrmExperimentConfig TOML (default orchestrator/config/experiments/prm.toml).
    pub config: Option<PathBuf>,
    /// Train config of the TD3 policy (default orchestrator/config/nav_scene1.toml).
    pub train_config: Option<PathBuf>,
    /// Scene of training and planning.
    pub scene: u32,
    /// Training steps (overrides run.steps).
    pub steps: Option<u64>,
    pub seed: u64,
    /// Use this TD3 checkpoint (trained with the same config) instead of training.
    pub checkpoint: Option<PathBuf>,
    /// Override any train key: --set section.key=value (repeatable).
    pub set: Vec<String>,
    /// Output directory (default runs/prm-scene<N>-seed<S>).
    pub out: Option<PathBuf>,
    pub json: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub struct NmfOptions {
    /// Navigation scene the scans are recorded in (1, 2, 3 or 4).
    pub scene: u32,
    /// Lidar beams of a scan.
    pub beams: usize,
    /// Feature counts (comma-separated).
    pub features: Vec<usize>,
    pub train_scans: usize,
    pub test_scans: usize,
    /// Lee–Seung iterations of the fit.
    pub iters: usize,
    pub seed: u64,
    /// Output directory (default runs/nmf-scene<N>).
    pub out: Option<PathBuf>,
    pub json: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub struct TrackingOptions {
    /// Train config (default orchestrator/config/experiments/tracking.toml).
    pub config: Option<PathBuf>,
    /// Training steps (overrides run.steps).
    pub steps: Option<u64>,
    /// Seed of training and of the evaluation episode (same for every controller).
    pub seed: u64,
    /// Run once per seed instead, side by side, and aggregate (median / min / max).
    pub seeds: Vec<u64>,
    /// Seeds trained at once with `seeds` (0: the available cores).
    pub jobs: usize,
    /// Evaluation length [s].
    pub duration: f64,
    /// Errors are measured for t >= this [s].
    pub convergence_time: f64,
    /// Override any train key: --set section.key=value (repeatable).
    pub set: Vec<String>,
    /// Output directory (default runs/tracking-seed<S>).
    pub out: Option<PathBuf>,
    /// Print the summary as JSON on stdout.
    pub json: bool,
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct TableOptions {
    /// Spec file (default orchestrator/config/experiments/<name>.toml).
    pub config: Option<PathBuf>,
    /// Episodes per variant (overrides the spec's budgets).
    pub episodes: Option<u64>,
    pub seed: Option<u64>,
    /// Run once per seed (side by side) and aggregate (`seeds`); empty: one run.
    pub seeds: Vec<u64>,
    /// Seeds trained at once with `seeds` (0: the available cores).
    pub jobs: usize,
    /// Override any train key of every variant: --set section.key=value (repeatable).
    pub set: Vec<String>,
    /// Output directory (default runs/<name>-seed<S>, with seeds runs/<name>-seeds-<S1>-<S2>…).
    pub out: Option<PathBuf>,
    pub json: bool,
}

// The defaults `orchestrator experiment <name>` shows in its --help (a test there
// checks that its flags with nothing given parse to these).

impl Default for PomdpOptions {
    fn default() -> Self {
        // The study's own defaults, so that they have one home.
        let s = roam_plan::pomdp::study::StudyConfig::default();
        Self {
            length: s.length,
            ranks: s.ranks,
            plans: s.plans,
            plan_depth: s.plan_depth,
            steps: s.steps,
            nmf_iters: s.nmf_iters,
            seed: s.seed,
            out: None,
            json: false,
        }
    }
}

impl Default for PrmOptions {
    fn default() -> Self {
        Self {
            config: None,
            train_config: None,
            scene: 2,
            steps: None,
            seed: 0,
            checkpoint: None,
            set: Vec::new(),
            out: None,
            json: false,
        }
    }
}

impl Default for NmfOptions {
    fn default() -> Self {
        Self {
            scene: 2,
            beams: 60,
            features: vec![5, 10, 20, 30],
            train_scans: 300,
            test_scans: 100,
            iters: 150,
            seed: 0,
            out: None,
            json: false,
        }
    }
}

impl Default for TrackingOptions {
    fn default() -> Self {
        Self {
            config: None,
            steps: None,
            seed: 0,
            seeds: Vec::new(),
            jobs: 0,
            duration: 60.0,
            convergence_time: 30.0,
            set: Vec::new(),
            out: None,
            json: false,
        }
    }
}

/// Writes one output file of an experiment; the error names the file.
pub(crate) fn write_file(path: &std::path::Path, text: &str) -> Result<()> {
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

/// Loads the train config at `path` with `sets` (the experiment's own keys), then
/// `run.steps` when given, then the user's `--set` overrides, in that order.
fn load_train_config(
    path: &std::path::Path,
    mut sets: Vec<String>,
    steps: Option<u64>,
    user: Vec<String>,
) -> Result<Config> {
    if let Some(s) = steps {
        sets.push(format!("run.steps={s}"));
    }
    sets.extend(user);
    Ok(Config::load(Some(path), &sets)?)
}

/// Prints an experiment's summary on stdout: `report` as one line of JSON with
/// `json`, else what `print_table` prints.
fn print_summary<T: serde::Serialize>(json: bool, report: &T, print_table: impl FnOnce(&T)) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string(report)?);
    } else {
        print_table(report);
    }
    Ok(())
}

/// Runs `experiment`, writes its outputs and prints its summary on stdout (JSON
/// with `json`, else a table).
pub fn run(experiment: Experiment) -> Result<()> {
    match experiment {
        Experiment::Tracking(a) => run_tracking(a),
        Experiment::Table1(a) => run_table("table1", a),
        Experiment::Table2(a) => run_table("table2", a),
        Experiment::Baseline(a) => run_table("baseline", a),
        Experiment::Nmf(a) => run_nmf(a),
        Experiment::Prm(a) => run_prm(a),
        Experiment::Pomdp(a) => run_pomdp(a),
    }
}

fn run_tracking(a: TrackingOptions) -> Result<()> {
    let path = table::spec_path("tracking", a.config.as_deref());
    let make = |seed: u64, out: PathBuf| -> Result<tracking::TrackingExperiment> {
        let config = load_train_config(&path, vec![format!("run.seed={seed}")], a.steps, a.set.clone())?;
        let eval = roam_sim::tracking::EvalOptions {
            duration: a.duration,
            convergence_time: a.convergence_time,
            seed,
        };
        Ok(tracking::TrackingExperiment { config, out, eval })
    };
    if !a.seeds.is_empty() {
        let names: Vec<String> = a.seeds.iter().map(u64::to_string).collect();
        let out = a
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from(format!("runs/tracking-seeds-{}", names.join("-"))));
        let cores = std::thread::available_parallelism().map_or(1, usize::from);
        let jobs = if a.jobs == 0 { cores } else { a.jobs };
        let per_seed = |seed: u64| make(seed, out.join(format!("seed{seed}")));
        let report = tracking_seeds::run(&per_seed, &a.seeds, jobs, &out)?;
        return print_summary(a.json, &report, |r| {
            for s in &r.per_seed {
                print!("{}", tracking::format_table(s));
            }
            print!("{}", tracking_seeds::format_table(r));
        });
    }
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from(format!("runs/tracking-seed{}", a.seed)));
    let report = tracking::run(&make(a.seed, out)?)?;
    print_summary(a.json, &report, |r| print!("{}", tracking::format_table(r)))
}

fn run_table(name: &str, a: TableOptions) -> Result<()> {
    let path = table::spec_path(name, a.config.as_deref());
    let spec = table::TableSpec::load(&path)?;
    if !a.seeds.is_empty() {
        if a.seed.is_some() {
            anyhow::bail!("--seed and --seeds together: give one of them");
        }
        let names: Vec<String> = a.seeds.iter().map(u64::to_string).collect();
        let out = a.out.unwrap_or_else(|| PathBuf::from(format!("runs/{name}-seeds-{}", names.join("-"))));
        let cores = std::thread::available_parallelism().map_or(1, usize::from);
        let jobs = if a.jobs == 0 { cores } else { a.jobs };
        let ov = table::TableOverrides { episodes: a.episodes, seed: None, set: a.set };
        let report = seeds::run(&path, &spec, &ov, &a.seeds, jobs, &out)?;
        return print_summary(a.json, &report, |r| {
            for s in &r.per_seed {
                print!("{}", table::format_table(s));
            }
            print!("{}", seeds::format_table(r));
        });
    }
    let out = a.out.unwrap_or_else(|| PathBuf::from(format!("runs/{name}-seed{}", a.seed.unwrap_or(0))));
    let ov = table::TableOverrides { episodes: a.episodes, seed: a.seed, set: a.set };
    let report = table::run(&path, &spec, &ov, &out)?;
    print_summary(a.json, &report, |r| print!("{}", table::format_table(r)))
}

fn run_nmf(a: NmfOptions) -> Result<()> {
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
    print_summary(a.json, &rows, |rows| {
        println!("features  NMF error  min-pool error  (scene {}, {} beams)", e.scene, e.beams);
        for r in rows {
            println!("{:>8}  {:>9.4}  {:>14.4}", r.features, r.nmf_error, r.min_pool_error);
        }
    })
}

fn run_pomdp(a: PomdpOptions) -> Result<()> {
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
    print_summary(a.json, &study, |s| print!("{}", pomdp::format_summary(s)))
}

fn run_prm(a: PrmOptions) -> Result<()> {
    let spec = table::spec_path("prm", a.config.as_deref());
    let text = std::fs::read_to_string(&spec).with_context(|| format!("reading {}", spec.display()))?;
    let prm = roam_plan::experiment::PrmExperimentConfig::from_toml_str(&text)
        .map_err(|e| anyhow::anyhow!("{}: {e}", spec.display()))?;
    let train = a.train_config.unwrap_or_else(|| std::path::Path::new(CONFIG_DIR).join("nav_scene1.toml"));
    let sets = vec![format!("env.scene={}", a.scene), format!("run.seed={}", a.seed)];
    let config = load_train_config(&train, sets, a.steps, a.set)?;
    let out = a.out.unwrap_or_else(|| PathBuf::from(format!("runs/prm-scene{}-seed{}", a.scene, a.seed)));
    let r = prm::run(&prm::PrmExperiment { config, checkpoint: a.checkpoint, prm, out })?;
    print_summary(a.json, &r, |r| {
        println!("PRM on scene {} with {}", r.scene, r.checkpoint);
        for s in &r.results {
            println!(
                "{:<14} edges {:>5}  paths {}/{}  hops {}/{} ({:.0}%)  goals {}",
                s.result.strategy,
                s.result.edges,
                s.result.paths_found,
                s.result.queries,
                s.result.hop_successes,
                s.result.hops,
                100.0 * s.hop_success_rate,
                s.result.goals_reached
            );
        }
    })
}
