//! The supervisor `orchestrator up` runs its roles under: it starts child processes
//! in order, waits until each is healthy before starting the next, restarts crashed
//! children with backoff (counting `roam_process_restarts_total{role}`), and on
//! shutdown stops them in reverse start order.
//!
//! Stop order: children are stopped in *tiers*, the reverse of the start order with
//! consecutive children of one role forming one tier (started learner, inference,
//! actor-0, actor-1 → stopped {actor-0, actor-1}, then inference, then learner), so
//! actors stop producing first and the learner, stopped last, can write its final
//! checkpoint. Each tier gets SIGTERM, a grace period, then SIGKILL, before the
//! next tier is signalled. See [`crate::child`] for how orphans are prevented.
//!
//! The run ends when `shutdown` is cancelled (Ctrl-C / SIGTERM via
//! [`crate::signals`]), when a critical child exits for good (success: the run is
//! over, e.g. the learner reached its budget; failure: an error), or when every
//! child has exited for good.
//!
//! How a service puts it together with an aggregate metrics endpoint and signal
//! handling (`orchestrator up` does this for the roles; ports and flags illustrative):
//!
//! ```no_run
//! # async fn up() -> anyhow::Result<()> {
//! use std::sync::Arc;
//! use roam_supervise::backoff::RestartPolicy;
//! use roam_supervise::child::{ChildSpec, HealthCheck};
//! use roam_supervise::signals;
//! use roam_supervise::supervisor::{Supervisor, SupervisorConfig};
//! use roam_telemetry::{AggregateView, CancellationToken, MetricsServer, Registry, ServerConfig};
//! use roam_telemetry::{SupervisorMetrics, Target};
//!
//! let exe = std::env::current_exe()?;
//! let role = |name: &str, role: &str, port: u16, args: &[&str]| {
//!     let spec = ChildSpec::new(name, role, &exe)
//!         .args([role, "--metrics-addr", &format!("127.0.0.1:{port}")])
//!         .args(args.iter().copied())
//!         .health(HealthCheck::http(format!("http://127.0.0.1:{port}/healthz")))
//!         .log_file(format!("runs/demo/logs/{name}.log"));
//!     let target = Target::new(role, name, format!("http://127.0.0.1:{port}/metrics"));
//!     (spec, target)
//! };
//! let (learner, t0) = role("learner", "learner", 9501, &[]);
//! let (inference, t1) = role("inference", "inference", 9502, &[]);
//! let (actor, t2) = role("actor-0", "actor", 9503, &["--id", "0"]);
//! // Start order = dependency order; stop order is the reverse (actors first).
//! let specs = vec![
//!     learner.restart(RestartPolicy::never()).critical(true),
//!     inference.restart(RestartPolicy::always()),
//!     actor.restart(RestartPolicy::always()),
//! ];
//!
//! let shutdown = CancellationToken::new();
//! signals::cancel_on_signals(shutdown.clone())?;
//! let mut registry = Registry::default();
//! let supervisor = Supervisor::new(SupervisorConfig::default(), SupervisorMetrics::register(&mut registry));
//! let view = AggregateView::new(vec![t0, t1, t2]).with_local("orchestrator", "orchestrator", Arc::new(registry));
//! let status = supervisor.status();
//! let endpoints = view.endpoints().with_status(move || {
//!     let children = status.snapshot();
//!     async move { serde_json::json!({ "children": children }) }
//! });
//! let stop_aux = CancellationToken::new();
//! let server = MetricsServer::bind(&ServerConfig::default(), endpoints).await?.spawn(stop_aux.clone());
//!
//! let report = supervisor.run(specs, shutdown).await; // learner done, Ctrl-C, or an error
//! stop_aux.cancel();
//! server.await??;
//! println!("{}", serde_json::to_string(&report?)?);
//! # Ok(()) }
//! ```

