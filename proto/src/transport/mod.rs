//! The transport abstraction: the three flows of roam behind six small traits, each
//! implemented over gRPC (tonic, any hosts), iceoryx2 shared memory (one host) and
//! in-process channels (one process), chosen by [`TransportKind`].
//!
//! | flow | client side (caller) | server side (callee) |
//! |---|---|---|
//! | observations → actions | [`ActionClient`] (actor) | [`ObsEndpoint`] (inference) |
//! | transitions + episodes | [`TransitionSink`] (actor) | [`TransitionSource`] (learner) |
//! | weights | [`WeightsSource`] (inference) | [`WeightsPublisher`] (learner) |
//!
//! Blocking boundaries: every trait here is synchronous. Actors step their envs on
//! one thread and call [`ActionClient::act`]; the inference batcher is one thread
//! polling an [`ObsEndpoint`]. The shared-memory path never touches tokio: it spins
//! on iceoryx2 ports with `yield_now` (then backs off to short sleeps, see [`Spin`]). The gRPC path
//! runs tonic on a tokio runtime owned by the endpoint and hands messages to the
//! synchronous side through channels. Every endpoint validates what it receives
//! through one [`crate::validate::Gate`] (or [`crate::validate::WeightsGate`]), which
//! counts rejections in the [`crate::validate::RejectCounters`] it was given.
//!
//! Errors: every failure of every transport is a [`TransportError`] variant with one
//! meaning (see its table); roles decide on the variant alone.
//!
//! Shutdown: servers take a [`CancellationToken`]; dropping an endpoint closes its
//! ports (for iceoryx2 that removes the shared-memory segments it created). The
//! learner ends its actors' streams with how its run ended ([`RunEnd`]): only a run
//! that ended on purpose reads as `Finished` on the other side; a learner that failed,
//! or whose source was dropped without [`TransitionSource::end_run`], reads as
//! `Unavailable`, so its actors fail loudly and are restarted with it.

pub mod acks;
pub mod auth;
pub mod config;
pub mod connect;
pub mod grpc;
pub mod inproc;
pub mod shm;
pub mod tls;
pub mod tls_generate;

use std::time::{Duration, Instant};

pub use config::{Link, TransportConfig};
pub use connect::{InprocHub, actor_ends, learner_ends};
pub use tls::{Access, TlsConfig};
pub use tokio_util::sync::CancellationToken;

use crate::pb;
use crate::validate::Rejection;

/// Which transport carries a link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TransportKind {
    Grpc,
    Shm,
    Inproc,
}

impl std::str::FromStr for TransportKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "grpc" => Ok(TransportKind::Grpc),
            "shm" => Ok(TransportKind::Shm),
            "inproc" => Ok(TransportKind::Inproc),
            _ => Err(format!("transport {s:?} is not one of grpc, shm, inproc")),
        }
    }
}

impl std::fmt::Display for TransportKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            TransportKind::Grpc => "grpc",
            TransportKind::Shm => "shm",
            TransportKind::Inproc => "inproc",
        })
    }
}

