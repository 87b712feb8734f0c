//! Stand-in children supervised by the real supervisor, as `orchestrator up`
//! supervises the roles (start order, health, restarts, stop tiers, the aggregate
//! endpoint), in a process of its own that tests can signal and kill.

use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, bail};
use clap::Args;
use roam_supervise::backoff::{Backoff, RestartPolicy};
use roam_supervise::child::{ChildSpec, HealthCheck};
use roam_supervise::supervisor::{Supervisor, SupervisorConfig};
use roam_telemetry::{
    AggregateView, CancellationToken, MetricsServer, Registry, ServerConfig, SupervisorMetrics, Target,
};

#[derive(Debug, Args)]
pub struct UpArgs {
    /// A child as NAME:ROLE:PORT; start order is the order given. Role `learner` is critical.
    #[arg(long = "child", required = true)]
    pub children: Vec<String>,
    /// Passed to every child (`child --stop-log`).
    #[arg(long)]
    pub stop_log: Option<std::path::PathBuf>,
    /// Grace period between SIGTERM and SIGKILL, in milliseconds.
    #[arg(long, default_value_t = 5000)]
    pub stop_timeout_ms: u64,
    /// Serve the aggregate /metrics (children + supervisor) and /status here.
    #[arg(long)]
    pub metrics_addr: Option<std::net::SocketAddr>,
}

/// `--child NAME:ROLE:PORT` as a spec running `roam-test-role child`, and its
/// metrics endpoint. Role `learner` is critical; every child restarts fast on failure.
fn child(
    exe: &std::path::Path,
    c: &str,
    stop_log: Option<&std::path::Path>,
) -> anyhow::Result<(ChildSpec, Target)> {
    let parts: Vec<&str> = c.split(':').collect();
    let [name, role, port] = parts[..] else { bail!("--child {c:?}: expected NAME:ROLE:PORT") };
    let port: u16 = port.parse().with_context(|| format!("--child {c:?}: port {port:?} is not 1..=65535"))?;
    let mut child_args: Vec<String> =
        vec!["child".into(), "--port".into(), port.to_string(), "--name".into(), name.into()];
    if let Some(log) = stop_log {
        child_args.push("--stop-log".into());
        child_args.push(log.display().to_string());
    }
    let target = Target::new(role, name, format!("http://127.0.0.1:{port}/metrics"));
    let fast =
        Backoff { initial: Duration::from_millis(50), max: Duration::from_secs(1), ..Backoff::default() };
    let spec = ChildSpec::new(name, role, exe)
        .args(child_args)
        .health(HealthCheck::http(format!("http://127.0.0.1:{port}/healthz")))
        .restart(RestartPolicy::on_failure().with_backoff(fast))
        .critical(role == "learner");
    Ok((spec, target))
}

pub fn run(args: UpArgs) -> anyhow::Result<()> {
    let exe = std::env::current_exe().context("locating roam-test-role")?;
    let children: Vec<(ChildSpec, Target)> = args
        .children
        .iter()
        .map(|c| child(&exe, c, args.stop_log.as_deref()))
        .collect::<anyhow::Result<_>>()?;
    let (specs, targets): (Vec<_>, Vec<_>) = children.into_iter().unzip();
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    rt.block_on(async move {
        let shutdown = CancellationToken::new();
        roam_supervise::signals::cancel_on_signals(shutdown.clone())?;
        let mut registry = Registry::default();
        let metrics = SupervisorMetrics::register(&mut registry);
        let config = SupervisorConfig {
            stop_timeout: Duration::from_millis(args.stop_timeout_ms),
            ..Default::default()
        };
        let supervisor = Supervisor::new(config, metrics);
        let stop_server = CancellationToken::new();
        let server = match args.metrics_addr {
            Some(addr) => {
                // The aggregate view `up` serves: every child merged with our own metrics.
                let view = AggregateView::new(targets).with_local(
                    "orchestrator",
                    "orchestrator",
                    Arc::new(registry),
                );
                let status = supervisor.status();
                let endpoints = view.endpoints().with_status(move || {
                    let children = status.snapshot();
                    async move { serde_json::json!({ "children": children }) }
                });
                Some(
                    MetricsServer::bind(&ServerConfig::new(addr), endpoints)
                        .await?
                        .spawn(stop_server.clone()),
                )
            }
            None => None,
        };
        let report = supervisor.run(specs, shutdown).await;
        stop_server.cancel();
        if let Some(server) = server {
            server.await??;
        }
        println!("{}", serde_json::to_string(&report?)?);
        Ok(())
    })
}
