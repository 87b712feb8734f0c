//! `orchestrator up`: the whole service on one machine. It resolves the
//! configuration (embedded default ← `--config` ← `--set` ← `--actors` /
//! `--transport`), creates the run directory, locks it (`<run>/lock`: a second run
//! on it is refused naming this `up`'s PID; the learner child runs under this lock)
//! and writes the resolved `config.toml` there, then supervises the roles as child
//! processes:
//!
//! 1. start order: learner, inference server, actors `0..N` — each must answer
//!    `/healthz` with 200 before the next starts (the learner's endpoints are bound
//!    before inference connects to it, inference before the actors);
//! 2. every running child's `/healthz` is probed every `up.liveness_every_ms`; after
//!    `up.liveness_failures` failures in a row it is killed (SIGKILL) and treated as
//!    crashed; a crashed actor or inference server is restarted with backoff and
//!    counted in `roam_process_restarts_total{role}`; the learner is critical: it is
//!    restarted from its checkpoint (over gRPC and shm), five failures in a row end
//!    the run with an error, its clean exit (budget `run.steps` reached) ends the run
//!    with success;
//! 3. the aggregate `/metrics` (every child scraped and merged) and `/status` (JSON)
//!    are served on `metrics.addr`, and a one-line progress summary is logged every
//!    `up.progress_every_ms`;
//! 4. Ctrl-C / SIGTERM stops the actors, then inference, then the learner (so it
//!    writes its final checkpoint), each with SIGTERM, a grace period, SIGKILL;
//!    repeated signals are one request ([`roam_supervise::signals`]);
//! 5. after every child has exited the run's iceoryx2 resources are removed
//!    ([`roam_proto::shm::release_domain`]), so nothing is left in /dev/shm, and at
//!    the start those of earlier runs whose `up` is gone ([`shm_files`]);
//! 6. a progress watchdog ([`watchdog`], `up.watchdog_ms`) stops the run and fails it
//!    when the env steps or the learner's updates stand still too long.
//!
//! Each child's stdout and stderr also go to `<run dir>/logs/<child name>.log`.
//! Ports: a child address with port 0 (`metrics.learner_addr`, `metrics.inference_addr`,
//! `metrics.actor_base_port = 0`, `transport.inference_addr`, `transport.learner_addr`)
//! gets a free port, held until its child starts; fixed ports are checked free up
//! front ([`ports`]). The children are this same binary, or the executable named by
//! `ROAM_ROLE_EXE` (tests point it at stand-in roles that take the same arguments).
//!
//! [`Up`] does it in named stages: configure, children, supervise, release_shm,
//! report.

mod ports;
mod shm_files;
mod status;
mod tls;
mod watchdog;

use std::ffi::OsString;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result, bail};
use roam_config::Config;
use roam_proto::transport::{Link, TransportKind};
use roam_run::{LOCK_HOLDER_ENV, RunDir, RunLock};
use roam_supervise::backoff::{Backoff, RestartPolicy};
use roam_supervise::child::{ChildSpec, HealthCheck, LateArgs, PortHold};
use roam_supervise::liveness::Liveness;
use roam_supervise::supervisor::{StopReason, Supervisor, SupervisorConfig, SupervisorReport};
use roam_telemetry::{
    AggregateView, CancellationToken, MetricsServer, Registry, ServerConfig, SupervisorMetrics, Target, Token,
};
use tokio::net::TcpSocket;

use crate::cli::UpArgs;
use crate::progress::Progress;
use ports::{AssignedPorts, actor_metrics_addr, assign_ports, parse_addr};
use status::{StatusInfo, progress_loop};

/// The value `transport.shm.run` has in the embedded default; `up` replaces it with
/// a name unique to this run so two runs on one host never share services.
const DEFAULT_SHM_RUN: &str = "default";

/// Names the executable `up` starts for the roles instead of itself.
pub const ROLE_EXE_VAR: &str = "ROAM_ROLE_EXE";

pub fn run(args: UpArgs) -> Result<()> {
    let mut up = Up::configure(args)?;
    let (specs, targets) = up.children();
    up.announce();
    let outcome = up.supervise(specs, targets);
    // Every child has exited (the supervisor waits for each): free the shm domain.
    up.release_shm();
    up.report(outcome?)
}

