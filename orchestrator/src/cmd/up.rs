//! `orchestrator up`: the whole service on one machine. It resolves the
//! configuration (embedded default ← `--config` ← `--set` ← `--actors` /
//! `--transport`), creates the run directory and writes the resolved `config.toml`
//! there, then supervises the roles as child processes of this same binary:
//!
//! 1. start order: learner, inference server, actors `0..N` — each must answer
//!    `/healthz` with 200 before the next starts (the learner's endpoints are bound
//!    before inference connects to it, inference before the actors);
//! 2. a crashed actor or inference server is restarted with backoff and counted in
//!    `roam_process_restarts_total{role}`; the learner is critical: its failure ends
//!    the run with an error, its clean exit (budget `run.steps` reached) ends the run
//!    with success;
//! 3. the aggregate `/metrics` (every child scraped and merged) and `/status` (JSON)
//!    are served on `metrics.addr`, and a one-line progress summary is logged every
//!    `up.progress_every_ms`;
//! 4. Ctrl-C / SIGTERM stops the actors, then inference, then the learner (so it
//!    writes its final checkpoint), each with SIGTERM, a grace period, SIGKILL;
//! 5. after every child has exited the run's iceoryx2 resources are removed
//!    ([`roam_proto::shm::release_domain`]), so nothing is left in /dev/shm.
//!
//! Ports: a child address with port 0 (`metrics.learner_addr`, `metrics.inference_addr`,
//! `metrics.actor_base_port = 0`, `transport.inference_addr`, `transport.learner_addr`)
//! is replaced by a free port chosen here and written into the resolved config, so
//! parallel runs (tests) need not coordinate. Each chosen port stays bound by `up`
//! until its child starts ([`crate::child::PortHold`]): otherwise another process
//! (a parallel `up` choosing its own ports) could take it in the seconds before.
//! Fixed ports are checked up front: one already in use is an error naming the key,
//! before any child starts.

use std::net::{SocketAddr, TcpListener};
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result, bail};
use roam_proto::transport::{Link, TransportKind};
use roam_telemetry::{
    AggregateView, CancellationToken, MetricsServer, Registry, Samples, ServerConfig, SupervisorMetrics,
    Target, names,
};
use tokio::net::TcpSocket;

use crate::backoff::{Backoff, RestartPolicy};
use crate::child::{ChildSpec, HealthCheck, LateArgs, PortHold};
use crate::cli::UpArgs;
use crate::config::Config;
use crate::progress::{Progress, ProgressTracker, format_progress};
use crate::supervisor::{StatusHandle, StopReason, Supervisor, SupervisorConfig};
use roam_run::RunDir;

/// The value `transport.shm.run` has in the embedded default; `up` replaces it with
/// a name unique to this run so two runs on one host never share services.
const DEFAULT_SHM_RUN: &str = "default";

