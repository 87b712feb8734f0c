//! The command line of `orchestrator` (clap derive). Each subcommand's arguments
//! live here; its behaviour lives in `cmd::<name>`.

mod experiment;

pub use experiment::{
    ExperimentArgs, ExperimentCommand, NmfArgs, PomdpArgs, PrmArgs, TableArgs, TrackingArgs,
};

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
    /// Train in one process: env + algorithm + replay, periodic evaluation, CSV run directory.
    Train(TrainArgs),
    /// The paper's experiments, one command each (tracking, table1, table2, baseline, nmf, pomdp, prm).
    Experiment(ExperimentArgs),
    /// Run the whole service: learner, inference server and N actors as supervised
    /// child processes, with aggregate /metrics and /status.
    Up(UpArgs),
    /// Service role: the learner (replay, updates, weights, checkpoints) of one run.
    Learner(RoleLearnerArgs),
    /// Service role: the inference server (batched actions for every actor).
    Inference(RoleArgs),
    /// Service role: one actor (K simulators, exploration, transitions to the learner).
    Actor(RoleActorArgs),
    /// Evaluate a checkpoint deterministically: success / collision / timeout rates, path length, time to goal.
    Eval(EvalArgs),
    /// Export a checkpoint's policy (actor, or Double DQN's Q-network) as an ONNX model.
    Export(ExportArgs),
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// A checkpoint file, a run directory, or its checkpoints/latest pointer (the checkpoint it names).
    #[arg(long)]
    pub checkpoint: std::path::PathBuf,
    /// Built-in navigation scene instead of the checkpoint's.
    #[arg(long, conflicts_with = "map")]
    pub scene: Option<u32>,
    /// A ROS map.yaml as the world instead of the checkpoint's.
    #[arg(long)]
    pub map: Option<std::path::PathBuf>,
    /// A roam config whose [env] replaces the checkpoint's (refused where the policy does not fit it).
    #[arg(long)]
    pub config: Option<std::path::PathBuf>,
    #[arg(long, default_value_t = 100)]
    pub episodes: usize,
    /// Episode i is reset with seed S + i.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Write an animated SVG of the --render-episodes into this folder (navigation).
    #[arg(long)]
    pub render: Option<std::path::PathBuf>,
    /// Episodes (indices from 0) --render animates.
    #[arg(long, value_delimiter = ',', default_value = "0")]
    pub render_episodes: Vec<usize>,
    /// Write every raw observation and the action taken as JSON (reference for other runtimes).
    #[arg(long)]
    pub dump_actions: Option<std::path::PathBuf>,
    /// Steps --dump-actions records at most.
    #[arg(long, default_value_t = 1000)]
    pub dump_limit: usize,
    /// Print the report as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct ExportArgs {
    /// A checkpoint file, a run directory, or its checkpoints/latest pointer (the checkpoint it names).
    #[arg(long)]
    pub checkpoint: std::path::PathBuf,
    /// The ONNX model to write.
    #[arg(long)]
    pub onnx: std::path::PathBuf,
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
    /// Learner updates per second (TD3 by default) and the fraction of f32 matmul peak.
    Learner(BenchLearnerArgs),
    /// Inference round trip and weight-broadcast latency over each transport.
    Transport(BenchTransportArgs),
    /// The learner's pause per replay save (incremental, with every checkpoint).
    Replay(BenchReplayArgs),
}

#[derive(Debug, Args)]
pub struct BenchReplayArgs {
    /// Transitions in the (full) replay.
    #[arg(long, default_value_t = 1_000_000)]
    pub capacity: usize,
    /// Transitions inserted between two saves (two checkpoints).
    #[arg(long, default_value_t = 10_000)]
    pub delta: usize,
    /// Saves measured.
    #[arg(long, default_value_t = 10)]
    pub saves: usize,
    /// Observation size (24 = 20 laser bins + 4, the paper's reduced state).
    #[arg(long, default_value_t = 24)]
    pub obs: usize,
    /// Action size.
    #[arg(long, default_value_t = 2)]
    pub act: usize,
    /// Where the scratch run directory goes (removed at the end).
    #[arg(long, default_value = "runs")]
    pub dir: std::path::PathBuf,
}

