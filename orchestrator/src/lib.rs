//! The orchestrator's library half: command-line definitions and one module per
//! subcommand under [`cmd`], so the binary stays a dispatcher.

pub mod backoff;
pub mod child;
pub mod cli;
pub mod cmd;
pub use roam_config as config;
pub mod experiments;
pub mod logging;
pub mod plot;
pub mod progress;
pub mod run_dir;
pub mod signals;
pub mod supervisor;
