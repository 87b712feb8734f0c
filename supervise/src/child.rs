//! One supervised child process: its specification, how it is started so that it
//! can never outlive the supervisor, how its health is awaited, and how it is
//! stopped (SIGTERM, a grace period, then SIGKILL).
//!
//! No orphans, by two mechanisms:
//! - each child leads its own process group (`setpgid(0, 0)`), so a terminal's
//!   Ctrl-C reaches only the supervising process, which then stops the children in its own
//!   order, and a stop signal sent to the group also reaches grandchildren;
//! - each child asks the kernel for `SIGTERM` when its parent dies
//!   (`prctl(PR_SET_PDEATHSIG)`), so even `kill -9` of the supervising process stops them.
//!   The kernel sends it when the *thread* that forked exits; children are spawned
//!   from tokio tasks, i.e. from runtime worker threads that live as long as the
//!   runtime (never from `spawn_blocking` threads, which are reaped when idle).

use std::ffi::OsString;
use std::path::PathBuf;
use std::process::{ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::process::{Child, Command};
use tokio_util::sync::CancellationToken;

use crate::backoff::RestartPolicy;
use crate::liveness::Liveness;
use crate::log::Tee;

/// How the supervisor knows a child is up.
#[derive(Debug, Clone, PartialEq)]
pub enum HealthCheck {
    /// Healthy once started.
    None,
    /// Healthy once `GET url` answers 200, within `timeout` of starting.
    Http { url: String, timeout: Duration },
}

impl HealthCheck {
    /// `GET url` must answer 200 within 30 s of the start.
    pub fn http(url: impl Into<String>) -> Self {
        Self::Http { url: url.into(), timeout: Duration::from_secs(30) }
    }
}

/// Ports chosen for a child and kept bound until the moment it is first started, so
/// that no other process on the host can take them in between: `up` chooses every
/// child's ports before starting the first one, and the children start one after
/// another over seconds. The sockets are bound but not listening (a connection to
/// a child that has not started yet is refused at once, as without the hold) and
/// close-on-exec; released (closed) right before the spawn, and the child binds the
/// ports itself.
#[derive(Debug, Clone, Default)]
pub struct PortHold(Arc<Mutex<Vec<tokio::net::TcpSocket>>>);

impl PortHold {
    pub fn new(sockets: Vec<tokio::net::TcpSocket>) -> Self {
        PortHold(Arc::new(Mutex::new(sockets)))
    }

    /// Closes the held sockets (idempotent).
    pub fn release(&self) {
        self.0.lock().unwrap_or_else(|e| e.into_inner()).clear();
    }

    /// How many sockets are still held.
    pub fn held(&self) -> usize {
        self.0.lock().unwrap_or_else(|e| e.into_inner()).len()
    }
}

/// Arguments computed each time the child is (re)started, appended after `args`,
/// from the number of restarts so far (e.g. how far the run already got when an
/// actor is restarted, or to resume a restarted learner).
#[derive(Clone)]
pub struct LateArgs(Arc<dyn Fn(u32) -> Vec<OsString> + Send + Sync>);

impl LateArgs {
    pub fn new(f: impl Fn(u32) -> Vec<OsString> + Send + Sync + 'static) -> Self {
        LateArgs(Arc::new(f))
    }
}

impl std::fmt::Debug for LateArgs {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("LateArgs(..)")
    }
}

/// A child process to run and keep running.
#[derive(Debug, Clone)]
pub struct ChildSpec {
    /// Unique name, e.g. `actor-0`.
    pub name: String,
    /// Role, e.g. `actor`; labels `roam_process_restarts_total{role}` and groups
    /// children into stop tiers.
    pub role: String,
    pub program: PathBuf,
    pub args: Vec<OsString>,
    /// Extra environment variables (the supervisor's own are inherited).
    pub env: Vec<(OsString, OsString)>,
    pub health: HealthCheck,
    /// Probing the health URL while it runs; `None`: only at the start.
    pub liveness: Option<Liveness>,
    pub restart: RestartPolicy,
    /// Whether the run ends when this child exits for good (the learner).
    pub critical: bool,
    /// Ports reserved for the child until its first start.
    pub ports: PortHold,
    /// Arguments computed at each start.
    pub late_args: Option<LateArgs>,
    /// A file that also receives the child's stdout and stderr, appended over
    /// restarts (they still reach the supervisor's own stdout and stderr); see
    /// [`crate::log`].
    pub log_file: Option<PathBuf>,
}

impl ChildSpec {
    /// A child with no health check, restarted on failure, not critical.
    pub fn new(name: impl Into<String>, role: impl Into<String>, program: impl Into<PathBuf>) -> Self {
        Self {
            name: name.into(),
            role: role.into(),
            program: program.into(),
            args: Vec::new(),
            env: Vec::new(),
            health: HealthCheck::None,
            liveness: None,
            restart: RestartPolicy::on_failure(),
            critical: false,
            ports: PortHold::default(),
            late_args: None,
            log_file: None,
        }
    }

    pub fn log_file(mut self, path: impl Into<PathBuf>) -> Self {
        self.log_file = Some(path.into());
        self
    }

    pub fn late_args(mut self, late: LateArgs) -> Self {
        self.late_args = Some(late);
        self
    }

    pub fn holding(mut self, ports: PortHold) -> Self {
        self.ports = ports;
        self
    }

    pub fn args<I, S>(mut self, args: I) -> Self
    where
        I: IntoIterator<Item = S>,
        S: Into<OsString>,
    {
        self.args.extend(args.into_iter().map(Into::into));
        self
    }

    pub fn env(mut self, key: impl Into<OsString>, value: impl Into<OsString>) -> Self {
        self.env.push((key.into(), value.into()));
        self
    }