/// One `up` run: its resolved configuration, run directory and ports.
struct Up {
    args: UpArgs,
    cfg: Config,
    token: Option<Token>,
    run_dir: RunDir,
    /// The run directory's lock, held until `up` exits; the learner it starts runs
    /// under it (`roam_run::LOCK_HOLDER_ENV`).
    _lock: RunLock,
    /// The run directory, absolute where possible (children run elsewhere).
    run_path: PathBuf,
    ports: AssignedPorts,
    metrics_addr: SocketAddr,
    /// What `up` itself uses of `[tls]` (generated certificates, its server's TLS).
    tls: tls::UpTls,
    /// What the children run: this binary or `ROAM_ROLE_EXE`.
    exe: PathBuf,
    started: Instant,
}

impl Up {
    /// Resolves the configuration, opens the run directory, names the run's shared
    /// memory, chooses the ports and writes the resolved `config.toml`.
    fn configure(args: UpArgs) -> Result<Up> {
        let exe = match std::env::var_os(ROLE_EXE_VAR) {
            Some(exe) => PathBuf::from(exe),
            None => std::env::current_exe().context("locating the orchestrator binary")?,
        };
        let mut cfg = resolve_config(&args)?;
        let token = cfg.auth.token()?;
        let d = super::roles::sizes(&cfg)?;
        let run_dir = open_run_dir(&args, &cfg)?;
        // Before anything is written: one run per run directory.
        let lock = run_dir.lock()?;
        // The learner's replay, networks and run directory fit, before any child starts.
        crate::resources::check(&cfg, d.obs, d.act, Some(run_dir.path()))?;
        let run_path = run_dir.path().canonicalize().unwrap_or_else(|_| run_dir.path().to_owned());
        name_shm(&mut cfg);
        let ports = assign_ports(&mut cfg)?;
        let metrics_addr = parse_addr("metrics.addr", &cfg.metrics.addr)?;
        let tls = tls::prepare(&mut cfg, &run_dir, token.as_ref())?;
        run_dir.write_config(&cfg.to_toml()?)?;
        let up = Up {
            args,
            cfg,
            token,
            run_dir,
            _lock: lock,
            run_path,
            ports,
            metrics_addr,
            tls,
            exe,
            started: Instant::now(),
        };
        if up.uses_shm() {
            shm_files::remove_stale();
        }
        Ok(up)
    }

    /// Whether the actors must fail when the learner vanishes, to be restarted and
    /// reconnect to the restarted learner: over gRPC (their Push stream is gone).
    /// Over shared memory they need not: their pushes wait (back-pressure, retried)
    /// until the new learner's subscriber takes them.
    fn actors_reconnect(&self) -> bool {
        self.cfg.transport.kind_for(Link::Transitions) == TransportKind::Grpc
    }

    fn backoff(&self) -> Backoff {
        Backoff {
            initial: Duration::from_millis(self.cfg.up.restart_backoff_ms),
            max: Duration::from_millis(self.cfg.up.restart_max_ms),
            ..Backoff::default()
        }
    }

    /// How each running child's `/healthz` is probed (`up.liveness_*`): a SIGSTOPped
    /// or wedged child is killed and restarted.
    fn liveness(&self) -> Liveness {
        let every = Duration::from_millis(self.cfg.up.liveness_every_ms);
        Liveness { every, timeout: every, failures: self.cfg.up.liveness_failures }
    }

    /// The children in start order (learner, inference, actors) and their metrics
    /// endpoints for the aggregate view.
    fn children(&mut self) -> (Vec<ChildSpec>, Vec<Target>) {
        let mut children = vec![self.learner(), self.inference()];
        let holds = std::mem::take(&mut self.ports.actor_holds);
        let mut holds = holds.into_iter();
        for i in 0..self.cfg.up.actors {
            children.push(self.actor(i, holds.next()));
        }
        children.into_iter().unzip()
    }

