//! The command line of `orchestrator` (clap derive). Each subcommand's arguments
//! live here; its behaviour lives in `cmd::<name>`.

use clap::{Args, Parser, Subcommand};

/// roam: distributed deep-RL training of robot-navigation policies.
#[derive(Debug, Parser)]
#[command(name = "orchestrator", version, about, long_about = None)]
pub struct Cli {
    /// More log output (-v debug, -vv trace); RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Measure the hot paths (simulators, learner, transport).
    Bench(BenchArgs),
}

#[derive(Debug, Args)]
pub struct BenchArgs {
    #[command(subcommand)]
    pub command: BenchCommand,
}

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Environment steps per second of the navigation simulator.
    Sim(BenchSimArgs),
}

#[derive(Debug, Args)]
pub struct BenchSimArgs {
    /// Scene number (1, 2 or 3).
    #[arg(long, default_value_t = 2)]
    pub scene: u32,
    /// Lidar beams over the field of view.
    #[arg(long, default_value_t = 60)]
    pub beams: usize,
    /// Environments stepped together in one VecEnv (1 = a single env).
    #[arg(long, default_value_t = 1)]
    pub envs: usize,
    /// Seconds to measure for.
    #[arg(long, default_value_t = 3.0)]
    pub seconds: f64,
    /// Print one JSON object on the last line.
    #[arg(long)]
    pub json: bool,
    /// A ROS map_server `map.yaml` to use as the world instead of `--scene`.
    #[arg(long, value_name = "FILE")]
    pub map: Option<std::path::PathBuf>,
}