pub fn run(args: UpArgs) -> Result<()> {
    let exe = std::env::current_exe().context("locating the orchestrator binary")?;

    // --- configuration ------------------------------------------------------
    let mut sets = args.set.clone();
    if let Some(n) = args.actors {
        sets.push(format!("up.actors={n}"));
    }
    if let Some(kind) = args.transport {
        sets.push(format!("transport.kind=\"{}\"", transport_name(kind)));
    }
    // A resumed run without --config continues with its own resolved config.
    let resumed_config = match (&args.run_dir, args.resume, &args.config) {
        (Some(dir), true, None) => Some(dir.join("config.toml")).filter(|p| p.is_file()),
        _ => None,
    };
    let file = args.config.clone().or(resumed_config);
    let mut cfg = Config::load(file.as_deref(), &sets)?;
    let token = cfg.auth.token()?;

    // --- run directory ------------------------------------------------------
    let run_dir = match (&args.run_dir, args.resume) {
        (Some(dir), true) => RunDir::open(dir).with_context(|| {
            format!("--resume needs an existing run directory; {} is not one", dir.display())
        })?,
        (Some(dir), false) => RunDir::create_or_open(dir)?,
        (None, true) => bail!("--resume needs --run-dir DIR (the run to continue)"),
        (None, false) => {
            let name = (!cfg.run.name.is_empty()).then_some(cfg.run.name.as_str());
            RunDir::create(Path::new("runs"), name)?
        }
    };
    let run_path = run_dir.path().canonicalize().unwrap_or_else(|_| run_dir.path().to_owned());

    // --- per-run names and ports -------------------------------------------
    if cfg.transport.shm.run == DEFAULT_SHM_RUN {
        cfg.transport.shm.run = unique_shm_run();
    }
    if cfg.transport.shm.prefix.is_none() {
        // Own prefix: every file of this run in /dev/shm and the iceoryx2 root path
        // starts with it, and release_domain can free the domain without waiting for
        // unrelated runs.
        cfg.transport.shm.prefix = Some(format!("{}_", cfg.transport.shm.run));
    }
    let mut ports = assign_ports(&mut cfg)?;
    let actors = cfg.up.actors;
    let metrics_addr: SocketAddr = parse_addr("metrics.addr", &cfg.metrics.addr)?;

    let config_path = run_dir.config_path();
    run_dir.write_config(&cfg.to_toml()?)?;

    // --- children -----------------------------------------------------------
    let backoff = Backoff {
        initial: Duration::from_millis(cfg.up.restart_backoff_ms),
        max: Duration::from_millis(cfg.up.restart_max_ms),
        ..Backoff::default()
    };
    let config_arg = config_path.display().to_string();
    let mut specs = Vec::with_capacity(actors + 2);
    let mut targets = Vec::with_capacity(actors + 2);
    let mut add = |name: String,
                   role: &str,
                   metrics: &str,
                   role_args: Vec<String>,
                   restart: RestartPolicy,
                   hold: Vec<TcpSocket>| {
        let args: Vec<String> = if args.dummy_roles {
            let port = metrics.rsplit_once(':').map(|(_, p)| p.to_owned()).unwrap_or_default();
            let mut a = vec!["dummy-child".into(), "--port".into(), port, "--name".into(), name.clone()];
            if role == "learner" {
                a.extend(args.dummy_learner_arg.iter().cloned());
            }
            a
        } else {
            let mut a = vec![role.to_owned(), "--config".into(), config_arg.clone()];
            a.extend(role_args);
            a.extend(["--metrics-addr".into(), metrics.to_owned()]);
            a
        };
        targets.push(Target::new(role, name.clone(), format!("http://{metrics}/metrics")));
        specs.push(
            ChildSpec::new(name, role, &exe)
                .args(args)
                .health(HealthCheck::Http {
                    url: format!("http://{metrics}/healthz"),
                    timeout: Duration::from_millis(cfg.up.health_timeout_ms),
                })
                .restart(restart)
                .critical(role == "learner")
                .holding(PortHold::new(hold)),
        );
    };
    // Over gRPC a crashed learner is restarted from its last checkpoint (and replay
    // save); its actors, told so, fail when it vanishes and are restarted to reconnect.
    // Over shared memory a learner crash still ends the run (iceoryx2 gives the
    // actors no sign of a vanished subscriber to act on).
    let learner_restarts =
        !args.dummy_roles && cfg.transport.kind_for(Link::Transitions) == TransportKind::Grpc;
    let learner_args = vec!["--run-dir".to_owned(), run_path.display().to_string()];
    let learner_hold = std::mem::take(&mut ports.learner);
    // A learner that keeps failing (a bad checkpoint, a broken disk) ends the run with
    // its error after five tries rather than restarting forever.
    let learner_policy = if learner_restarts {
        RestartPolicy::on_failure().with_backoff(backoff).giving_up_after(5)
    } else {
        RestartPolicy::never()
    };
    add("learner".into(), "learner", &cfg.metrics.learner_addr, learner_args, learner_policy, learner_hold);
    add(
        "inference".into(),
        "inference",
        &cfg.metrics.inference_addr,
        vec![],
        // A crash (non-zero exit, a signal) is restarted; a clean exit means the learner
        // finished (the weights stream ended) or someone stopped it on purpose.
        RestartPolicy::on_failure().with_backoff(backoff),
        std::mem::take(&mut ports.inference),
    );
    let mut actor_holds = std::mem::take(&mut ports.actor_holds).into_iter();
    for i in 0..actors {
        let addr = actor_metrics_addr(&cfg, &ports.actors, i);
        add(
            format!("actor-{i}"),
            "actor",
            &addr,
            [
                vec!["--id".into(), i.to_string()],
                learner_restarts.then(|| "--learner-may-restart".into()).into_iter().collect(),
            ]
            .concat(),
            // As inference: an actor exits 0 only when the learner ended the run (or on
            // SIGTERM); a learner that vanished makes it fail when the learner restarts.
            RestartPolicy::on_failure().with_backoff(backoff),
            actor_holds.next().into_iter().collect(),
        );
    }
    if !args.dummy_roles {
        // First start as asked (`--resume` or a new run); a restart continues from the
        // checkpoint the crashed learner left.
        let resume = args.resume;
        let spec = specs.iter_mut().find(|s| s.role == "learner").expect("a learner");
        spec.late_args = Some(LateArgs::new(move |restarts| match (restarts, resume) {
            (0, true) => vec!["--resume".into()],
            (0, false) => vec![],
            _ => vec!["--auto-resume".into()],
        }));
    }
    // An actor (re)started into a run that is under way continues its id's ε
    // schedule and skips the random warm-up: counted at each start from what the
    // learner wrote to episodes.csv (a resumed run's earlier episodes included).
    if !args.dummy_roles {
        for spec in specs.iter_mut().filter(|s| s.role == "actor") {
            let id: u32 = spec.name.trim_start_matches("actor-").parse().expect("actor-<i>");
            let run = run_dir.clone();
            spec.late_args = Some(LateArgs::new(move |_| {
                vec!["--start-episodes".into(), run.episodes_of_actor(id).to_string().into()]
            }));
        }
    }

    tracing::info!(
        "up: run {} | {} actors over {} | shm run {} | metrics and status on http://{metrics_addr}",
        run_path.display(),
        actors,
        transport_name(cfg.transport.kind),
        cfg.transport.shm.run,
    );

    let uses_shm = [cfg.transport.act, cfg.transport.transitions, cfg.transport.weights]
        .iter()
        .any(|k| k.unwrap_or(cfg.transport.kind) == TransportKind::Shm);
    let shm = cfg.transport.shm.clone();
    let supervisor_config = SupervisorConfig {
        stop_timeout: Duration::from_millis(cfg.up.stop_timeout_ms),
        ..Default::default()
    };
    let progress_every = Duration::from_millis(cfg.up.progress_every_ms);
    let run_dir_text = run_path.display().to_string();

    let started = Instant::now();
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    let outcome = rt.block_on(async move {
        let shutdown = CancellationToken::new();
        crate::signals::cancel_on_signals(shutdown.clone()).context("installing the signal handlers")?;
        let mut registry = Registry::default();
        let sup_metrics = SupervisorMetrics::register(&mut registry);
        let supervisor = Supervisor::new(supervisor_config, sup_metrics.clone());
        // The children inherit the environment, so they find the same token (`[auth]`).
        let view = AggregateView::new(targets)
            .with_local("orchestrator", "orchestrator", Arc::new(registry))
            .with_token(token.clone());

        // Bind before starting anything: a port in use is an error now, not a hang later.
        let latest = Arc::new(Mutex::new(Progress::default()));
        let status = StatusInfo {
            children: supervisor.status(),
            view: view.clone(),
            latest: latest.clone(),
            run_dir: run_dir_text,
            transport: transport_name(cfg.transport.kind),
            actors,
            started: Instant::now(),
        };
        let endpoints = view.clone().endpoints().with_status(move || {
            let status = status.clone();
            async move { status.json().await }
        });
        let mut server_config = ServerConfig::new(metrics_addr);
        server_config.token = token;
        let server = MetricsServer::bind(&server_config, endpoints)
            .await
            .with_context(|| format!("`metrics.addr` = {metrics_addr}: cannot serve /metrics and /status"))?;
        let stop_aux = CancellationToken::new();
        let server = server.spawn(stop_aux.clone());
        let progress = tokio::spawn(progress_loop(view, progress_every, latest, stop_aux.clone()));

        let report = supervisor.run(specs, shutdown).await;
        stop_aux.cancel();
        let _ = progress.await;
        if let Ok(Err(e)) = server.await {
            tracing::warn!("metrics server: {e}");
        }
        anyhow::Ok(report)
    });

    // Every child has exited (the supervisor waits for each): free the shm domain.
    if uses_shm {
        match roam_proto::shm::release_domain(&shm) {
            Ok(_) => {}
            Err(e) => tracing::warn!("removing the run's shared memory ({}): {e}", shm.run),
        }
    }

    let report = outcome??;
    let restarts: u32 = report.children.iter().map(|c| c.restarts).sum();
    match &report.reason {
        StopReason::CriticalFinished { name } => {
            tracing::info!(
                "up: {name} finished its budget; run complete ({restarts} restarts) in {}",
                run_path.display()
            )
        }
        StopReason::Requested => tracing::info!("up: stopped on request; run in {}", run_path.display()),
        StopReason::AllExited => tracing::info!("up: every child exited; run in {}", run_path.display()),
    }
    // The headline, from the run's own files (what the learner wrote last).
    let elapsed = started.elapsed().as_secs_f64();
    match run_dir.summary() {
        Some(s) => tracing::info!("up: {s}; {elapsed:.0} s"),
        None => tracing::info!("up: no episode finished; {elapsed:.0} s"),
    }
    println!("{}", serde_json::to_string(&serde_json::json!({ "run_dir": run_path, "report": report }))?);
    Ok(())
}

