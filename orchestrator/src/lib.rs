//! The orchestrator's library half: command-line definitions and one module per
//! subcommand under [`cmd`], so the binary stays a dispatcher.

pub mod cli;
pub mod cmd;
pub mod config;
pub mod logging;