/// Errors of every transport, one meaning per variant. Each transport maps its own
/// failures (gRPC statuses and tonic errors in [`grpc`], iceoryx2 failures in
/// [`shm`], closed channels in [`inproc`]) to these in one place, so roles decide on
/// the variant and never look at status codes or message text:
///
/// | variant | meaning | what a role does |
/// |---|---|---|
/// | `Finished` | the peer ended the run on purpose | stop, exit 0 |
/// | `Unavailable` | the peer failed, vanished, went silent or cannot be reached | retry with back-off, then exit non-zero |
/// | `Unauthenticated` | the peer refused this side's credentials | fatal, with the reason |
/// | `Rejected` | a message was refused by its receiver (either side) | fatal, with the reason |
/// | `Timeout` | no answer within this side's deadline (a busy peer: back-pressure) | the caller's choice |
/// | `Protocol` | the peer answered with something roam never sends | fatal |
/// | `Bind`, `Config`, `Local` | this side cannot work: address in use, bad `[transport]`, its own machinery failed | fatal |
///
/// Every variant names its peer (role, address or shared-memory service, link) and
/// keeps the underlying message.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// The peer ended the run on purpose: the learner stopped (its budget reached, or
    /// told to) and closed the link with its summary, or, in-process, dropped its end.
    #[error("{peer} ended the run: {detail}")]
    Finished { peer: String, detail: String },
    /// The peer failed or cannot be reached: connection refused or reset, a stream
    /// broken, a peer silent past the HTTP/2 keepalive, a shared-memory server gone.
    #[error("{peer} is unavailable: {detail}")]
    Unavailable { peer: String, detail: String },
    /// Credentials were refused: the peer refused this side's (a missing or wrong
    /// bearer token, a client certificate), or this side the peer's TLS certificate
    /// (wrong name, expired, unknown CA). `detail` says which and what to change.
    #[error("{peer}: credentials refused: {detail}")]
    Unauthenticated { peer: String, detail: String },
    /// A message was rejected by its receiver: the peer rejected ours, or we theirs.
    #[error(transparent)]
    Rejected(#[from] Rejection),
    /// No answer within this side's deadline.
    #[error("{peer} did not answer within {after:?}")]
    Timeout { peer: String, after: Duration },
    /// The peer broke the protocol (an answer of the wrong size, a call roam does not
    /// make, a status roam never sends): a different program or version at that address.
    #[error("{peer} broke the protocol: {detail}")]
    Protocol { peer: String, detail: String },
    /// Binding a listening address failed (e.g. the port is in use).
    #[error("cannot listen on {addr}: {source}")]
    Bind { addr: String, source: std::io::Error },
    /// The `[transport]` configuration cannot work (the message names the key).
    #[error("transport configuration: {0}")]
    Config(String),
    /// This side's own transport machinery failed (its runtime, its shared-memory
    /// ports), or was used wrongly: not the peer's doing.
    #[error("local transport failure: {0}")]
    Local(String),
}

impl TransportError {
    pub(crate) fn finished(peer: impl Into<String>, detail: impl Into<String>) -> Self {
        TransportError::Finished { peer: peer.into(), detail: detail.into() }
    }

    pub(crate) fn unavailable(peer: impl Into<String>, detail: impl Into<String>) -> Self {
        TransportError::Unavailable { peer: peer.into(), detail: detail.into() }
    }

    pub(crate) fn protocol(peer: impl Into<String>, detail: impl Into<String>) -> Self {
        TransportError::Protocol { peer: peer.into(), detail: detail.into() }
    }

    pub(crate) fn timeout(peer: impl Into<String>, after: Duration) -> Self {
        TransportError::Timeout { peer: peer.into(), after }
    }
}

/// The answer a peer sent must fill the caller's action buffer exactly.
pub(crate) fn check_answer_len(peer: &str, got: usize, want: usize) -> Result<(), TransportError> {
    if got != want {
        return Err(TransportError::protocol(
            peer,
            format!("{got} action floats returned, the caller expects {want}"),
        ));
    }
    Ok(())
}

/// Adds one accepted batch to a Push summary (the learner's count and each sink's own).
pub(crate) fn tally(summary: &mut pb::PushSummary, batch: &pb::TransitionBatch) {
    summary.batches += 1;
    summary.transitions += batch.count as u64;
    summary.episodes += batch.episodes.len() as u64;
}

/// The answer to one observation batch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ActReply {
    pub seq: u64,
    pub policy_version: u64,
}

/// Actor side of the inference flow: one blocking round trip per call.
pub trait ActionClient: Send {
    /// Sends `batch` rows of observations (`obs.len() == batch * obs_dim`), blocks until
    /// their actions arrive, writes them to `actions` (`batch * act_dim`).
    fn act(&mut self, obs: &[f32], batch: usize, actions: &mut [f32]) -> Result<ActReply, TransportError>;

    /// The same client keeping several requests in flight on its one stream, where the
    /// transport can (gRPC); `None` where every call is one round trip (shm, inproc).
    fn pipelined(&mut self) -> Option<&mut dyn PipelinedActions> {
        None
    }
}

/// The most requests one actor keeps in flight on its Act stream (`actor.inflight_groups`);
/// the gRPC server keeps room for this many answers per stream.
pub const MAX_IN_FLIGHT: usize = 8;

/// Pipelined inference requests of one actor: [`PipelinedActions::submit`] sends
/// without waiting, [`PipelinedActions::receive`] blocks for the oldest request's
/// answer. Over a link with delay an actor thus steps some envs while the actions of
/// others are on their way, instead of one round trip per step of all its envs.
pub trait PipelinedActions {
    /// Sends `batch` rows of observations; returns the request's seq.
    fn submit(&mut self, obs: &[f32], batch: usize) -> Result<u64, TransportError>;
    /// Waits for the answer to the submitted request `seq` (answers arriving for other
    /// outstanding requests meanwhile are kept for them), writes its actions
    /// (`batch * act_dim`).
    fn receive(&mut self, seq: u64, actions: &mut [f32]) -> Result<ActReply, TransportError>;
    /// Requests submitted and not yet received.
    fn in_flight(&self) -> usize;
}