fn transport_name(kind: TransportKind) -> &'static str {
    match kind {
        TransportKind::Grpc => "grpc",
        TransportKind::Shm => "shm",
        TransportKind::Inproc => "inproc",
    }
}

/// `up<pid>x<unix seconds mod 10^6>`: unique among concurrent runs on a host (pids
/// are), short and made of characters valid in iceoryx2 names and file prefixes.
fn unique_shm_run() -> String {
    let secs = SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    format!("up{}x{}", std::process::id(), secs % 1_000_000)
}

fn parse_addr(key: &str, value: &str) -> Result<SocketAddr> {
    value.parse().with_context(|| format!("`{key}` = {value:?}: expected IP:PORT, e.g. 127.0.0.1:9464"))
}

/// A free port on `ip`, kept bound (see [`PortHold`]) until the child that uses it starts.
fn reserve_port(ip: std::net::IpAddr) -> Result<(u16, TcpSocket)> {
    let socket = if ip.is_ipv4() { TcpSocket::new_v4() } else { TcpSocket::new_v6() }
        .context("finding a free port")?;
    socket.bind(SocketAddr::new(ip, 0)).context("finding a free port")?;
    Ok((socket.local_addr()?.port(), socket))
}

/// The ports [`assign_ports`] chose, held per child until it starts.
#[derive(Debug, Default)]
struct AssignedPorts {
    /// Actor i's metrics port, when `metrics.actor_base_port` = 0.
    actors: Vec<u16>,
    learner: Vec<TcpSocket>,
    inference: Vec<TcpSocket>,
    actor_holds: Vec<TcpSocket>,
}

