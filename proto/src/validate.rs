//! Validation of every message on arrival, before it reaches a network or the replay.
//!
//! Each receiving endpoint (gRPC handler, iceoryx2 server/subscriber, in-process
//! channel) passes what arrives through a [`Gate`] (observations, transitions) or a
//! [`WeightsGate`] (weights): the one home of the arrival checks, which applies the
//! `check_*` functions with the [`Limits`] negotiated for the run, the per-stream
//! sequence check ([`SeqTracker`]) and the counting. A bad message yields a
//! [`Rejection`] whose [`RejectReason`] is a stable label for
//! `roam_rejected_messages_total{reason}`; [`RejectCounters`] counts them with plain
//! atomics so any metrics exporter can read them, and [`Rejection::to_status`] maps
//! it to gRPC `INVALID_ARGUMENT`.

use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::pb;

/// Why a message was rejected; `as_str` is the metric label.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RejectReason {
    /// A dimension or length disagrees with the negotiated obs/act dims.
    Dimension,
    /// A float is NaN or infinite.
    NonFinite,
    /// More rows or floats than the configured limit.
    TooLarge,
    /// The actor id is outside the configured range of actors.
    UnknownActor,
    /// A sequence number did not increase, or a weights version went backwards.
    Version,
    /// An action outside the run's action set: with Double DQN, an action that is
    /// not one of the discretised values (`roam_rl::ddqn::ActionGrid`); the learner
    /// checks it, since only it knows the algorithm.
    OffGrid,
    /// A gRPC call without the run's bearer token (when one is configured).
    Unauthenticated,
    /// A finite value outside what the run's environment can produce
    /// ([`Limits::bounds`]): an observation beyond the sensor's or the reducer's
    /// range, an action outside `[-1, 1]`, a reward the reward constants do not allow.
    OutOfRange,
}

impl RejectReason {
    pub const ALL: [RejectReason; Self::COUNT] = [
        RejectReason::Dimension,
        RejectReason::NonFinite,
        RejectReason::TooLarge,
        RejectReason::UnknownActor,
        RejectReason::Version,
        RejectReason::OffGrid,
        RejectReason::Unauthenticated,
        RejectReason::OutOfRange,
    ];
    /// Number of reasons.
    pub const COUNT: usize = 8;

    /// The stable label of `roam_rejected_messages_total{reason}`.
    pub fn as_str(self) -> &'static str {
        match self {
            RejectReason::Dimension => "dimension",
            RejectReason::NonFinite => "non_finite",
            RejectReason::TooLarge => "too_large",
            RejectReason::UnknownActor => "unknown_actor",
            RejectReason::Version => "version",
            RejectReason::OffGrid => "off_grid",
            RejectReason::Unauthenticated => "unauthenticated",
            RejectReason::OutOfRange => "out_of_range",
        }
    }

    fn index(self) -> usize {
        self as usize
    }

    /// Stable numeric code carried in iceoryx2 response headers (0 means accepted;
    /// new reasons are appended, so a code never changes meaning).
    pub fn code(self) -> u32 {
        self.index() as u32 + 1
    }

    pub fn from_code(code: u32) -> Option<RejectReason> {
        Self::ALL.get((code as usize).checked_sub(1)?).copied()
    }
}

impl std::fmt::Display for RejectReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A rejected message: the reason label and a human-readable detail naming the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("message rejected ({reason}): {detail}")]
pub struct Rejection {
    pub reason: RejectReason,
    pub detail: String,
}

impl Rejection {
    pub fn new(reason: RejectReason, detail: impl Into<String>) -> Self {
        Rejection { reason, detail: detail.into() }
    }

    /// gRPC status of a rejection: always `INVALID_ARGUMENT`, the reason label first.
    pub fn to_status(&self) -> tonic::Status {
        tonic::Status::invalid_argument(format!("{}: {}", self.reason.as_str(), self.detail))
    }
}

/// The values a legitimate message can carry, per element: what the run's
/// environment (and, for reduced states, its reducer) can produce, computed from its
/// configuration by `roam_sim` (`NavConfig::bounds` and friends). Actions are the
/// normalised ones that travel (`[-1, 1]` per dimension, the actor's tanh range).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValueBounds {
    pub obs_low: Vec<f32>,
    pub obs_high: Vec<f32>,
    pub act_low: Vec<f32>,
    pub act_high: Vec<f32>,
    /// One step's reward lies in `[reward_low, reward_high]`.
    pub reward_low: f32,
    pub reward_high: f32,
}

