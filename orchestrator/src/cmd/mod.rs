//! One module per `orchestrator` subcommand.

pub mod bench_sim;