/// Fails with the key's name if `addr` cannot be bound now (in use, or not local).
fn check_free(key: &str, addr: SocketAddr) -> Result<()> {
    TcpListener::bind(addr).map(drop).with_context(|| {
        format!("`{key}` = {addr}: the port is already in use (or the address is not local)")
    })
}

/// Port 0 → a free port, held until its child starts; fixed ports → checked free.
/// Covers every address a child binds. With `metrics.actor_base_port` = 0 each actor
/// gets a free metrics port of its own (told with `--metrics-addr`).
fn assign_ports(cfg: &mut Config) -> Result<AssignedPorts> {
    fn fix(key: &str, value: &mut String, holds: &mut Vec<TcpSocket>) -> Result<()> {
        let mut addr = parse_addr(key, value)?;
        if addr.port() == 0 {
            let (port, hold) = reserve_port(addr.ip())?;
            addr.set_port(port);
            holds.push(hold);
            *value = addr.to_string();
        } else {
            check_free(key, addr)?;
        }
        Ok(())
    }
    let mut a = AssignedPorts::default();
    fix("metrics.learner_addr", &mut cfg.metrics.learner_addr, &mut a.learner)?;
    fix("metrics.inference_addr", &mut cfg.metrics.inference_addr, &mut a.inference)?;
    fix("transport.learner_addr", &mut cfg.transport.learner_addr, &mut a.learner)?;
    fix("transport.inference_addr", &mut cfg.transport.inference_addr, &mut a.inference)?;
    let metrics: SocketAddr = parse_addr("metrics.addr", &cfg.metrics.addr)?;
    check_free("metrics.addr", metrics)?;
    if cfg.metrics.actor_base_port == 0 {
        for _ in 0..cfg.up.actors {
            let (port, hold) = reserve_port(metrics.ip())?;
            a.actors.push(port);
            a.actor_holds.push(hold);
        }
        return Ok(a);
    }
    for i in 0..cfg.up.actors {
        let port = u16::try_from(cfg.metrics.actor_base_port as usize + i).with_context(|| {
            format!("`metrics.actor_base_port` = {} + {i} actors exceeds 65535", cfg.metrics.actor_base_port)
        })?;
        let addr = SocketAddr::new(metrics.ip(), port);
        check_free(&format!("metrics.actor_base_port (+{i}, actor {i})"), addr)?;
    }
    Ok(a)
}