/// Limits every message is checked against; negotiated once per run.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    /// Observation floats per row.
    pub obs_dim: usize,
    /// Action floats per row.
    pub act_dim: usize,
    /// Most rows in one ObsBatch (an actor's K envs).
    pub max_obs_rows: usize,
    /// Most transitions in one TransitionBatch.
    pub max_transitions: usize,
    /// Most episode reports in one TransitionBatch.
    pub max_episodes: usize,
    /// Actor ids must be below this.
    pub max_actors: u32,
    /// Floats in one complete set of weights (the actor network's `params_len`); 0 = any up to `max_weight_floats`.
    pub weight_floats: usize,
    /// Hard cap on floats in one Weights message.
    pub max_weight_floats: usize,
    /// Most env steps one transition spans (`replay.n_step`; 1: one-step returns).
    #[serde(default = "one_step")]
    pub max_steps: u32,
    /// The range of every observation, action and reward (`None`: finiteness only,
    /// for tests and benchmarks that send arbitrary values; every role sets it).
    #[serde(default)]
    pub bounds: Option<ValueBounds>,
}

impl Limits {
    /// Limits for the given dims with generous size caps (256 rows, 4096 transitions, 64 actors, 16 M weights).
    pub fn new(obs_dim: usize, act_dim: usize) -> Self {
        Limits {
            obs_dim,
            act_dim,
            max_obs_rows: 256,
            max_transitions: 4096,
            max_episodes: crate::shm::MAX_EPISODES_PER_BATCH,
            max_actors: 64,
            weight_floats: 0,
            max_weight_floats: 16 << 20,
            max_steps: 1,
            bounds: None,
        }
    }
}

fn one_step() -> u32 {
    1
}

/// Checks the step counts of n-step transitions: none (one step each), or one per
/// transition in `1..=max_steps`.
fn check_steps(steps: &[u32], n: usize, max_steps: u32) -> Result<(), Rejection> {
    if steps.is_empty() {
        return Ok(());
    }
    check_len("steps", steps.len(), n)?;
    match steps.iter().position(|&m| m == 0 || m > max_steps) {
        None => Ok(()),
        Some(at) => Err(Rejection::new(
            RejectReason::OutOfRange,
            format!("steps[{at}] = {} is outside 1..={max_steps} (replay.n_step)", steps[at]),
        )),
    }
}

fn check_actor(actor_id: u32, limits: &Limits) -> Result<(), Rejection> {
    if actor_id >= limits.max_actors {
        return Err(Rejection::new(
            RejectReason::UnknownActor,
            format!("actor_id {actor_id} is not in 0..{}", limits.max_actors),
        ));
    }
    Ok(())
}

fn check_finite(field: &str, xs: &[f32]) -> Result<(), Rejection> {
    // One pass with a branch-free fold; the position is looked up only on failure.
    if xs.iter().fold(true, |ok, x| ok & x.is_finite()) {
        return Ok(());
    }
    let at = xs.iter().position(|x| !x.is_finite()).unwrap_or(0);
    Err(Rejection::new(RejectReason::NonFinite, format!("{field}[{at}] = {} is not finite", xs[at])))
}

/// Checks `xs`, rows of `low.len()` floats, against `[low, high]` element by
/// element (one branch-free pass; the position is looked up only on failure).
fn check_rows(field: &str, xs: &[f32], low: &[f32], high: &[f32]) -> Result<(), Rejection> {
    let d = low.len();
    if d == 0 || !xs.len().is_multiple_of(d) || high.len() != d {
        return Err(Rejection::new(
            RejectReason::Dimension,
            format!("{field}: {} floats do not fit the bounds' {d} per row", xs.len()),
        ));
    }
    let inside = |i: usize, x: f32| (x >= low[i % d]) & (x <= high[i % d]);
    if xs.iter().enumerate().fold(true, |ok, (i, &x)| ok & inside(i, x)) {
        return Ok(());
    }
    let at = xs.iter().enumerate().position(|(i, &x)| !inside(i, x)).unwrap_or(0);
    Err(Rejection::new(
        RejectReason::OutOfRange,
        format!("{field}[{at}] = {} is outside [{}, {}]", xs[at], low[at % d], high[at % d]),
    ))
}

impl ValueBounds {
    fn check_obs(&self, field: &str, obs: &[f32]) -> Result<(), Rejection> {
        check_rows(field, obs, &self.obs_low, &self.obs_high)
    }

    fn check_actions(&self, actions: &[f32]) -> Result<(), Rejection> {
        check_rows("actions", actions, &self.act_low, &self.act_high)
    }

    fn check_rewards(&self, rewards: &[f32]) -> Result<(), Rejection> {
        check_rows("rewards", rewards, &[self.reward_low], &[self.reward_high])
    }
}