/// A request taken off an [`ObsEndpoint`], to be answered with [`ObsEndpoint::respond`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ticket {
    /// Endpoint-internal handle of the pending answer.
    pub slot: usize,
    pub actor_id: u32,
    pub seq: u64,
    /// Rows of observations this request added.
    pub batch: usize,
}

/// Inference side of the inference flow: requests from all actors, answered in any order.
pub trait ObsEndpoint: Send {
    /// Takes the next valid waiting request without blocking, appends its observation
    /// rows to `obs`, and returns its ticket. Invalid requests are answered with their
    /// rejection and counted here; they never reach the caller.
    fn try_next(&mut self, obs: &mut Vec<f32>) -> Result<Option<Ticket>, TransportError>;
    /// Blocks until a request may be waiting, or `timeout` passes.
    fn wait(&mut self, timeout: Duration) -> Result<(), TransportError>;
    /// Answers a request with its actions (`ticket.batch * act_dim` floats).
    fn respond(&mut self, ticket: Ticket, actions: &[f32], policy_version: u64)
    -> Result<(), TransportError>;
}

/// The requests an [`ObsEndpoint`] has handed out and not yet answered, by
/// [`Ticket::slot`]: a slab whose freed slots are reused, so the steady state allocates
/// nothing. Every transport's endpoint keeps one.
#[derive(Debug)]
pub struct PendingSlots<T> {
    slots: Vec<Option<T>>,
    free: Vec<usize>,
}

impl<T> Default for PendingSlots<T> {
    fn default() -> Self {
        PendingSlots { slots: Vec::new(), free: Vec::new() }
    }
}

impl<T> PendingSlots<T> {
    /// Stores `item` and returns its slot.
    pub fn insert(&mut self, item: T) -> usize {
        match self.free.pop() {
            Some(s) => {
                self.slots[s] = Some(item);
                s
            }
            None => {
                self.slots.push(Some(item));
                self.slots.len() - 1
            }
        }
    }

    /// Takes the item of `slot` out, freeing the slot; an error if it holds none.
    pub fn take(&mut self, slot: usize) -> Result<T, TransportError> {
        let item = self
            .slots
            .get_mut(slot)
            .and_then(Option::take)
            .ok_or_else(|| TransportError::Local(format!("ticket slot {slot} has no pending request")))?;
        self.free.push(slot);
        Ok(item)
    }
}

/// Actor side of the transitions flow; `push` blocks while the learner is behind (back-pressure).
pub trait TransitionSink: Send {
    fn push(&mut self, batch: &pb::TransitionBatch) -> Result<(), TransportError>;
    /// Ends the stream and returns what the learner (or the local side) counted.
    fn finish(&mut self) -> Result<pb::PushSummary, TransportError>;
    /// Transitions pushed and not yet acknowledged by the learner: what ending the
    /// process now loses. Only gRPC acknowledges (`Learner.PushAcked`); shm and
    /// in-process hand a batch over in `push` itself and hold none.
    fn unacknowledged(&self) -> u64 {
        0
    }
}

/// How the learner's run ended, as it tells its actors ([`TransitionSource::end_run`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RunEnd {
    /// The budget reached: the run is over. Actors see [`TransportError::Finished`]
    /// (and exit 0), and so does the inference server on the weights link.
    Finished,
    /// Told to stop (a signal) before the budget: the run is not over, a restarted
    /// learner resumes it (a Kubernetes pod evicted, its Job's next pod). Actors see
    /// [`TransportError::Unavailable`], as for a failure, so that under a supervisor
    /// they fail and reconnect (`--learner-may-restart`) rather than finish.
    Stopped,
    /// The learner failed (the reason): actors see [`TransportError::Unavailable`], so
    /// they exit non-zero and a supervisor restarts them with the learner.
    Failed(String),
}

/// Learner side of the transitions flow: validated batches from all actors.
pub trait TransitionSource: Send {
    /// The next validated batch, waiting at most `timeout`.
    fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<pb::TransitionBatch>, TransportError>;
    /// Ends every actor's stream with `end`, once the learner knows how its run ended
    /// (after its final checkpoint). A source dropped without it ended in failure:
    /// the streams end as [`RunEnd::Failed`] then, never as the run's end. shm has no
    /// stream to end (its publishers wait for the next subscriber): nothing to do.
    fn end_run(&mut self, end: &RunEnd) {
        let _ = end;
    }
}