#[derive(Debug, Args)]
pub struct BenchSimArgs {
    /// Scene number (1, 2, 3 or 4).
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

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Environment (overrides env.kind).
    #[arg(long)]
    pub env: Option<roam_config::EnvKind>,
    /// Navigation scene (overrides env.scene).
    #[arg(long)]
    pub scene: Option<u32>,
    /// Algorithm (overrides algo.kind).
    #[arg(long)]
    pub algo: Option<roam_config::AlgoKind>,
    /// Environment steps (overrides run.steps).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Seed (overrides run.seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// TOML config file layered over the embedded default.
    #[arg(long)]
    pub config: Option<std::path::PathBuf>,
    /// Override any key: --set section.key=value (repeatable).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub set: Vec<String>,
    /// Run directory (default runs/<run.name or UTC start time>); an existing run directory is reused.
    #[arg(long)]
    pub run_dir: Option<std::path::PathBuf>,
    /// Print one JSON object with the final figures on stdout.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BenchLearnerArgs {
    /// Algorithm whose update is measured.
    #[arg(long, value_enum, default_value_t = roam_config::AlgoKind::Td3)]
    pub algo: roam_config::AlgoKind,
    /// Hidden widths, comma separated.
    #[arg(long, default_value = "256,256", value_delimiter = ',')]
    pub hidden: Vec<usize>,
    /// Minibatch size.
    #[arg(long, default_value_t = 256)]
    pub batch: usize,
    /// Threads for one update.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Observation size (24 = 20 laser bins + 4, the paper's reduced state).
    #[arg(long, default_value_t = 24)]
    pub obs: usize,
    /// Action size.
    #[arg(long, default_value_t = 2)]
    pub act: usize,
    /// Layer-normalised critics (`algo.td3.critic_layer_norm`, `algo.ddpg.critic_layer_norm`).
    #[arg(long)]
    pub critic_layer_norm: bool,
    /// Seconds to measure for.
    #[arg(long, default_value_t = 5.0)]
    pub seconds: f64,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Arguments every service role takes.
#[derive(Debug, Args)]
pub struct RoleArgs {
    /// TOML config file layered over the embedded default (`up` passes <run-dir>/config.toml).
    #[arg(long)]
    pub config: Option<std::path::PathBuf>,
    /// Override any key: --set section.key=value (repeatable).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub set: Vec<String>,
    /// Serve /metrics, /healthz, /status here (overrides [metrics]).
    #[arg(long, value_name = "ADDR")]
    pub metrics_addr: Option<String>,
    /// Allow a data port on a non-loopback address without TLS and a token
    /// (sets tls.allow_insecure_remote).
    #[arg(long)]
    pub insecure: bool,
}

#[derive(Debug, Args)]
pub struct RoleLearnerArgs {
    #[command(flatten)]
    pub role: RoleArgs,
    /// Run directory: episodes.csv, learner.csv, checkpoints/.
    #[arg(long)]
    pub run_dir: std::path::PathBuf,
    /// Resume from <run-dir>/checkpoints/latest (weights, optimiser state, counters, version).
    #[arg(long, conflicts_with = "auto_resume")]
    pub resume: bool,
    /// Resume when <run-dir>/checkpoints/latest exists, else start the run: for a
    /// supervisor that restarts the learner with the same command (a Kubernetes pod).
    #[arg(long)]
    pub auto_resume: bool,
}

#[derive(Debug, Args)]
pub struct RoleActorArgs {
    #[command(flatten)]
    pub role: RoleArgs,
    /// Actor id, 0..up.actors.
    #[arg(long)]
    pub id: u32,
    /// Episodes this actor id already finished in the run (`up` passes the count of
    /// its rows in episodes.csv when it restarts an actor or resumes a run): ε
    /// continues from there and the random warm-up is skipped.
    #[arg(long, default_value_t = 0)]
    pub start_episodes: u64,
    /// The supervisor restarts a crashed learner: if the learner vanishes without
    /// ending the run, exit with an error (to be restarted and reconnect) instead of
    /// stopping (`up` sets it over gRPC).
    #[arg(long)]
    pub learner_may_restart: bool,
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
    /// (the actor network 24 → --hidden → 2).
    #[arg(long, default_value = "linear")]
    pub policy: String,
    /// Hidden widths of the `--policy mlp` actor network and of the broadcast weight
    /// set, comma separated (default: the embedded default config's 64,64).
    #[arg(long, default_value = "64,64", value_delimiter = ',')]
    pub hidden: Vec<usize>,
    /// Actor threads making round trips at once (the server batches across them).
    #[arg(long, default_value_t = 1)]
    pub clients: usize,
    /// gRPC with a bearer token on every call (servers check it, clients send it), as
    /// a run with `[auth]` does: what authentication costs.
    #[arg(long)]
    pub token: bool,
    /// Print one JSON object on the last line.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct UpArgs {
    /// Actor processes (overrides up.actors).
    #[arg(long)]
    pub actors: Option<usize>,
    /// TOML config file layered over the embedded default.
    #[arg(long)]
    pub config: Option<std::path::PathBuf>,
    /// Transport of every link (overrides transport.kind).
    #[arg(long)]
    pub transport: Option<roam_proto::transport::TransportKind>,
    /// Override any key: --set section.key=value (repeatable).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub set: Vec<String>,
    /// Run directory (default runs/<run.name or UTC start time>).
    #[arg(long)]
    pub run_dir: Option<std::path::PathBuf>,
    /// Continue the run in --run-dir from its latest checkpoint (its config.toml
    /// is used unless --config is given).
    #[arg(long)]
    pub resume: bool,
    /// Allow a data port on a non-loopback address without TLS and a token
    /// (sets tls.allow_insecure_remote for every child).
    #[arg(long)]
    pub insecure: bool,
}