    pub fn health(mut self, health: HealthCheck) -> Self {
        self.health = health;
        self
    }

    /// Probe the health URL while the child runs; killed after too many failures.
    pub fn liveness(mut self, liveness: Liveness) -> Self {
        self.liveness = Some(liveness);
        self
    }

    pub fn restart(mut self, restart: RestartPolicy) -> Self {
        self.restart = restart;
        self
    }

    pub fn critical(mut self, critical: bool) -> Self {
        self.critical = critical;
        self
    }
}

/// Starts the child (restarted `restarts` times before) in its own process group
/// with a parent-death signal, its output copied to its log file if it has one.
pub(crate) fn spawn(spec: &ChildSpec, restarts: u32) -> std::io::Result<(Child, Option<Tee>)> {
    let log = spec.log_file.as_deref().map(crate::log::open).transpose()?;
    let mut cmd = Command::new(&spec.program);
    if log.is_some() {
        cmd.stdout(Stdio::piped()).stderr(Stdio::piped());
    }
    let late = spec.late_args.as_ref().map(|f| (f.0)(restarts)).unwrap_or_default();
    cmd.args(&spec.args)
        .args(late)
        .envs(spec.env.iter().map(|(k, v)| (k, v)))
        .stdin(Stdio::null())
        .process_group(0)
        // Backstop only: the supervisor always waits for its children itself.
        .kill_on_drop(true);
    let parent = std::process::id();
    // SAFETY: the closure runs between fork and exec and only makes
    // async-signal-safe system calls (prctl, getppid), allocating nothing.
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong, 0, 0, 0) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // The parent may have died between fork and prctl: then no signal comes.
            if libc::getppid() as u32 != parent {
                return Err(std::io::Error::other("the supervisor exited while starting the child"));
            }
            Ok(())
        });
    }
    // The child binds the ports held for it: close them at the last moment.
    spec.ports.release();
    let mut child = cmd.spawn()?;
    let tee = match log {
        Some(file) => Some(Tee::attach(&mut child, file, &spec.name)?),
        None => None,
    };
    Ok((child, tee))
}

/// Sends `signal` to the child's process group (its pid: it leads the group).
pub(crate) fn signal_group(pid: u32, signal: libc::c_int) {
    // SAFETY: kill(2) with a negative pid signals a process group; no memory involved.
    unsafe {
        libc::kill(-(pid as libc::pid_t), signal);
    }
}

/// How a child ended when the supervisor stopped it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stopped {
    /// It exited within the grace period after SIGTERM.
    Terminated,
    /// It ignored SIGTERM for the grace period and was killed.
    Killed,
}

/// SIGTERM to the group, wait up to `grace`, then SIGKILL. Returns how it ended and
/// its exit status.
pub(crate) async fn terminate(child: &mut Child, grace: Duration) -> (Stopped, Option<ExitStatus>) {
    if let Ok(Some(status)) = child.try_wait() {
        return (Stopped::Terminated, Some(status));
    }
    let Some(pid) = child.id() else {
        return (Stopped::Terminated, child.wait().await.ok());
    };
    signal_group(pid, libc::SIGTERM);
    match tokio::time::timeout(grace, child.wait()).await {
        Ok(status) => (Stopped::Terminated, status.ok()),
        Err(_) => {
            tracing::warn!(pid, ?grace, "child ignored SIGTERM; killing it");
            signal_group(pid, libc::SIGKILL);
            (Stopped::Killed, child.wait().await.ok())
        }
    }
}

/// Outcome of waiting for a freshly started child to become healthy.
#[derive(Debug)]
pub(crate) enum Health {
    Healthy,
    /// It exited before answering.
    Exited(ExitStatus),
    /// It did not answer 200 within the timeout; the last observation says why.
    TimedOut {
        url: String,
        timeout: Duration,
        last: String,
    },
    /// The supervisor is stopping.
    Cancelled,
}

/// Polls `check` every `poll` until healthy, exited, timed out or cancelled.
pub(crate) async fn wait_healthy(
    child: &mut Child,
    check: &HealthCheck,
    poll: Duration,
    cancel: &CancellationToken,
) -> Health {
    let (url, timeout) = match check {
        HealthCheck::None => return Health::Healthy,
        HealthCheck::Http { url, timeout } => (url, *timeout),
    };
    let start = Instant::now();
    loop {
        if let Ok(Some(status)) = child.try_wait() {
            return Health::Exited(status);
        }
        let probe_timeout = poll.max(Duration::from_secs(1));
        let last = match roam_telemetry::http_get(url, None, probe_timeout).await {
            Ok(r) if r.status == 200 => return Health::Healthy,
            Ok(r) => format!("HTTP {}", r.status),
            Err(e) => e.to_string(),
        };
        if start.elapsed() >= timeout {
            return Health::TimedOut { url: url.clone(), timeout, last };
        }
        tokio::select! {
            _ = cancel.cancelled() => return Health::Cancelled,
            status = child.wait() => if let Ok(status) = status { return Health::Exited(status) },
            _ = tokio::time::sleep(poll) => {}
        }
    }
}

/// A readable exit status: `exit code 3`, `killed by signal 9 (SIGKILL)`.
pub fn describe_exit(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    if let Some(code) = status.code() {
        format!("exit code {code}")
    } else if let Some(sig) = status.signal() {
        let name = match sig {
            libc::SIGKILL => " (SIGKILL)",
            libc::SIGTERM => " (SIGTERM)",
            libc::SIGSEGV => " (SIGSEGV)",
            libc::SIGABRT => " (SIGABRT)",
            libc::SIGINT => " (SIGINT)",
            _ => "",
        };
        format!("killed by signal {sig}{name}")
    } else {
        format!("{status}")
    }
}
