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
    /// Inference round trip and weight-broadcast latency over each transport.
    Transport(BenchTransportArgs),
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
}

#[derive(Debug, Args)]
pub struct BenchTransportArgs {
    /// Transport to measure (grpc, shm or inproc); all three when absent.
    #[arg(long)]
    pub transport: Option<roam_proto::transport::TransportKind>,
    /// Observation rows per request; 1, 16 and 64 when absent.
    #[arg(long)]
    pub batch: Option<usize>,
    /// Seconds to measure each case for.
    #[arg(long, default_value_t = 1.0)]
    pub seconds: f64,
    /// Policy the server runs: `linear` (trivial, isolates the transport) or `mlp`
    /// (the default 24-256-256-2 actor network, when roam-rl provides it).
    #[arg(long, default_value = "linear")]
    pub policy: String,
    /// Print one JSON object on the last line.
    #[arg(long)]
    pub json: bool,
}
