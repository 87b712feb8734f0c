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
//! How `orchestrator up` puts it together with the aggregate metrics endpoint, the
//! progress line and signal handling (ports and role flags illustrative):
//!
//! ```no_run
//! # async fn up() -> anyhow::Result<()> {
//! use std::sync::Arc;
//! use std::time::Duration;
//! use roam_orchestrator::backoff::RestartPolicy;
//! use roam_orchestrator::child::{ChildSpec, HealthCheck};
//! use roam_orchestrator::supervisor::{Supervisor, SupervisorConfig};
//! use roam_orchestrator::{progress, signals};
//! use roam_telemetry::{AggregateView, CancellationToken, MetricsServer, Registry, ServerConfig};
//! use roam_telemetry::{SupervisorMetrics, Target};
//!
//! let exe = std::env::current_exe()?;
//! let role = |name: &str, role: &str, port: u16, args: &[&str]| {
//!     let spec = ChildSpec::new(name, role, &exe)
//!         .args([role, "--metrics-addr", &format!("127.0.0.1:{port}")])
//!         .args(args.iter().copied())
//!         .health(HealthCheck::http(format!("http://127.0.0.1:{port}/healthz")));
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
//! let endpoints = view.clone().endpoints().with_status(move || {
//!     let children = status.snapshot();
//!     async move { serde_json::json!({ "children": children }) }
//! });
//! let stop_aux = CancellationToken::new();
//! let server = MetricsServer::bind(&ServerConfig::default(), endpoints).await?.spawn(stop_aux.clone());
//! tokio::spawn(progress::log_progress(view, Duration::from_secs(5), stop_aux.clone()));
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
use tokio::sync::{mpsc, oneshot};
use tokio_util::sync::CancellationToken;

use crate::backoff::BackoffState;
use crate::child::{self, ChildSpec, Health, HealthCheck, Stopped, describe_exit};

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
    /// `starting`, `running`, `backoff`, `stopping`, `exited`, `stopped`.
    pub state: &'static str,
    pub restarts: u32,
    pub last_exit: Option<String>,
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
        *self.status.0.lock().unwrap_or_else(|e| e.into_inner()) = specs
            .iter()
            .map(|s| ChildStatus {
                name: s.name.clone(),
                role: s.role.clone(),
                pid: None,
                state: "starting",
                restarts: 0,
                last_exit: None,
            })
            .collect();

        let (gave_up_tx, mut gave_up_rx) = mpsc::unbounded_channel::<GaveUp>();
        let mut tasks: Vec<(CancellationToken, tokio::task::JoinHandle<ChildReport>)> = Vec::new();

        // Start in order, each healthy before the next.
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
                gave_up: gave_up_tx.clone(),
            };
            tasks.push((stop, tokio::spawn(task.run(ready_tx))));
            let ready = tokio::select! {
                r = ready_rx => r.unwrap_or(Ok(())),
                _ = shutdown.cancelled() => {
                    let children = stop_tiers(&specs, tasks).await;
                    return Ok(SupervisorReport { reason: StopReason::Requested, children });
                }
            };
            if let Err(e) = ready {
                tracing::error!("{e}");
                stop_tiers(&specs, tasks).await;
                return Err(e);
            }
            tracing::info!(child = %spec.name, role = %spec.role, "child is up");
        }
        drop(gave_up_tx);

        // Supervise until asked to stop or the children decide it.
        let mut exited: HashSet<usize> = HashSet::new();
        let outcome: Result<StopReason, SupervisorError> = loop {
            tokio::select! {
                _ = shutdown.cancelled() => break Ok(StopReason::Requested),
                event = gave_up_rx.recv() => {
                    let Some(GaveUp { index, status }) = event else { break Ok(StopReason::AllExited) };
                    exited.insert(index);
                    let spec = &specs[index];
                    if spec.critical {
                        let name = spec.name.clone();
                        break if status.success() {
                            tracing::info!(child = %name, "critical child finished; stopping the others");
                            Ok(StopReason::CriticalFinished { name })
                        } else {
                            Err(SupervisorError::CriticalFailed { name, exit: describe_exit(status) })
                        };
                    }
                    if exited.len() == specs.len() {
                        break Ok(StopReason::AllExited);
                    }
                }
            }
        };
        let children = stop_tiers(&specs, tasks).await;
        outcome.map(|reason| SupervisorReport { reason, children })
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
            && !url.starts_with("http://")
        {
            return Err(bad("the health URL must start with http://"));
        }
    }
    Ok(())
}

