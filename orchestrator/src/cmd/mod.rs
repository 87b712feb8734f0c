//! One module per `orchestrator` subcommand.

pub mod bench_learner;
pub mod bench_replay;
pub mod bench_sim;
pub mod bench_transport;
pub mod eval;
pub mod export;
pub mod roles;
pub mod train;
pub mod up;
