//! `orchestrator`: the one binary of roam. It runs the whole service (`up`), each
//! role on its own, the single-process trainer, the paper's experiments and the
//! benchmarks. This file only parses the command line and dispatches.

use clap::Parser;
use roam_orchestrator::cli::{BenchCommand, Cli, Command};
use roam_orchestrator::cmd;

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    roam_orchestrator::logging::init(cli.verbose);
    match cli.command {
        Command::Bench(bench) => match bench.command {
            BenchCommand::Sim(args) => cmd::bench_sim::run(args),
            BenchCommand::Learner(args) => cmd::bench_learner::run(args),
            BenchCommand::Transport(args) => cmd::bench_transport::run(args),
            BenchCommand::Replay(args) => cmd::bench_replay::run(args),
        },
        Command::Experiment(args) => roam_experiments::run(args.into_experiment()),
        Command::Train(args) => cmd::train::run(args),
        Command::Up(args) => cmd::up::run(args),
        Command::Learner(args) => cmd::roles::learner(args),
        Command::Inference(args) => cmd::roles::inference(args),
        Command::Actor(args) => cmd::roles::actor(args),
        Command::Eval(args) => cmd::eval::run(args),
        Command::Export(args) => cmd::export::run(args),
    }
}