    /// The learner: critical; restarted on failure from its checkpoint (any transport),
    /// giving up after five failures in a row (a bad checkpoint, a broken disk).
    fn learner(&mut self) -> (ChildSpec, Target) {
        let policy = RestartPolicy::on_failure().with_backoff(self.backoff()).giving_up_after(5);
        let args = vec!["--run-dir".into(), self.run_path.display().to_string()];
        let hold = std::mem::take(&mut self.ports.learner);
        let addr = self.cfg.metrics.learner_addr.clone();
        let (spec, target) = self.child("learner".into(), "learner", &addr, args, policy, hold);
        // First start as asked (`--resume` or a new run); a restart continues from the
        // checkpoint the crashed learner left.
        let resume = self.args.resume;
        let late = LateArgs::new(move |restarts| match (restarts, resume) {
            (0, true) => vec!["--resume".into()],
            (0, false) => vec![],
            _ => vec!["--auto-resume".into()],
        });
        let spec = spec.env(LOCK_HOLDER_ENV, std::process::id().to_string());
        // Its counters (updates) resume from the checkpoint: the aggregate must not add them twice.
        (spec.critical(true).late_args(late), target.restores_counts())
    }

    /// The inference server: a crash (non-zero exit, a signal) is restarted; a clean
    /// exit means the learner finished (the weights stream ended) or someone stopped
    /// it on purpose.
    fn inference(&mut self) -> (ChildSpec, Target) {
        let policy = RestartPolicy::on_failure().with_backoff(self.backoff());
        let hold = std::mem::take(&mut self.ports.inference);
        let addr = self.cfg.metrics.inference_addr.clone();
        self.child("inference".into(), "inference", &addr, vec![], policy, hold)
    }

    /// Actor `i`: as inference, it exits 0 only when the learner ended the run (or on
    /// SIGTERM); a learner that vanished makes it fail when the learner restarts.
    /// (Re)started into a run under way, it continues its id's ε schedule and skips
    /// the random warm-up: counted at each start from what the learner wrote to
    /// episodes.csv (a resumed run's earlier episodes included).
    fn actor(&self, i: usize, hold: Option<TcpSocket>) -> (ChildSpec, Target) {
        let addr = actor_metrics_addr(&self.cfg, &self.ports.actors, i);
        let mut args = vec!["--id".into(), i.to_string()];
        if self.actors_reconnect() {
            args.push("--learner-may-restart".into());
        }
        args.extend(self.tls.actor_sets.iter().cloned());
        let policy = RestartPolicy::on_failure().with_backoff(self.backoff());
        let (spec, target) =
            self.child(format!("actor-{i}"), "actor", &addr, args, policy, hold.into_iter().collect());
        let run = self.run_dir.clone();
        let id = i as u32;
        let late = LateArgs::new(move |_| {
            vec![OsString::from("--start-episodes"), run.episodes_of_actor(id).to_string().into()]
        });
        (spec.late_args(late), target)
    }

    /// One role's child: `<exe> <role> --config <run>/config.toml <args> --metrics-addr
    /// <metrics>`, healthy once `/healthz` answers, its output in `logs/<name>.log`.
    fn child(
        &self,
        name: String,
        role: &str,
        metrics: &str,
        role_args: Vec<String>,
        restart: RestartPolicy,
        hold: Vec<TcpSocket>,
    ) -> (ChildSpec, Target) {
        let config = self.run_dir.config_path().display().to_string();
        let scheme = tls::scheme(&self.cfg);
        let target = Target::new(role, name.clone(), format!("{scheme}://{metrics}/metrics"));
        let log = self.run_dir.logs_dir().join(format!("{name}.log"));
        let spec = ChildSpec::new(name, role, &self.exe)
            .args([role.to_owned(), "--config".into(), config])
            .args(role_args)
            .args(["--metrics-addr".to_owned(), metrics.to_owned()])
            .health(HealthCheck::Http {
                url: format!("{scheme}://{metrics}/healthz"),
                timeout: Duration::from_millis(self.cfg.up.health_timeout_ms),
            })
            .liveness(self.liveness())
            .restart(restart)
            .holding(PortHold::new(hold))
            .log_file(log);
        (spec, target)
    }

