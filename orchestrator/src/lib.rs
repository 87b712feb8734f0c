//! The orchestrator's library half: the command line ([`cli`]), logging, the progress
//! line of `up`, and one module per subcommand under [`cmd`] (the glue between the
//! parsed flags and the crates that do the work), so the binary stays a dispatcher.

pub mod cli;
pub mod cmd;
pub mod logging;
pub mod progress;
pub mod resources;