use std::collections::HashSet;
use std::process::ExitStatus;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use roam_telemetry::SupervisorMetrics;
use serde::Serialize;
use tokio::process::Child;
use tokio::sync::{mpsc, oneshot};
use tokio_util::sync::CancellationToken;

use crate::backoff::BackoffState;
use crate::child::{self, ChildSpec, Health, HealthCheck, Stopped, describe_exit};
use crate::liveness::{self, ProbeCount, Verdict};

/// Timing of the supervisor.
#[derive(Debug, Clone)]
pub struct SupervisorConfig {
    /// Time a child gets between SIGTERM and SIGKILL.
    pub stop_timeout: Duration,
    /// Interval between health probes while a child starts.
    pub health_poll: Duration,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        Self { stop_timeout: Duration::from_secs(10), health_poll: Duration::from_millis(100) }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum SupervisorError {
    #[error("bad child specification {name:?}: {message}")]
    BadSpec { name: String, message: String },
    #[error("child {name:?}: cannot start {program}: {source}")]
    Spawn { name: String, program: String, source: std::io::Error },
    #[error(
        "child {name:?} did not become healthy: {url} gave no HTTP 200 within {timeout:?} (last: {last})"
    )]
    Unhealthy { name: String, url: String, timeout: Duration, last: String },
    #[error("child {name:?} exited before becoming healthy: {exit}")]
    ExitedBeforeHealthy { name: String, exit: String },
    #[error("critical child {name:?} failed ({exit}); the other children were stopped")]
    CriticalFailed { name: String, exit: String },
}

/// Why the run ended.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub enum StopReason {
    /// `shutdown` was cancelled.
    Requested,
    /// A critical child exited successfully and is not restarted (its job is done).
    CriticalFinished { name: String },
    /// Every child exited and none is restarted.
    AllExited,
}

/// What happened to one child over the run.
#[derive(Debug, Clone, Serialize)]
pub struct ChildReport {
    pub name: String,
    pub role: String,
    pub restarts: u32,
    /// The last exit seen, described (`exit code 0`, `killed by signal 9 (SIGKILL)`).
    pub last_exit: Option<String>,
    /// How the supervisor stopped it; `None` if it had already exited for good.
    pub stopped: Option<String>,
}