/// The metrics address of actor `i`: `assigned[i]` when ports were assigned, else
/// `metrics.actor_base_port + i`, on the orchestrator's metrics IP.
fn actor_metrics_addr(cfg: &Config, assigned: &[u16], i: usize) -> String {
    let ip = cfg.metrics.addr.rsplit_once(':').map(|(ip, _)| ip).unwrap_or("127.0.0.1");
    match assigned.get(i) {
        Some(port) => format!("{ip}:{port}"),
        None => format!("{ip}:{}", cfg.metrics.actor_base_port as usize + i),
    }
}

/// Keeps the last progress line's figures (rates included) for `/status`.
async fn progress_loop(
    view: AggregateView,
    every: Duration,
    latest: Arc<Mutex<Progress>>,
    stop: CancellationToken,
) {
    let start = Instant::now();
    let mut tracker = ProgressTracker::default();
    let mut tick = tokio::time::interval(every);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        tokio::select! {
            _ = stop.cancelled() => return,
            _ = tick.tick() => {}
        }
        let samples = Samples::new(view.collect().await);
        let p = tracker.observe(start.elapsed().as_secs_f64(), &samples);
        if p.steps_per_s.is_some() {
            tracing::info!(target: "progress", "{}", format_progress(&p));
        }
        *latest.lock().unwrap_or_else(|e| e.into_inner()) = p;
    }
}

/// What `/status` reports.
#[derive(Clone)]
struct StatusInfo {
    children: StatusHandle,
    view: AggregateView,
    latest: Arc<Mutex<Progress>>,
    run_dir: String,
    transport: &'static str,
    actors: usize,
    started: Instant,
}

