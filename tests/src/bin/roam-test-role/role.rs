//! A role as `orchestrator up` starts it: the same flags as the real role (so a
//! flag `up` passes wrongly fails here as it would there), played by a stand-in
//! [`child`](crate::child) on the role's `--metrics-addr`.

use std::net::SocketAddr;
use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, Parser};

use crate::child::{Behaviour, ChildArgs};

/// The flags every role takes.
#[derive(Debug, Args)]
pub struct RoleArgs {
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[arg(long = "set")]
    pub set: Vec<String>,
    #[arg(long)]
    pub metrics_addr: SocketAddr,
}

#[derive(Debug, Args)]
pub struct LearnerArgs {
    #[command(flatten)]
    pub role: RoleArgs,
    #[arg(long)]
    pub run_dir: PathBuf,
    #[arg(long, conflicts_with = "auto_resume")]
    pub resume: bool,
    #[arg(long)]
    pub auto_resume: bool,
}

#[derive(Debug, Args)]
pub struct ActorArgs {
    #[command(flatten)]
    pub role: RoleArgs,
    #[arg(long)]
    pub id: u32,
    #[arg(long, default_value_t = 0)]
    pub start_episodes: u64,
    #[arg(long)]
    pub learner_may_restart: bool,
}

/// Behaviour flags as a command line of their own, for parsing the variable.
#[derive(Debug, Parser)]
struct FromEnv {
    #[command(flatten)]
    behaviour: Behaviour,
}

/// Plays `role` (named `name`) on its metrics address with the behaviour that
/// `ROAM_TEST_ROLE_<ROLE>` asks for.
pub fn run(role: &str, name: String, args: &RoleArgs) -> anyhow::Result<()> {
    let var = format!("ROAM_TEST_ROLE_{}", role.to_uppercase());
    let flags = std::env::var(&var).unwrap_or_default();
    let words = std::iter::once(var.as_str()).chain(flags.split_whitespace());
    let behaviour = FromEnv::try_parse_from(words).with_context(|| format!("{var}={flags:?}"))?.behaviour;
    crate::child::run(ChildArgs { port: args.metrics_addr.port(), name, behaviour })
}