/// A complete, validated parameter vector of one version.
#[derive(Debug, Clone, PartialEq)]
pub struct WeightsUpdate {
    pub version: u64,
    pub flat: Vec<f32>,
}

/// Inference side of the weights flow.
pub trait WeightsSource: Send {
    /// The newest weights newer than the last one returned, waiting at most `timeout`.
    fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<WeightsUpdate>, TransportError>;
}

/// Learner side of the weights flow.
pub trait WeightsPublisher: Send {
    /// Publishes the flat actor parameters of `version` (strictly increasing).
    fn publish(&mut self, version: u64, flat: &[f32]) -> Result<(), TransportError>;
    /// Call now and then between publishes: lets a publisher hand the latest version to
    /// subscribers that joined since (iceoryx2 delivers history from the publisher side).
    fn tick(&mut self) -> Result<(), TransportError> {
        Ok(())
    }
}

/// Weights as the gRPC message: one tensor `actor` holding the flat vector.
pub fn weights_message(version: u64, flat: &[f32]) -> pb::Weights {
    pb::Weights {
        version,
        tensors: vec![pb::Tensor {
            name: "actor".into(),
            shape: vec![flat.len() as u32],
            data: flat.to_vec(),
        }],
    }
}

/// Poll-then-sleep waiting for the shared-memory path: poll with `yield_now` for `spin`,
/// then sleep `sleep` per check. Polling keeps the round trip at a few microseconds
/// while traffic flows; the back-off keeps an idle role from burning a core.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spin {
    #[serde(with = "micros")]
    pub spin: Duration,
    #[serde(with = "micros")]
    pub sleep: Duration,
}

impl Default for Spin {
    fn default() -> Self {
        Spin { spin: Duration::from_micros(200), sleep: Duration::from_micros(50) }
    }
}

impl Spin {
    /// Polls `ready` until it returns true or `timeout` passes; returns whether it became ready.
    /// Until `spin` has passed it polls with `yield_now` in between: on a free core the
    /// yield returns at once (a peer on another core answers in ~2–3 µs), and on a busy
    /// core it hands the CPU over, possibly to the very peer we wait for. Measured on
    /// the shared 2-core machine, yielding from the first poll beat 1–5 µs of pure
    /// `spin_loop` spinning (p50 at batch 16: ~3–6 µs against ~8–16 µs). After `spin`
    /// it sleeps `sleep` per check, so an idle role does not burn a core.
    pub fn wait_until(&self, timeout: Duration, mut ready: impl FnMut() -> bool) -> bool {
        let start = Instant::now();
        loop {
            if ready() {
                return true;
            }
            let el = start.elapsed();
            if el >= timeout {
                return false;
            }
            if el < self.spin {
                std::thread::yield_now();
            } else {
                std::thread::sleep(self.sleep.min(timeout - el));
            }
        }
    }
}

/// How long an inference endpoint polls for the next request before it parks.
const OBS_SPIN: Duration = Duration::from_micros(200);

/// `rx.recv_timeout(timeout)`, polling (yielding) for up to [`OBS_SPIN`] first. Under
/// load the next request comes within microseconds, and parking the thread would cost
/// a wake-up (~40 µs on an idle VM) per round trip; when idle the thread still parks.
/// The gRPC and in-process inference endpoints wait through this (shm through [`Spin`]).
pub(crate) fn recv_polling<T>(
    rx: &std::sync::mpsc::Receiver<T>,
    timeout: Duration,
) -> Result<T, std::sync::mpsc::RecvTimeoutError> {
    use std::sync::mpsc::{RecvTimeoutError, TryRecvError};
    let start = Instant::now();
    while start.elapsed() < OBS_SPIN.min(timeout) {
        match rx.try_recv() {
            Ok(r) => return Ok(r),
            Err(TryRecvError::Empty) => std::thread::yield_now(),
            Err(TryRecvError::Disconnected) => return Err(RecvTimeoutError::Disconnected),
        }
    }
    rx.recv_timeout(timeout.saturating_sub(start.elapsed()))
}

mod micros {
    use serde::{Deserialize, Deserializer, Serializer};
    use std::time::Duration;
    pub fn serialize<S: Serializer>(d: &Duration, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u64(d.as_micros() as u64)
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Duration, D::Error> {
        Ok(Duration::from_micros(u64::deserialize(d)?))
    }
}