impl StatusInfo {
    async fn json(&self) -> serde_json::Value {
        // Totals fresh from a scrape now; rates from the progress loop's last tick.
        let samples = Samples::new(self.view.collect().await);
        let mut now = ProgressTracker::default().observe(0.0, &samples);
        {
            let last = self.latest.lock().unwrap_or_else(|e| e.into_inner());
            now.steps_per_s = last.steps_per_s;
            now.updates_per_s = last.updates_per_s;
        }
        let children = self.children.snapshot();
        let mut roles = serde_json::Map::new();
        for role in ["learner", "inference", "actor"] {
            let of_role: Vec<_> = children.iter().filter(|c| c.role == role).collect();
            let up = of_role.iter().filter(|c| c.pid.is_some() && c.state != "exited").count();
            let healthy = of_role.iter().filter(|c| c.state == "running").count();
            let restarts: u32 = of_role.iter().map(|c| c.restarts).sum();
            roles.insert(
                role.into(),
                serde_json::json!({
                    "expected": of_role.len(), "up": up, "healthy": healthy,
                    "all_healthy": healthy == of_role.len(), "restarts": restarts,
                }),
            );
        }
        serde_json::json!({
            "run_dir": self.run_dir,
            "transport": self.transport,
            "actors": self.actors,
            "uptime_s": self.started.elapsed().as_secs_f64(),
            "roles": roles,
            "children": children,
            "env_steps": now.env_steps,
            "env_steps_per_s": now.steps_per_s,
            "updates": now.updates,
            "updates_per_s": now.updates_per_s,
            "episodes": now.episodes,
            "success_rate": now.success_rate,
            "policy_version": now.policy_version,
            "policy_lag": now.policy_lag,
            "replay_size": now.replay_size,
            "restarts_total": samples.sum(names::PROCESS_RESTARTS_TOTAL, &[]),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shm_run_names_are_valid_and_per_process() {
        let a = unique_shm_run();
        assert!(a.starts_with(&format!("up{}x", std::process::id())), "{a}");
        assert!(a.chars().all(|c| c.is_ascii_alphanumeric()), "{a}");
    }

    #[test]
    fn port_zero_is_assigned_and_a_used_port_is_named() {
        let mut cfg = Config::load(
            None,
            &[
                "metrics.learner_addr=127.0.0.1:0".into(),
                "metrics.inference_addr=127.0.0.1:0".into(),
                "metrics.actor_base_port=0".into(),
                "transport.learner_addr=127.0.0.1:0".into(),
                "transport.inference_addr=127.0.0.1:0".into(),
                "metrics.addr=127.0.0.1:0".into(),
                "up.actors=3".into(),
            ],
        )
        .unwrap();
        let assigned = assign_ports(&mut cfg).unwrap();
        assert!(!cfg.metrics.learner_addr.ends_with(":0"), "{}", cfg.metrics.learner_addr);
        assert!(!cfg.transport.inference_addr.ends_with(":0"), "{}", cfg.transport.inference_addr);
        let ports = &assigned.actors;
        assert_eq!(ports.len(), 3);
        assert!(ports.iter().all(|&p| p != 0));
        assert!(actor_metrics_addr(&cfg, ports, 2).ends_with(&format!(":{}", ports[2])));
        // Held until each child starts: nobody else can bind them meanwhile.
        assert_eq!((assigned.learner.len(), assigned.inference.len(), assigned.actor_holds.len()), (2, 2, 3));
        let learner_addr: SocketAddr = cfg.transport.learner_addr.parse().unwrap();
        assert!(TcpListener::bind(learner_addr).is_err(), "the learner's port is held");
        let hold = PortHold::new(assigned.learner);
        hold.release();
        assert_eq!(hold.held(), 0);
        TcpListener::bind(learner_addr).expect("released for the learner");

        let held = TcpListener::bind("127.0.0.1:0").unwrap();
        let port = held.local_addr().unwrap().port();
        let mut cfg = Config::load(None, &[format!("metrics.learner_addr=\"127.0.0.1:{port}\"")]).unwrap();
        let e = format!("{:#}", assign_ports(&mut cfg).unwrap_err());
        assert!(e.contains("metrics.learner_addr") && e.contains("in use"), "{e}");
    }
}