impl ChildReport {
    fn new(spec: &ChildSpec) -> Self {
        Self { name: spec.name.clone(), role: spec.role.clone(), restarts: 0, last_exit: None, stopped: None }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct SupervisorReport {
    pub reason: StopReason,
    /// In start order.
    pub children: Vec<ChildReport>,
}

/// Live state of a child, for `/status`.
#[derive(Debug, Clone, Serialize)]
pub struct ChildStatus {
    pub name: String,
    pub role: String,
    pub pid: Option<u32>,
    /// `starting`, `running`, `unresponsive` (failing its liveness probe),
    /// `backoff`, `stopping`, `exited`, `stopped`.
    pub state: &'static str,
    pub restarts: u32,
    pub last_exit: Option<String>,
}

impl ChildStatus {
    fn new(spec: &ChildSpec) -> Self {
        Self {
            name: spec.name.clone(),
            role: spec.role.clone(),
            pid: None,
            state: "starting",
            restarts: 0,
            last_exit: None,
        }
    }
}

/// Shared view of all children's [`ChildStatus`], updated by the supervisor.
#[derive(Debug, Clone, Default)]
pub struct StatusHandle(Arc<Mutex<Vec<ChildStatus>>>);

impl StatusHandle {
    pub fn snapshot(&self) -> Vec<ChildStatus> {
        self.0.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }

    /// Status of the child called `name`.
    pub fn child(&self, name: &str) -> Option<ChildStatus> {
        self.snapshot().into_iter().find(|c| c.name == name)
    }

    fn update(&self, index: usize, f: impl FnOnce(&mut ChildStatus)) {
        if let Some(c) = self.0.lock().unwrap_or_else(|e| e.into_inner()).get_mut(index) {
            f(c);
        }
    }
}

pub struct Supervisor {
    config: SupervisorConfig,
    metrics: SupervisorMetrics,
    status: StatusHandle,
}

/// Sent by a child's task when the child exited for good (no restart).
struct GaveUp {
    index: usize,
    status: ExitStatus,
}

/// A started child's stop token and the task that owns it.
type Task = (CancellationToken, tokio::task::JoinHandle<ChildReport>);

impl Supervisor {
    pub fn new(config: SupervisorConfig, metrics: SupervisorMetrics) -> Self {
        Self { config, metrics, status: StatusHandle::default() }
    }

    /// A handle on the children's live status (for `/status`), valid before `run`.
    pub fn status(&self) -> StatusHandle {
        self.status.clone()
    }

    /// Runs `specs` until the run ends (see the module docs). A child that fails to
    /// start or become healthy is an error naming it; the children already started
    /// are stopped first.
    pub async fn run(
        self,
        specs: Vec<ChildSpec>,
        shutdown: CancellationToken,
    ) -> Result<SupervisorReport, SupervisorError> {
        validate(&specs)?;
        *self.status.0.lock().unwrap_or_else(|e| e.into_inner()) =
            specs.iter().map(ChildStatus::new).collect();
        let (gave_up_tx, gave_up_rx) = mpsc::unbounded_channel::<GaveUp>();
        let tasks = match self.start_in_order(&specs, &shutdown, gave_up_tx).await {
            Ok(tasks) => tasks,
            Err((tasks, error)) => {
                let children = stop_tiers(&specs, tasks).await;
                return error.map_or(Ok(SupervisorReport { reason: StopReason::Requested, children }), Err);
            }
        };
        let outcome = watch(&specs, &shutdown, gave_up_rx).await;
        let children = stop_tiers(&specs, tasks).await;
        outcome.map(|reason| SupervisorReport { reason, children })
    }

    /// Starts the children in order, each healthy before the next. Stopped early by
    /// `shutdown` (no error) or by a child that does not come up (its error), with
    /// the tasks started so far.
    #[allow(clippy::type_complexity)]
    async fn start_in_order(
        &self,
        specs: &[ChildSpec],
        shutdown: &CancellationToken,
        gave_up: mpsc::UnboundedSender<GaveUp>,
    ) -> Result<Vec<Task>, (Vec<Task>, Option<SupervisorError>)> {
        let mut tasks: Vec<Task> = Vec::new();
        for (index, spec) in specs.iter().enumerate() {
            let stop = CancellationToken::new();
            let (ready_tx, ready_rx) = oneshot::channel();
            let task = ChildTask {
                index,
                spec: spec.clone(),
                config: self.config.clone(),
                metrics: self.metrics.clone(),
                status: self.status.clone(),
                stop: stop.clone(),
                gave_up: gave_up.clone(),
            };
            tasks.push((stop, tokio::spawn(task.run(ready_tx))));
            let ready = tokio::select! {
                r = ready_rx => r.unwrap_or(Ok(())),
                _ = shutdown.cancelled() => return Err((tasks, None)),
            };
            if let Err(e) = ready {
                tracing::error!("{e}");
                return Err((tasks, Some(e)));
            }
            tracing::info!(child = %spec.name, role = %spec.role, "child is up");
        }
        Ok(tasks)
    }
}

/// Supervises the started children until asked to stop or the children decide it:
/// a critical child exiting for good, or every child exiting for good.
async fn watch(
    specs: &[ChildSpec],
    shutdown: &CancellationToken,
    mut gave_up: mpsc::UnboundedReceiver<GaveUp>,
) -> Result<StopReason, SupervisorError> {
    let mut exited: HashSet<usize> = HashSet::new();
    loop {
        let event = tokio::select! {
            _ = shutdown.cancelled() => return Ok(StopReason::Requested),
            event = gave_up.recv() => event,
        };
        let Some(GaveUp { index, status }) = event else { return Ok(StopReason::AllExited) };
        exited.insert(index);
        let spec = &specs[index];
        if spec.critical {
            let name = spec.name.clone();
            return if status.success() {
                tracing::info!(child = %name, "critical child finished; stopping the others");
                Ok(StopReason::CriticalFinished { name })
            } else {
                Err(SupervisorError::CriticalFailed { name, exit: describe_exit(status) })
            };
        }
        if exited.len() == specs.len() {
            return Ok(StopReason::AllExited);
        }
    }
}

fn validate(specs: &[ChildSpec]) -> Result<(), SupervisorError> {
    let mut names = HashSet::new();
    for s in specs {
        let bad = |message: &str| SupervisorError::BadSpec { name: s.name.clone(), message: message.into() };
        if s.name.is_empty() {
            return Err(bad("the name is empty"));
        }
        if !names.insert(&s.name) {
            return Err(bad("two children have this name"));
        }
        if s.program.as_os_str().is_empty() {
            return Err(bad("the program is empty"));
        }
        if let HealthCheck::Http { url, .. } = &s.health
            && !(url.starts_with("http://") || url.starts_with("https://"))
        {
            return Err(bad("the health URL must start with http:// or https://"));
        }
    }
    Ok(())
}

/// Stops the children in reverse start order, one tier (consecutive same role) at a
/// time, and collects their reports in start order.
async fn stop_tiers(specs: &[ChildSpec], tasks: Vec<Task>) -> Vec<ChildReport> {
    let mut slots: Vec<Option<Task>> = tasks.into_iter().map(Some).collect();
    let mut reports: Vec<Option<ChildReport>> = vec![None; slots.len()];
    let mut end = slots.len();
    while end > 0 {
        let role = &specs[end - 1].role;
        let mut start = end - 1;
        while start > 0 && specs[start - 1].role == *role {
            start -= 1;
        }
        tracing::info!(role = %role, children = end - start, "stopping");
        let tier: Vec<_> = (start..end).filter_map(|i| slots[i].take().map(|t| (i, t))).collect();
        for (_, (stop, _)) in &tier {
            stop.cancel();
        }
        for (i, (_, handle)) in tier {
            reports[i] = handle.await.ok();
        }
        end = start;
    }
    reports.into_iter().zip(specs).map(|(r, s)| r.unwrap_or_else(|| ChildReport::new(s))).collect()
}

/// The task that owns one child for the whole run.
struct ChildTask {
    index: usize,
    spec: ChildSpec,
    config: SupervisorConfig,
    metrics: SupervisorMetrics,
    status: StatusHandle,
    stop: CancellationToken,
    gave_up: mpsc::UnboundedSender<GaveUp>,
}

/// How one start of a child ended.
enum Outcome {
    /// The supervisor is stopping: the child was stopped.
    Stopped,
    /// It could not be started.
    SpawnFailed(SupervisorError),
    /// It exited before becoming healthy, or did not become healthy in time and was
    /// terminated (`status` is then how it ended).
    NeverHealthy { error: SupervisorError, status: ExitStatus },
    /// It ran healthy for `healthy_for`, then exited.
    Exited { status: ExitStatus, healthy_for: Duration },
}

type Ready = Option<oneshot::Sender<Result<(), SupervisorError>>>;

impl ChildTask {
    /// Starts the child, and again after each failure its policy restarts, until the
    /// supervisor stops it or it is not restarted. The first start answers `ready`.
    async fn run(self, ready: oneshot::Sender<Result<(), SupervisorError>>) -> ChildReport {
        let spec = &self.spec;
        let mut report = ChildReport::new(spec);
        let mut ready = Some(ready);
        let mut backoff = BackoffState::new(spec.restart.backoff);
        let mut failures_in_a_row = 0u32;
        loop {
            let (status, healthy_for) = match self.start_once(&mut report, &mut ready).await {
                Outcome::Stopped => return report,
                Outcome::SpawnFailed(e) => {
                    if let Some(tx) = ready.take() {
                        let _ = tx.send(Err(e));
                        return report;
                    }
                    tracing::error!("{e}");
                    if !self.backoff_then_count(&mut backoff, None, &mut report).await {
                        return report;
                    }
                    continue;
                }
                Outcome::NeverHealthy { error, status } => {
                    if let Some(tx) = ready.take() {
                        let _ = tx.send(Err(error));
                        return report;
                    }
                    tracing::warn!("{error}; restarting it");
                    (status, None)
                }
                Outcome::Exited { status, healthy_for } => {
                    if !spec.restart.should_restart(status) {
                        tracing::info!(child = %spec.name, exit = %describe_exit(status), "exited; not restarted");
                        self.status.update(self.index, |c| c.state = "exited");
                        let _ = self.gave_up.send(GaveUp { index: self.index, status });
                        return report;
                    }
                    tracing::warn!(child = %spec.name, exit = %describe_exit(status), "exited; restarting it");
                    (status, Some(healthy_for))
                }
            };
            if self.exhausted(&mut failures_in_a_row, healthy_for, status) {
                return report;
            }
            if !self.backoff_then_count(&mut backoff, healthy_for, &mut report).await {
                return report;
            }
        }
    }

    /// One start of the child, to its end; its output is copied to the end too.
    async fn start_once(&self, report: &mut ChildReport, ready: &mut Ready) -> Outcome {
        let spec = &self.spec;
        self.status.update(self.index, |c| c.state = "starting");
        let (mut child, tee) = match child::spawn(spec, report.restarts) {
            Ok(started) => started,
            Err(source) => {
                let program = spec.program.display().to_string();
                return Outcome::SpawnFailed(SupervisorError::Spawn {
                    name: spec.name.clone(),
                    program,
                    source,
                });
            }
        };
        let pid = child.id();
        self.status.update(self.index, |c| c.pid = pid);
        tracing::debug!(child = %spec.name, ?pid, "started");
        let outcome = self.watch(&mut child, report, ready).await;
        if let Some(tee) = tee {
            tee.finish().await;
        }
        outcome
    }

    /// Waits for the started child to become healthy, then for it to exit.
    async fn watch(&self, child: &mut Child, report: &mut ChildReport, ready: &mut Ready) -> Outcome {
        let spec = &self.spec;
        match child::wait_healthy(child, &spec.health, self.config.health_poll, &self.stop).await {
            Health::Healthy => {}
            Health::Cancelled => {
                self.stop_child(child, report).await;
                return Outcome::Stopped;
            }
            Health::Exited(status) => {
                report.last_exit = Some(describe_exit(status));
                self.status.update(self.index, |c| c.last_exit = report.last_exit.clone());
                let error = SupervisorError::ExitedBeforeHealthy {
                    name: spec.name.clone(),
                    exit: describe_exit(status),
                };
                return Outcome::NeverHealthy { error, status };
            }
            Health::TimedOut { url, timeout, last } => {
                let (_, status) = child::terminate(child, self.config.stop_timeout).await;
                report.last_exit = status.map(describe_exit);
                let error = SupervisorError::Unhealthy { name: spec.name.clone(), url, timeout, last };
                let status =
                    status.unwrap_or_else(|| std::os::unix::process::ExitStatusExt::from_raw(1 << 8));
                return Outcome::NeverHealthy { error, status };
            }
        }
        let healthy_since = Instant::now();
        self.status.update(self.index, |c| c.state = "running");
        if let Some(tx) = ready.take() {
            let _ = tx.send(Ok(()));
        }
        let status = tokio::select! {
            status = child.wait() => status,
            _ = self.stop.cancelled() => {
                self.stop_child(child, report).await;
                return Outcome::Stopped;
            }
            dead = self.probe_until_dead() => {
                tracing::error!(child = %spec.name, "{dead}; killing it");
                if let Some(pid) = child.id() {
                    child::signal_group(pid, libc::SIGKILL);
                }
                child.wait().await
            }
        };
        let Ok(status) = status else {
            // wait() itself failed (not expected on Linux): treat as a lost child.
            tracing::error!(child = %spec.name, "lost track of the child process");
            return Outcome::Stopped;
        };
        let exit = describe_exit(status);
        report.last_exit = Some(exit.clone());
        self.status.update(self.index, |c| {
            c.pid = None;
            c.last_exit = Some(exit);
        });
        Outcome::Exited { status, healthy_for: healthy_since.elapsed() }
    }

    /// Probes the running child's health URL by its liveness settings and returns
    /// (why) once it failed too often in a row; never returns without them. Each
    /// failure marks it `unresponsive`, a success `running` again.
    async fn probe_until_dead(&self) -> String {
        let (Some(live), HealthCheck::Http { url, .. }) = (self.spec.liveness, &self.spec.health) else {
            return std::future::pending().await;
        };
        let mut count = ProbeCount::default();
        loop {
            tokio::time::sleep(live.every).await;
            match count.record(liveness::probe(url, live.timeout).await, live.failures) {
                Verdict::Live => self.status.update(self.index, |c| c.state = "running"),
                Verdict::Unresponsive { in_a_row, reason } => {
                    tracing::warn!(child = %self.spec.name, "liveness probe failed ({in_a_row} in a row): {reason}");
                    self.status.update(self.index, |c| c.state = "unresponsive");
                }
                Verdict::Dead { in_a_row, reason } => {
                    return format!("failed its liveness probe {in_a_row} times in a row (last: {reason})");
                }
            }
        }
    }

    /// Counts a failed run of the child toward its policy's `max_failures_in_a_row`
    /// (a run healthy for `backoff.reset_after` clears the count); `true` when that
    /// is exhausted: the supervisor is then told, as for a child not restarted.
    fn exhausted(&self, failures: &mut u32, healthy_for: Option<Duration>, status: ExitStatus) -> bool {
        if healthy_for.is_some_and(|d| d >= self.spec.restart.backoff.reset_after) {
            *failures = 0;
        }
        *failures += 1;
        match self.spec.restart.max_failures_in_a_row {
            Some(max) if *failures >= max => {
                tracing::error!(
                    child = %self.spec.name,
                    exit = %describe_exit(status),
                    "failed {failures} times in a row; not restarted again"
                );
                self.status.update(self.index, |c| c.state = "exited");
                let _ = self.gave_up.send(GaveUp { index: self.index, status });
                true
            }
            _ => false,
        }
    }

    /// Waits out the backoff delay and counts the coming restart; `false` if the
    /// supervisor is stopping instead.
    async fn backoff_then_count(
        &self,
        backoff: &mut BackoffState,
        healthy_for: Option<Duration>,
        report: &mut ChildReport,
    ) -> bool {
        let delay = backoff.next_delay(healthy_for);
        self.status.update(self.index, |c| c.state = "backoff");
        tokio::select! {
            _ = tokio::time::sleep(delay) => {}
            _ = self.stop.cancelled() => {
                self.status.update(self.index, |c| c.state = "stopped");
                return false;
            }
        }
        report.restarts += 1;
        self.metrics.record_restart(&self.spec.role);
        self.status.update(self.index, |c| c.restarts += 1);
        true
    }

    async fn stop_child(&self, child: &mut Child, report: &mut ChildReport) {
        self.status.update(self.index, |c| c.state = "stopping");
        let (how, status) = child::terminate(child, self.config.stop_timeout).await;
        report.stopped = Some(match how {
            Stopped::Terminated => "terminated".into(),
            Stopped::Killed => "killed".into(),
        });
        report.last_exit = status.map(describe_exit);
        tracing::info!(child = %self.spec.name, stopped = ?how, exit = ?report.last_exit, "stopped");
        self.status.update(self.index, |c| {
            c.state = "stopped";
            c.pid = None;
            c.last_exit = report.last_exit.clone();
        });
    }
}
