//! A stand-in child process: serves `/healthz` and `/metrics` (with an env-step
//! counter that moves, or on request stands still) like a role, stops on SIGTERM, and on request crashes,
//! finishes, never becomes healthy or ignores SIGTERM.

use std::io::Write;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use anyhow::Context;
use clap::Args;
use roam_telemetry::{ActorMetrics, CancellationToken, Endpoints, MetricsServer, Registry, ServerConfig};
use tokio::signal::unix::{SignalKind, signal};

#[derive(Debug, Args)]
pub struct ChildArgs {
    /// Port of its metrics server on 127.0.0.1.
    #[arg(long)]
    pub port: u16,
    /// Name written to the stop log.
    #[arg(long, default_value = "dummy")]
    pub name: String,
    #[command(flatten)]
    pub behaviour: Behaviour,
}

/// What the stand-in does besides serving.
#[derive(Debug, Args)]
pub struct Behaviour {
    /// Exit with status 3 this many seconds after starting.
    #[arg(long)]
    pub crash_after: Option<f64>,
    /// Exit with status 0 this many seconds after starting (a learner at its budget).
    #[arg(long)]
    pub exit_after: Option<f64>,
    /// Answer 503 on /healthz forever.
    #[arg(long)]
    pub never_healthy: bool,
    /// Ignore SIGTERM (the supervisor must SIGKILL it).
    #[arg(long)]
    pub ignore_sigterm: bool,
    /// Append `<name>` to this file on SIGTERM, before exiting.
    #[arg(long)]
    pub stop_log: Option<std::path::PathBuf>,
    /// Keep the env-step counter still (a run that makes no progress).
    #[arg(long)]
    pub no_steps: bool,
}

pub fn run(args: ChildArgs) -> anyhow::Result<()> {
    let b = &args.behaviour;
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    rt.block_on(async move {
        let mut registry = Registry::default();
        let metrics = ActorMetrics::register(&mut registry);
        let ready = Arc::new(AtomicBool::new(!b.never_healthy));
        let config = ServerConfig::new(([127, 0, 0, 1], args.port).into());
        let server =
            MetricsServer::bind(&config, Endpoints::registry(Arc::new(registry)).with_ready(ready)).await?;
        let stop_server = CancellationToken::new();
        let server = server.spawn(stop_server.clone());
        let _ =
            writeln!(std::io::stderr(), "{}: serving /healthz and /metrics on port {}", args.name, args.port);
        let mut term = signal(SignalKind::terminate())?;
        let work = async {
            // Some "env steps" so the metrics move (unless asked to stand still).
            loop {
                if !b.no_steps {
                    metrics.env_steps.inc();
                }
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
        };
        tokio::select! {
            _ = term.recv() => {}
            _ = sleep_or_never(b.crash_after) => {
                // Not eprintln!: with the supervisor gone, stderr may be a broken pipe.
                let _ = writeln!(std::io::stderr(), "{}: crashing as asked", args.name);
                std::process::exit(3);
            }
            _ = work => {}
            _ = sleep_or_never(b.exit_after) => {
                stop_server.cancel();
                server.await??;
                return Ok(());
            }
        }
        if b.ignore_sigterm {
            // Deaf to further SIGTERMs (the handler stays installed): wait for SIGKILL.
            std::future::pending::<()>().await;
        }
        if let Some(path) = &b.stop_log {
            append_stop_log(path, &args.name)?;
        }
        stop_server.cancel();
        server.await??;
        Ok(())
    })
}

/// Sleeps `seconds` when given, else never returns (a behaviour not asked for).
async fn sleep_or_never(seconds: Option<f64>) {
    match seconds {
        Some(s) => tokio::time::sleep(Duration::from_secs_f64(s)).await,
        None => std::future::pending().await,
    }
}

/// Appends `name` and a newline to the stop log at `path`.
fn append_stop_log(path: &std::path::Path, name: &str) -> anyhow::Result<()> {
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .with_context(|| format!("opening the stop log {}", path.display()))?;
    // One write with O_APPEND: lines of concurrent children never interleave.
    f.write_all(format!("{}\n", name).as_bytes())?;
    Ok(())
}