fn check_len(field: &str, got: usize, want: usize) -> Result<(), Rejection> {
    if got != want {
        return Err(Rejection::new(
            RejectReason::Dimension,
            format!("{field} has {got} floats, expected {want}"),
        ));
    }
    Ok(())
}

/// Checks one batch of observations: `dim == obs_dim`, `1 <= batch <= max_obs_rows`,
/// `obs.len() == batch * dim`, all finite and within the bounds, known actor. The seq check is the caller's
/// ([`SeqTracker`]) since it needs per-actor state.
pub fn check_obs(
    actor_id: u32,
    dim: usize,
    batch: usize,
    obs: &[f32],
    limits: &Limits,
) -> Result<(), Rejection> {
    check_actor(actor_id, limits)?;
    if dim != limits.obs_dim {
        return Err(Rejection::new(
            RejectReason::Dimension,
            format!("obs dim {dim} does not match the negotiated obs_dim {}", limits.obs_dim),
        ));
    }
    if batch == 0 || batch > limits.max_obs_rows {
        return Err(Rejection::new(
            RejectReason::TooLarge,
            format!("batch {batch} is not in 1..={}", limits.max_obs_rows),
        ));
    }
    check_len("obs", obs.len(), batch * dim)?;
    check_finite("obs", obs)?;
    match &limits.bounds {
        Some(b) => b.check_obs("obs", obs),
        None => Ok(()),
    }
}

/// [`check_obs`] for the gRPC / in-process message.
pub fn check_obs_batch(m: &pb::ObsBatch, limits: &Limits) -> Result<(), Rejection> {
    check_obs(m.actor_id, m.dim as usize, m.batch as usize, &m.obs, limits)
}

/// Checks a batch of actions against `act_dim` and the bounds (used by clients on the answer).
pub fn check_action_batch(m: &pb::ActionBatch, limits: &Limits) -> Result<(), Rejection> {
    if m.dim as usize != limits.act_dim {
        return Err(Rejection::new(
            RejectReason::Dimension,
            format!("action dim {} does not match the negotiated act_dim {}", m.dim, limits.act_dim),
        ));
    }
    check_len("actions", m.actions.len(), m.batch as usize * limits.act_dim)?;
    check_finite("actions", &m.actions)?;
    match &limits.bounds {
        Some(b) => b.check_actions(&m.actions),
        None => Ok(()),
    }
}

/// Largest magnitude of a served action: actions cross every transport normalised
/// to `[-1, 1]` (the actor scales them to the robot's limits); the slack covers
/// float rounding in a policy's `tanh` and in the Double DQN grid.
pub const SERVED_ACTION_LIMIT: f32 = 1.0 + 1e-5;

/// Checks the actions an inference server served an actor, whatever the transport:
/// all finite and within `[-SERVED_ACTION_LIMIT, SERVED_ACTION_LIMIT]`, so a bad
/// policy never steps an env or reaches the learner as a transition.
pub fn check_served_actions(actions: &[f32]) -> Result<(), Rejection> {
    check_finite("actions", actions)?;
    check_rows("actions", actions, &[-SERVED_ACTION_LIMIT], &[SERVED_ACTION_LIMIT])
}

/// Checks a transition batch: dims, every column's length, all floats finite and
/// within the bounds, count and episode limits, known actor.
pub fn check_transition_batch(m: &pb::TransitionBatch, limits: &Limits) -> Result<(), Rejection> {
    check_actor(m.actor_id, limits)?;
    if m.obs_dim as usize != limits.obs_dim || m.act_dim as usize != limits.act_dim {
        return Err(Rejection::new(
            RejectReason::Dimension,
            format!(
                "transition dims obs {} / act {} do not match the negotiated {} / {}",
                m.obs_dim, m.act_dim, limits.obs_dim, limits.act_dim
            ),
        ));
    }
    let n = m.count as usize;
    if n > limits.max_transitions {
        return Err(Rejection::new(
            RejectReason::TooLarge,
            format!("count {n} exceeds max_transitions {}", limits.max_transitions),
        ));
    }
    if m.episodes.len() > limits.max_episodes {
        return Err(Rejection::new(
            RejectReason::TooLarge,
            format!("{} episode reports exceed max_episodes {}", m.episodes.len(), limits.max_episodes),
        ));
    }
    check_len("obs", m.obs.len(), n * limits.obs_dim)?;
    check_len("actions", m.actions.len(), n * limits.act_dim)?;
    check_len("rewards", m.rewards.len(), n)?;
    check_len("next_obs", m.next_obs.len(), n * limits.obs_dim)?;
    check_len("terminated", m.terminated.len(), n)?;
    check_len("truncated", m.truncated.len(), n)?;
    check_steps(&m.steps, n, limits.max_steps)?;
    check_finite("obs", &m.obs)?;
    check_finite("actions", &m.actions)?;
    check_finite("rewards", &m.rewards)?;
    check_finite("next_obs", &m.next_obs)?;
    if let Some(b) = &limits.bounds {
        b.check_obs("obs", &m.obs)?;
        b.check_actions(&m.actions)?;
        b.check_rewards(&m.rewards)?;
        b.check_obs("next_obs", &m.next_obs)?;
    }
    for (i, e) in m.episodes.iter().enumerate() {
        check_actor(e.actor_id, limits)?;
        if !e.episode_return.is_finite() {
            return Err(Rejection::new(
                RejectReason::NonFinite,
                format!("episodes[{i}].episode_return = {} is not finite", e.episode_return),
            ));
        }
    }
    Ok(())
}

