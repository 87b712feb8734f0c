//! `roam-test-role`: stand-in processes for the supervision tests, built only with
//! roam's tests (a binary of the test crate, never of the shipped `orchestrator`).
//!
//! - `roam-test-role child --port P …` behaves like a role as far as supervision can
//!   see: serves `/healthz` and `/metrics`, stops on SIGTERM, and on request crashes,
//!   finishes, never becomes healthy or ignores SIGTERM ([`child`]);
//! - `roam-test-role learner | inference | actor …` takes the arguments `orchestrator
//!   up` gives a real role (so `up` can be pointed at this binary with
//!   `ROAM_ROLE_EXE`) and plays that role as a `child` on its `--metrics-addr`, with
//!   extra behaviour flags from `ROAM_TEST_ROLE_<ROLE>` (e.g.
//!   `ROAM_TEST_ROLE_LEARNER="--exit-after 3"`) ([`role`]);
//! - `roam-test-role up --child NAME:ROLE:PORT …` supervises `child`ren with the real
//!   supervisor, as `up` supervises the roles, so tests can signal and kill the
//!   supervising process itself ([`up`]).

mod child;
mod role;
mod up;

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(name = "roam-test-role")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// A stand-in child process.
    Child(child::ChildArgs),
    /// Supervise stand-in children, as `orchestrator up` supervises the roles.
    Up(up::UpArgs),
    /// The learner as `orchestrator up` starts it.
    Learner(role::LearnerArgs),
    /// The inference server as `orchestrator up` starts it.
    Inference(role::RoleArgs),
    /// An actor as `orchestrator up` starts it.
    Actor(role::ActorArgs),
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Child(args) => child::run(args),
        Command::Up(args) => up::run(args),
        Command::Learner(args) => role::run("learner", "learner".into(), &args.role),
        Command::Inference(args) => role::run("inference", "inference".into(), &args),
        Command::Actor(args) => role::run("actor", format!("actor-{}", args.id), &args.role),
    }
}
