//! `orchestrator experiment <name>`'s flags (clap derive), converted into the plain
//! options of [`roam_experiments`], which runs the experiments.

use clap::{Args, Subcommand};
use roam_experiments::{Experiment, NmfOptions, PomdpOptions, PrmOptions, TableOptions, TrackingOptions};
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct ExperimentArgs {
    #[command(subcommand)]
    pub command: ExperimentCommand,
}

#[derive(Debug, Subcommand)]
pub enum ExperimentCommand {
    /// §6: TD3 tracking controller (frozen and learning online) vs PD, the PD cascade and Kanayama under disturbance.
    Tracking(TrackingArgs),
    /// Table 1: TD3 / DDPG with three- and four-layer networks, Double DQN (Scene 1, 300 episodes).
    Table1(TableArgs),
    /// Table 2: laser dimension 80 / 20 / 5 by min-pooling (Scene 1 300 and Scene 3 500 episodes).
    Table2(TableArgs),
    /// Baseline: TD3 on Scene 2 for 1000 episodes; first episode at 80 % and 90 % success.
    Baseline(TableArgs),
    /// Scan reduction: NMF features vs min-pooling, reconstruction error on held-out NavEnv scans.
    Nmf(NmfArgs),
    /// PRM with value-function linkage (a trained TD3 or DDPG actor + critic) vs straight-line checking.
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
    /// Train config of the policy (default orchestrator/config/nav_scene1.toml).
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
    /// Use this checkpoint (TD3 or DDPG as algo.kind says, trained with the same config) instead of training.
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
    /// Navigation scene the scans are recorded in (1, 2, 3 or 4).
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
    /// Seed of training and of the evaluation episode (same for every controller).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Run once per seed, side by side, and write each seed's figures and their
    /// median / min / max (seeds.json, seeds.csv): --seeds 0,1,2.
    #[arg(long, value_delimiter = ',', conflicts_with = "seed")]
    pub seeds: Vec<u64>,
    /// Seeds trained at once with --seeds (0: the available cores).
    #[arg(long, default_value_t = 0)]
    pub jobs: usize,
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
    /// Run once per seed, side by side, and write each seed's figures and their
    /// median / min / max (seeds.json): --seeds 0,1,2.
    #[arg(long, value_delimiter = ',', conflicts_with = "seed")]
    pub seeds: Vec<u64>,
    /// Seeds trained at once with --seeds (0: the available cores).
    #[arg(long, default_value_t = 0)]
    pub jobs: usize,
    /// Override any train key of every variant: --set section.key=value (repeatable).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub set: Vec<String>,
    /// Output directory (default runs/<name>-seed<S>; with --seeds runs/<name>-seeds-<S1>-<S2>…).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

impl ExperimentArgs {
    /// The experiment these flags ask for, as `roam_experiments` runs it.
    pub fn into_experiment(self) -> Experiment {
        match self.command {
            ExperimentCommand::Tracking(a) => Experiment::Tracking(a.into()),
            ExperimentCommand::Table1(a) => Experiment::Table1(a.into()),
            ExperimentCommand::Table2(a) => Experiment::Table2(a.into()),
            ExperimentCommand::Baseline(a) => Experiment::Baseline(a.into()),
            ExperimentCommand::Nmf(a) => Experiment::Nmf(a.into()),
            ExperimentCommand::Prm(a) => Experiment::Prm(a.into()),
            ExperimentCommand::Pomdp(a) => Experiment::Pomdp(a.into()),
        }
    }
}

impl From<PomdpArgs> for PomdpOptions {
    fn from(a: PomdpArgs) -> Self {
        let PomdpArgs { length, ranks, plans, plan_depth, steps, nmf_iters, seed, out, json } = a;
        PomdpOptions { length, ranks, plans, plan_depth, steps, nmf_iters, seed, out, json }
    }
}

impl From<PrmArgs> for PrmOptions {
    fn from(a: PrmArgs) -> Self {
        let PrmArgs { config, train_config, scene, steps, seed, checkpoint, set, out, json } = a;
        PrmOptions { config, train_config, scene, steps, seed, checkpoint, set, out, json }
    }
}

impl From<NmfArgs> for NmfOptions {
    fn from(a: NmfArgs) -> Self {
        let NmfArgs { scene, beams, features, train_scans, test_scans, iters, seed, out, json } = a;
        NmfOptions { scene, beams, features, train_scans, test_scans, iters, seed, out, json }
    }
}

impl From<TrackingArgs> for TrackingOptions {
    fn from(a: TrackingArgs) -> Self {
        let TrackingArgs { config, steps, seed, seeds, jobs, duration, convergence_time, set, out, json } = a;
        TrackingOptions { config, steps, seed, seeds, jobs, duration, convergence_time, set, out, json }
    }
}

impl From<TableArgs> for TableOptions {
    fn from(a: TableArgs) -> Self {
        let TableArgs { config, episodes, seed, seeds, jobs, set, out, json } = a;
        TableOptions { config, episodes, seed, seeds, jobs, set, out, json }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    /// `orchestrator experiment` on its own (the command line above it adds nothing).
    #[derive(Debug, Parser)]
    struct Experiments {
        #[command(flatten)]
        args: ExperimentArgs,
    }

    fn parse(args: &[&str]) -> Experiment {
        Experiments::try_parse_from([&["experiment"][..], args].concat()).unwrap().args.into_experiment()
    }

    /// The flags' defaults are the options' defaults, so Rust callers and the
    /// command line run the same experiment.
    #[test]
    fn flags_with_nothing_given_are_the_options_defaults() {
        assert_eq!(parse(&["tracking"]), Experiment::Tracking(TrackingOptions::default()));
        assert_eq!(parse(&["table1"]), Experiment::Table1(TableOptions::default()));
        assert_eq!(parse(&["table2"]), Experiment::Table2(TableOptions::default()));
        assert_eq!(parse(&["baseline"]), Experiment::Baseline(TableOptions::default()));
        assert_eq!(parse(&["nmf"]), Experiment::Nmf(NmfOptions::default()));
        assert_eq!(parse(&["prm"]), Experiment::Prm(PrmOptions::default()));
        assert_eq!(parse(&["pomdp"]), Experiment::Pomdp(PomdpOptions::default()));
    }

    #[test]
    fn flags_reach_the_options() {
        let Experiment::Table2(t) = parse(&["table2", "--episodes", "2", "--set", "run.seed=3", "--json"])
        else {
            panic!("table2")
        };
        assert_eq!((t.episodes, t.set.as_slice(), t.json), (Some(2), &["run.seed=3".to_owned()][..], true));
        let Experiment::Pomdp(p) = parse(&["pomdp", "--ranks", "2,8", "--plan-depth", "4"]) else {
            panic!("pomdp")
        };
        assert_eq!((p.ranks, p.plan_depth), (vec![2, 8], 4));
        let Experiment::Baseline(b) = parse(&["baseline", "--seeds", "0,1,2", "--jobs", "2"]) else {
            panic!("baseline")
        };
        assert_eq!((b.seeds, b.jobs, b.seed), (vec![0, 1, 2], 2, None));
    }
}