    fn announce(&self) {
        tracing::info!(
            "up: run {} | {} actors over {}{} | shm run {} | metrics and status on {}://{}",
            self.run_path.display(),
            self.cfg.up.actors,
            transport_name(self.cfg.transport.kind),
            if self.cfg.tls.on() { " with TLS" } else { "" },
            self.cfg.transport.shm.run,
            if self.tls.server.is_some() { "https" } else { "http" },
            self.metrics_addr,
        );
    }

    /// Runs the children under the supervisor, with the aggregate `/metrics` and
    /// `/status` and the progress line, until the run ends (see the module docs).
    fn supervise(&self, specs: Vec<ChildSpec>, targets: Vec<Target>) -> Result<SupervisorReport> {
        let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
        rt.block_on(async move {
            let shutdown = CancellationToken::new();
            roam_supervise::signals::cancel_on_signals(shutdown.clone())
                .context("installing the signal handlers")?;
            let mut registry = Registry::default();
            let supervisor_config = SupervisorConfig {
                stop_timeout: Duration::from_millis(self.cfg.up.stop_timeout_ms),
                ..Default::default()
            };
            let supervisor = Supervisor::new(supervisor_config, SupervisorMetrics::register(&mut registry));
            // The children inherit the environment, so they find the same token (`[auth]`).
            let view = AggregateView::new(targets)
                .with_local("orchestrator", "orchestrator", Arc::new(registry))
                .with_token(self.token.clone());
            let latest = Arc::new(Mutex::new(Progress::default()));
            let stop_aux = CancellationToken::new();
            // Bound before starting anything: a port in use is an error now, not a hang later.
            let server = self.serve(&supervisor, &view, &latest).await?.spawn(stop_aux.clone());
            let every = Duration::from_millis(self.cfg.up.progress_every_ms);
            let stalled = self.start_watchdog(&view, &shutdown, &stop_aux);
            let progress = tokio::spawn(progress_loop(view, every, latest, stop_aux.clone()));

            let report = supervisor.run(specs, shutdown).await;
            stop_aux.cancel();
            let _ = progress.await;
            if let Ok(Err(e)) = server.await {
                tracing::warn!("metrics server: {e}");
            }
            if let Some(stall) = stalled.lock().unwrap_or_else(|e| e.into_inner()).take() {
                bail!("{stall}");
            }
            Ok(report?)
        })
    }

    /// Starts the progress watchdog (unless `up.watchdog_ms = 0`); what it found, if anything.
    fn start_watchdog(
        &self,
        view: &AggregateView,
        shutdown: &CancellationToken,
        stop: &CancellationToken,
    ) -> Arc<Mutex<Option<watchdog::Stall>>> {
        let verdict = Arc::new(Mutex::new(None));
        if self.cfg.up.watchdog_ms > 0 {
            let dog = watchdog::Watchdog::new(Duration::from_millis(self.cfg.up.watchdog_ms), Instant::now());
            let (view, v) = (view.clone(), verdict.clone());
            tokio::spawn(watchdog::watch(view, dog, v, shutdown.clone(), stop.clone()));
        }
        verdict
    }

    /// Binds the aggregate `/metrics` and `/status` on `metrics.addr`.
    async fn serve(
        &self,
        supervisor: &Supervisor,
        view: &AggregateView,
        latest: &Arc<Mutex<Progress>>,
    ) -> Result<MetricsServer> {
        let status = StatusInfo {
            children: supervisor.status(),
            view: view.clone(),
            latest: latest.clone(),
            run_dir: self.run_path.display().to_string(),
            transport: transport_name(self.cfg.transport.kind),
            actors: self.cfg.up.actors,
            started: Instant::now(),
        };
        let endpoints = view.clone().endpoints().with_status(move || {
            let status = status.clone();
            async move { status.json().await }
        });
        let mut server_config = ServerConfig::new(self.metrics_addr);
        server_config.token = self.token.clone();
        server_config.tls = self.tls.server.clone();
        let addr = self.metrics_addr;
        MetricsServer::bind(&server_config, endpoints)
            .await
            .with_context(|| format!("`metrics.addr` = {addr}: cannot serve /metrics and /status"))
    }

    fn uses_shm(&self) -> bool {
        let t = &self.cfg.transport;
        [t.act, t.transitions, t.weights].iter().any(|k| k.unwrap_or(t.kind) == TransportKind::Shm)
    }

