//! Hidden, test-only subcommands that exercise the supervisor with real processes:
//! `dummy-child` behaves like a role process as far as supervision can see
//! (serves `/healthz` and `/metrics`, stops on SIGTERM, optionally crashes, never
//! becomes healthy or ignores SIGTERM), and `dummy-up` supervises such children
//! the way `up` supervises the roles. They ship in the binary (one binary plays
//! every part) but are hidden from `--help`.

use std::io::Write;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use anyhow::{Context, bail};
use roam_telemetry::{
    ActorMetrics, AggregateView, CancellationToken, Endpoints, MetricsServer, Registry, ServerConfig,
    SupervisorMetrics, Target,
};
use tokio::signal::unix::{SignalKind, signal};

use crate::backoff::{Backoff, RestartPolicy};
use crate::child::{ChildSpec, HealthCheck};
use crate::cli::{DummyChildArgs, DummyUpArgs};
use crate::supervisor::{Supervisor, SupervisorConfig};

pub fn child(args: DummyChildArgs) -> anyhow::Result<()> {
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    rt.block_on(async move {
        let mut registry = Registry::default();
        let metrics = ActorMetrics::register(&mut registry);
        let ready = Arc::new(AtomicBool::new(!args.never_healthy));
        let config = ServerConfig::new(([127, 0, 0, 1], args.port).into());
        let server =
            MetricsServer::bind(&config, Endpoints::registry(Arc::new(registry)).with_ready(ready)).await?;
        let stop_server = CancellationToken::new();
        let server = server.spawn(stop_server.clone());
        let mut term = signal(SignalKind::terminate())?;
        let crash = async {
            match args.crash_after {
                Some(s) => tokio::time::sleep(Duration::from_secs_f64(s)).await,
                None => std::future::pending().await,
            }
        };
        let finish = async {
            match args.exit_after {
                Some(s) => tokio::time::sleep(Duration::from_secs_f64(s)).await,
                None => std::future::pending().await,
            }
        };
        let work = async {
            // Some "env steps" so the metrics move.
            loop {
                metrics.env_steps.inc();
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
        };
        tokio::select! {
            _ = term.recv() => {}
            _ = crash => {
                eprintln!("dummy-child {}: crashing as asked", args.name);
                std::process::exit(3);
            }
            _ = work => {}
            _ = finish => {
                stop_server.cancel();
                server.await??;
                return Ok(());
            }
        }
        if args.ignore_sigterm {
            // Deaf to further SIGTERMs (the handler stays installed): wait for SIGKILL.
            std::future::pending::<()>().await;
        }
        if let Some(path) = &args.stop_log {
            let mut f = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(path)
                .with_context(|| format!("opening the stop log {}", path.display()))?;
            // One write with O_APPEND: lines of concurrent children never interleave.
            f.write_all(format!("{}\n", args.name).as_bytes())?;
        }
        stop_server.cancel();
        server.await??;
        Ok(())
    })
}

pub fn up(args: DummyUpArgs) -> anyhow::Result<()> {
    let exe = std::env::current_exe().context("locating the orchestrator binary")?;
    let mut specs = Vec::new();
    let mut targets = Vec::new();
    for c in &args.children {
        let parts: Vec<&str> = c.split(':').collect();
        let [name, role, port] = parts[..] else { bail!("--child {c:?}: expected NAME:ROLE:PORT") };
        let port: u16 =
            port.parse().with_context(|| format!("--child {c:?}: port {port:?} is not 1..=65535"))?;
        let mut child_args: Vec<String> =
            vec!["dummy-child".into(), "--port".into(), port.to_string(), "--name".into(), name.into()];
        if let Some(log) = &args.stop_log {
            child_args.push("--stop-log".into());
            child_args.push(log.display().to_string());
        }
        targets.push(Target::new(role, name, format!("http://127.0.0.1:{port}/metrics")));
        let fast =
            Backoff { initial: Duration::from_millis(50), max: Duration::from_secs(1), ..Backoff::default() };
        specs.push(
            ChildSpec::new(name, role, &exe)
                .args(child_args)
                .health(HealthCheck::http(format!("http://127.0.0.1:{port}/healthz")))
                .restart(RestartPolicy::on_failure().with_backoff(fast))
                .critical(role == "learner"),
        );
    }
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    rt.block_on(async move {
        let shutdown = CancellationToken::new();
        crate::signals::cancel_on_signals(shutdown.clone())?;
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
                let status = supervisor.status();
                // The aggregate view `up` serves: every child merged with our own metrics.
                let view = AggregateView::new(targets).with_local(
                    "orchestrator",
                    "orchestrator",
                    Arc::new(registry),
                );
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
        let report = report?;
        println!("{}", serde_json::to_string(&report)?);
        Ok(())
    })
}