/// Checks a flat weight vector of a given version against the last accepted version.
pub fn check_weights(
    version: u64,
    have_version: Option<u64>,
    flat: &[f32],
    limits: &Limits,
) -> Result<(), Rejection> {
    if let Some(have) = have_version
        && version <= have
    {
        return Err(Rejection::new(
            RejectReason::Version,
            format!("weights version {version} is not newer than the loaded version {have}"),
        ));
    }
    if flat.len() > limits.max_weight_floats {
        return Err(Rejection::new(
            RejectReason::TooLarge,
            format!("{} weight floats exceed max_weight_floats {}", flat.len(), limits.max_weight_floats),
        ));
    }
    if limits.weight_floats != 0 {
        check_len("weights", flat.len(), limits.weight_floats)?;
    }
    check_finite("weights", flat)
}

/// Total floats in a Weights message, checked against the cap before concatenating.
pub fn weights_len(m: &pb::Weights, limits: &Limits) -> Result<usize, Rejection> {
    let mut n = 0usize;
    for t in &m.tensors {
        // Checked: a shape whose product overflows (a peer's lie) matches no data,
        // where a wrapping product could have matched an empty tensor.
        let prod = t.shape.iter().try_fold(1usize, |p, &d| p.checked_mul(d as usize));
        if !t.shape.is_empty() && prod != Some(t.data.len()) {
            return Err(Rejection::new(
                RejectReason::Dimension,
                format!("tensor {} has shape {:?} but {} floats", t.name, t.shape, t.data.len()),
            ));
        }
        n = n.saturating_add(t.data.len());
    }
    if n > limits.max_weight_floats {
        return Err(Rejection::new(
            RejectReason::TooLarge,
            format!("{n} weight floats exceed max_weight_floats {}", limits.max_weight_floats),
        ));
    }
    Ok(n)
}

/// Last sequence number per sender stream: a seq must strictly increase within one
/// stream (one gRPC stream, one iceoryx2 client port, one in-process client). A
/// restarted actor opens a new stream and starts again at any seq.
#[derive(Debug, Default)]
pub struct SeqTracker {
    last: HashMap<u128, u64>,
}

impl SeqTracker {
    pub fn check(&mut self, stream: u128, actor_id: u32, seq: u64) -> Result<(), Rejection> {
        match self.last.get_mut(&stream) {
            Some(last) if seq <= *last => Err(Rejection::new(
                RejectReason::Version,
                format!("actor {actor_id}: seq {seq} does not follow the last seq {last}"),
            )),
            Some(last) => {
                *last = seq;
                Ok(())
            }
            None => {
                self.last.insert(stream, seq);
                Ok(())
            }
        }
    }

    /// Forgets a stream that ended.
    pub fn forget(&mut self, stream: u128) {
        self.last.remove(&stream);
    }
}

/// Rejected-message counters by reason, readable by any metrics exporter, and the
/// duplicate transition batches dropped on arrival (a valid batch sent again on a
/// reopened `PushAcked` stream: no rejection, exported as
/// `roam_learner_duplicate_batches_total`).
#[derive(Debug, Default)]
pub struct RejectCounters {
    counts: [AtomicU64; RejectReason::COUNT],
    duplicates: AtomicU64,
}

impl RejectCounters {
    /// Counts one duplicate batch dropped before the replay.
    pub fn count_duplicate(&self) {
        self.duplicates.fetch_add(1, Ordering::Relaxed);
    }

    pub fn duplicates(&self) -> u64 {
        self.duplicates.load(Ordering::Relaxed)
    }

    pub fn count(&self, reason: RejectReason) {
        self.counts[reason.index()].fetch_add(1, Ordering::Relaxed);
    }