    /// Removes the run's iceoryx2 resources, so nothing is left in /dev/shm.
    fn release_shm(&self) {
        let t = &self.cfg.transport;
        if self.uses_shm()
            && let Err(e) = roam_proto::shm::release_domain(&t.shm)
        {
            tracing::warn!("removing the run's shared memory ({}): {e}", t.shm.run);
        }
    }

    /// Logs how the run ended and its headline, and prints the report as JSON.
    fn report(&self, report: SupervisorReport) -> Result<()> {
        let run_path = self.run_path.display();
        let restarts: u32 = report.children.iter().map(|c| c.restarts).sum();
        match &report.reason {
            StopReason::CriticalFinished { name } => {
                tracing::info!(
                    "up: {name} finished its budget; run complete ({restarts} restarts) in {run_path}"
                )
            }
            StopReason::Requested => tracing::info!("up: stopped on request; run in {run_path}"),
            StopReason::AllExited => tracing::info!("up: every child exited; run in {run_path}"),
        }
        // The headline, from the run's own files (what the learner wrote last).
        let elapsed = self.started.elapsed().as_secs_f64();
        match self.run_dir.summary() {
            Some(s) => tracing::info!("up: {s}; {elapsed:.0} s"),
            None => tracing::info!("up: no episode finished; {elapsed:.0} s"),
        }
        let json = serde_json::json!({ "run_dir": self.run_path, "report": report });
        println!("{}", serde_json::to_string(&json)?);
        Ok(())
    }
}

/// Embedded default ← `--config` (or, resuming without one, the run's own
/// `config.toml`) ← `--set` ← `--actors` / `--transport`.
fn resolve_config(args: &UpArgs) -> Result<Config> {
    let mut sets = args.set.clone();
    if let Some(n) = args.actors {
        sets.push(format!("up.actors={n}"));
    }
    if let Some(kind) = args.transport {
        sets.push(format!("transport.kind=\"{}\"", transport_name(kind)));
    }
    if args.insecure {
        sets.push(super::roles::INSECURE_SET.into());
    }
    let resumed_config = match (&args.run_dir, args.resume, &args.config) {
        (Some(dir), true, None) => {
            // Refuse a snapshot of an unknown format version before reading its keys.
            RunDir::open(dir)?.check_config_snapshot()?;
            Some(dir.join("config.toml")).filter(|p| p.is_file())
        }
        _ => None,
    };
    let file = args.config.clone().or(resumed_config);
    Ok(Config::load(file.as_deref(), &sets)?)
}

/// `--run-dir` (existing, with `--resume`), else a new `runs/<run.name or time>`.
fn open_run_dir(args: &UpArgs, cfg: &Config) -> Result<RunDir> {
    Ok(match (&args.run_dir, args.resume) {
        (Some(dir), true) => RunDir::open(dir).with_context(|| {
            format!("--resume needs an existing run directory; {} is not one", dir.display())
        })?,
        (Some(dir), false) => RunDir::create_or_open(dir)?,
        (None, true) => bail!("--resume needs --run-dir DIR (the run to continue)"),
        (None, false) => {
            let name = (!cfg.run.name.is_empty()).then_some(cfg.run.name.as_str());
            RunDir::create(Path::new("runs"), name)?
        }
    })
}

/// Gives the run's shared memory a name and file prefix of its own: every file of
/// the run in /dev/shm and the iceoryx2 root path starts with it, and
/// release_domain can free the domain without waiting for unrelated runs.
fn name_shm(cfg: &mut Config) {
    if cfg.transport.shm.run == DEFAULT_SHM_RUN {
        cfg.transport.shm.run = unique_shm_run();
    }
    if cfg.transport.shm.prefix.is_none() {
        cfg.transport.shm.prefix = Some(format!("{}_", cfg.transport.shm.run));
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shm_run_names_are_valid_and_per_process() {
        let a = unique_shm_run();
        assert!(a.starts_with(&format!("up{}x", std::process::id())), "{a}");
        assert!(a.chars().all(|c| c.is_ascii_alphanumeric()), "{a}");
    }
}