/// Stops the children in reverse start order, one tier (consecutive same role) at a
/// time, and collects their reports in start order.
async fn stop_tiers(
    specs: &[ChildSpec],
    tasks: Vec<(CancellationToken, tokio::task::JoinHandle<ChildReport>)>,
) -> Vec<ChildReport> {
    let mut slots: Vec<Option<(CancellationToken, tokio::task::JoinHandle<ChildReport>)>> =
        tasks.into_iter().map(Some).collect();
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
    reports
        .into_iter()
        .zip(specs)
        .map(|(r, s)| {
            r.unwrap_or_else(|| ChildReport {
                name: s.name.clone(),
                role: s.role.clone(),
                restarts: 0,
                last_exit: None,
                stopped: None,
            })
        })
        .collect()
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

impl ChildTask {
    async fn run(self, ready: oneshot::Sender<Result<(), SupervisorError>>) -> ChildReport {
        let spec = &self.spec;
        let mut report = ChildReport {
            name: spec.name.clone(),
            role: spec.role.clone(),
            restarts: 0,
            last_exit: None,
            stopped: None,
        };
        let mut ready = Some(ready);
        let mut backoff = BackoffState::new(spec.restart.backoff);
        let mut failures_in_a_row = 0u32;
        loop {
            self.status.update(self.index, |c| c.state = "starting");
            let mut child = match child::spawn(spec, report.restarts) {
                Ok(c) => c,
                Err(source) => {
                    let e = SupervisorError::Spawn {
                        name: spec.name.clone(),
                        program: spec.program.display().to_string(),
                        source,
                    };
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
            };
            let pid = child.id();
            self.status.update(self.index, |c| c.pid = pid);
            tracing::debug!(child = %spec.name, ?pid, "started");

            // Health.
            let healthy_since;
            match child::wait_healthy(&mut child, &spec.health, self.config.health_poll, &self.stop).await {
                Health::Healthy => {
                    healthy_since = Instant::now();
                    self.status.update(self.index, |c| c.state = "running");
                    if let Some(tx) = ready.take() {
                        let _ = tx.send(Ok(()));
                    }
                }
                Health::Cancelled => {
                    self.stop_child(&mut child, &mut report).await;
                    return report;
                }
                Health::Exited(status) => {
                    report.last_exit = Some(describe_exit(status));
                    self.status.update(self.index, |c| c.last_exit = report.last_exit.clone());
                    if let Some(tx) = ready.take() {
                        let _ = tx.send(Err(SupervisorError::ExitedBeforeHealthy {
                            name: spec.name.clone(),
                            exit: describe_exit(status),
                        }));
                        return report;
                    }
                    tracing::warn!(child = %spec.name, exit = %describe_exit(status), "exited before becoming healthy");
                    if self.exhausted(&mut failures_in_a_row, None, status) {
                        return report;
                    }
                    if !self.backoff_then_count(&mut backoff, None, &mut report).await {
                        return report;
                    }
                    continue;
                }
                Health::TimedOut { url, timeout, last } => {
                    let (_, status) = child::terminate(&mut child, self.config.stop_timeout).await;
                    report.last_exit = status.map(describe_exit);
                    let e = SupervisorError::Unhealthy { name: spec.name.clone(), url, timeout, last };
                    if let Some(tx) = ready.take() {
                        let _ = tx.send(Err(e));
                        return report;
                    }
                    tracing::warn!("{e}; restarting it");
                    let status =
                        status.unwrap_or_else(|| std::os::unix::process::ExitStatusExt::from_raw(1 << 8));
                    if self.exhausted(&mut failures_in_a_row, None, status) {
                        return report;
                    }
                    if !self.backoff_then_count(&mut backoff, None, &mut report).await {
                        return report;
                    }
                    continue;
                }
            }

            // Running.
            let status = tokio::select! {
                status = child.wait() => status,
                _ = self.stop.cancelled() => {
                    self.stop_child(&mut child, &mut report).await;
                    return report;
                }
            };
            let Ok(status) = status else {
                // wait() itself failed (not expected on Linux): treat as a lost child.
                tracing::error!(child = %spec.name, "lost track of the child process");
                return report;
            };
            let exit = describe_exit(status);
            report.last_exit = Some(exit.clone());
            self.status.update(self.index, |c| {
                c.pid = None;
                c.last_exit = Some(exit.clone());
            });
            if !spec.restart.should_restart(status) {
                tracing::info!(child = %spec.name, %exit, "exited; not restarted");
                self.status.update(self.index, |c| c.state = "exited");
                let _ = self.gave_up.send(GaveUp { index: self.index, status });
                return report;
            }
            if self.exhausted(&mut failures_in_a_row, Some(healthy_since.elapsed()), status) {
                return report;
            }
            tracing::warn!(child = %spec.name, %exit, "exited; restarting it");
            if !self.backoff_then_count(&mut backoff, Some(healthy_since.elapsed()), &mut report).await {
                return report;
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

    async fn stop_child(&self, child: &mut tokio::process::Child, report: &mut ChildReport) {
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