    pub fn get(&self, reason: RejectReason) -> u64 {
        self.counts[reason.index()].load(Ordering::Relaxed)
    }

    pub fn total(&self) -> u64 {
        RejectReason::ALL.iter().map(|&r| self.get(r)).sum()
    }

    /// `(label, count)` for every reason, for `roam_rejected_messages_total{reason}`.
    pub fn snapshot(&self) -> [(&'static str, u64); RejectReason::COUNT] {
        RejectReason::ALL.map(|r| (r.as_str(), self.get(r)))
    }

    /// Counts a rejection and passes it on (for `.map_err(|r| counters.reject(r))`).
    pub fn reject(&self, r: Rejection) -> Rejection {
        self.count(r.reason);
        tracing::debug!(reason = r.reason.as_str(), detail = %r.detail, "message rejected");
        r
    }
}

/// The arrival checks of one receiving endpoint for observations and transitions:
/// each message against the run's [`Limits`], its seq against the last one of its
/// sender stream, every rejection counted. Every transport's receiving side holds one
/// (a gRPC handler one per stream, with stream key 0).
#[derive(Debug)]
pub struct Gate {
    limits: Limits,
    counters: Arc<RejectCounters>,
    seqs: SeqTracker,
}

impl Gate {
    pub fn new(limits: Limits, counters: Arc<RejectCounters>) -> Self {
        Gate { limits, counters, seqs: SeqTracker::default() }
    }

    /// An observation request of `batch` rows of `dim` floats from sender `stream`
    /// ([`check_obs`], then its seq).
    pub fn obs(
        &mut self,
        stream: u128,
        actor_id: u32,
        seq: u64,
        (dim, batch): (usize, usize),
        obs: &[f32],
    ) -> Result<(), Rejection> {
        check_obs(actor_id, dim, batch, obs, &self.limits)
            .and_then(|_| self.seqs.check(stream, actor_id, seq))
            .map_err(|r| self.counters.reject(r))
    }

    /// [`Gate::obs`] for the gRPC message.
    pub fn obs_batch(&mut self, stream: u128, m: &pb::ObsBatch) -> Result<(), Rejection> {
        self.obs(stream, m.actor_id, m.seq, (m.dim as usize, m.batch as usize), &m.obs)
    }

    /// A transition batch ([`check_transition_batch`]), and its seq when the
    /// transport knows the sender `stream` (in-process channels are shared by every
    /// sink, so they pass `None`).
    pub fn transitions(&mut self, stream: Option<u128>, m: &pb::TransitionBatch) -> Result<(), Rejection> {
        check_transition_batch(m, &self.limits)
            .and_then(|_| match stream {
                Some(s) => self.seqs.check(s, m.actor_id, m.seq),
                None => Ok(()),
            })
            .map_err(|r| self.counters.reject(r))
    }

    /// Counts a rejection the transport found itself (a payload that disagrees with its header).
    pub fn reject(&self, r: Rejection) -> Rejection {
        self.counters.reject(r)
    }
}

/// The arrival checks of a weights subscriber: each complete set against the
/// [`Limits`] and against the last version it accepted, every rejection counted.
#[derive(Debug)]
pub struct WeightsGate {
    limits: Limits,
    counters: Arc<RejectCounters>,
    have: Option<u64>,
}

impl WeightsGate {
    pub fn new(limits: Limits, counters: Arc<RejectCounters>) -> Self {
        WeightsGate { limits, counters, have: None }
    }

    /// Checks a flat vector of `version` ([`check_weights`]); accepted, it becomes the
    /// version later ones must exceed.
    pub fn admit(&mut self, version: u64, flat: &[f32]) -> Result<(), Rejection> {
        check_weights(version, self.have, flat, &self.limits).map_err(|r| self.counters.reject(r))?;
        self.have = Some(version);
        Ok(())
    }

    /// A gRPC `Weights` message: sized against the cap before its tensors are
    /// concatenated ([`weights_len`]), then [`WeightsGate::admit`]ted.
    pub fn admit_message(&mut self, m: &pb::Weights) -> Result<Vec<f32>, Rejection> {
        let n = weights_len(m, &self.limits).map_err(|r| self.counters.reject(r))?;
        let mut flat = Vec::with_capacity(n);
        for t in &m.tensors {
            flat.extend_from_slice(&t.data);
        }
        self.admit(m.version, &flat)?;
        Ok(flat)
    }

    /// Counts a rejection the transport found itself (a payload that disagrees with its header).
    pub fn reject(&self, r: Rejection) -> Rejection {
        self.counters.reject(r)
    }
}
