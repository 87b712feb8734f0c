//! The learner role (the paper's learner, DESIGN.md "learner"): ingests validated
//! transition batches from every actor into the replay, runs TD3, DDPG or Double DQN
//! continuously under the samples-per-insert rate limiter, publishes the served
//! network (`Agent::policy()`: the actor for TD3/DDPG, the Q-network for Double DQN)
//! with a strictly increasing version every `publish_every` updates, writes
//! checkpoints atomically every `checkpoint_every` updates and on shutdown, and stops
//! by itself once `steps` transitions were ingested.
//!
//! Threads: one ingest thread pulls from the
//! [`TransitionSource`] (which validated every message: a rejected batch never
//! gets here) into a bounded channel; the calling thread owns the replay and the
//! agent and alternates "insert while the limiter allows" with "update while the
//! limiter allows". When updates lag, inserts stop, the channel fills, the
//! transport queue fills and the actors' `push` blocks: back-pressure end to end.
//!
//! Discrete actions (Double DQN): transitions carry the normalised continuous action
//! the env got, as for the other algorithms, and the replay stores it as the
//! single-process trainer does (the update maps it to its index with
//! `ActionGrid::index_of`). Only the learner knows the algorithm, so the ingest
//! thread checks every action against the agent's grid (`ActionGrid::exact_index`):
//! a batch with an action that is not one of the discretised values is rejected as a
//! whole, counted as `roam_rejected_messages_total{reason="off_grid"}`, and never
//! reaches the replay.
//!
//! Observations arrive already reduced (the actor min-pools the laser before
//! sending, so every flow carries the reduced state); the learner never reduces.
//!
//! Run directory: `episodes.csv`, `learner.csv`, `checkpoints/<version>.safetensors`
//! and `checkpoints/latest` (the layout of `orchestrator::run_dir`).

pub mod config;
pub use config::LearnerConfig;

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::time::{Duration, Instant};

use roam_proto::pb;
use roam_proto::transport::{CancellationToken, TransitionSource, WeightsPublisher};
use roam_proto::validate::{RejectCounters, RejectReason, Rejection};
use roam_rl::agent::Agent;
use roam_rl::checkpoint::{self, Checkpoint};
use roam_rl::ddqn::ActionGrid;
use roam_rl::rate_limiter::{RateLimiter, RateLimiterConfig};
use roam_rl::replay::{Batch, Replay, Transition};
use roam_telemetry::{LearnerMetrics, SuccessWindow};

#[derive(Debug, thiserror::Error)]
pub enum LearnerError {
    #[error("learner configuration: {0}")]
    Config(String),
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Checkpoint(#[from] roam_rl::checkpoint::CheckpointError),
    #[error("transport: {0}")]
    Transport(#[from] roam_proto::transport::TransportError),
    #[error("replay: {0}")]
    Replay(#[from] roam_rl::replay::ReplayError),
}

/// Everything the learner needs besides the agent and the transport.
#[derive(Debug, Clone)]
pub struct LearnerParams {
    pub learner: LearnerConfig,
    /// Stop after this many ingested transitions (`run.steps`).
    pub steps: u64,
    pub replay_capacity: usize,
    pub rate: RateLimiterConfig,
    pub seed: u64,
    pub run_dir: PathBuf,
    /// Resume from this checkpoint (written by this learner earlier).
    pub resume_from: Option<PathBuf>,
}

/// The learner's transport ends.
pub struct LearnerTransport {
    pub source: Box<dyn TransitionSource>,
    pub publisher: Box<dyn WeightsPublisher>,
    /// The counters the endpoints count rejections in (exported as
    /// `roam_rejected_messages_total{reason}`).
    pub rejected: Arc<RejectCounters>,
}

/// What a finished (or stopped) learner did.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnerReport {
    pub env_steps: u64,
    pub updates: u64,
    pub version: u64,
    pub episodes: u64,
    pub replay_size: usize,
    pub last_checkpoint: Option<PathBuf>,
    /// Periodic replay saves that completed (`learner.replay_save_every_ms`; the
    /// final one not counted).
    pub replay_saves: u64,
    /// Ended because `steps` was reached (else: shutdown or transport loss).
    pub finished: bool,
}

/// Counters a checkpoint carries besides the agent's own state.
const META_VERSION: &str = "learner.version";
const META_STEPS: &str = "learner.env_steps";
const META_EPISODES: &str = "learner.episodes";
const META_INSERTS: &str = "learner.rate_inserts";
const META_SAMPLES: &str = "learner.rate_samples";
/// The saved replay beside the checkpoints; its `learner.version` names the
/// checkpoint it belongs to.
const REPLAY_FILE: &str = "replay.safetensors";

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> LearnerError + '_ {
    move |source| LearnerError::Io { path: path.to_path_buf(), source }
}

fn outcome_str(o: i32) -> &'static str {
    match pb::EpisodeOutcome::try_from(o).unwrap_or(pb::EpisodeOutcome::Unspecified) {
        pb::EpisodeOutcome::Success => "success",
        pb::EpisodeOutcome::Collision => "collision",
        pb::EpisodeOutcome::Timeout => "timeout",
        pb::EpisodeOutcome::Unspecified => "none",
    }
}

/// Least time between two INFO progress lines of the update loop.
const INFO_EVERY: Duration = Duration::from_secs(10);

fn open_csv(
    path: &Path,
    header: &str,
    append: bool,
) -> Result<std::io::BufWriter<std::fs::File>, LearnerError> {
    let exists = append && path.is_file();
    let f = std::fs::OpenOptions::new()
        .create(true)
        .append(append)
        .write(true)
        .truncate(!append)
        .open(path)
        .map_err(io(path))?;
    let mut w = std::io::BufWriter::new(f);
    if !exists {
        writeln!(w, "{header}").map_err(io(path))?;
    }
    Ok(w)
}

/// Checks every action of a (transport-validated) batch against the discrete action
/// set: the first off-grid action rejects the batch.
pub fn check_on_grid(b: &pb::TransitionBatch, grid: &ActionGrid) -> Result<(), Rejection> {
    let ad = grid.act_dim();
    for (i, a) in b.actions.chunks_exact(ad).enumerate() {
        if grid.exact_index(a).is_none() {
            return Err(Rejection::new(
                RejectReason::OffGrid,
                format!(
                    "actor {} batch {}: actions[{i}] = {a:?} is not on the Double DQN action grid \
                     ({} values per dimension in [-1, 1])",
                    b.actor_id,
                    b.seq,
                    grid.bins()
                ),
            ));
        }
    }
    Ok(())
}

/// The ingest thread: pulls validated batches and hands them to the update loop;
/// with a discrete action set (`grid`), batches with an off-grid action are
/// counted in `rejected` and dropped here.
fn ingest(
    mut source: Box<dyn TransitionSource>,
    tx: SyncSender<pb::TransitionBatch>,
    stop: CancellationToken,
    grid: Option<ActionGrid>,
    rejected: Arc<RejectCounters>,
) {
    while !stop.is_cancelled() {
        match source.recv_timeout(Duration::from_millis(50)) {
            Ok(Some(mut b)) => {
                if let Some(g) = &grid
                    && let Err(r) = check_on_grid(&b, g)
                {
                    let r = rejected.reject(r);
                    // The first one loudly (likely a misconfigured actor), the rest in the metric.
                    if rejected.get(RejectReason::OffGrid) == 1 {
                        tracing::warn!("{r}");
                    }
                    continue;
                }
                loop {
                    match tx.try_send(b) {
                        Ok(()) => break,
                        Err(TrySendError::Full(back)) => {
                            if stop.is_cancelled() {
                                return;
                            }
                            b = back;
                            std::thread::sleep(Duration::from_millis(1));
                        }
                        Err(TrySendError::Disconnected(_)) => return,
                    }
                }
            }
            Ok(None) => {}
            Err(e) => {
                tracing::warn!("transition source: {e}");
                std::thread::sleep(Duration::from_millis(50));
            }
        }
    }
}

struct State {
    env_steps: u64,
    episodes: u64,
    version: u64,
}

fn save_checkpoint(
    agent: &dyn Agent,
    limiter: &RateLimiter,
    st: &State,
    p: &LearnerParams,
) -> Result<PathBuf, LearnerError> {
    let dir = p.run_dir.join("checkpoints");
    std::fs::create_dir_all(&dir).map_err(io(&dir))?;
    let (tensors, mut meta): (_, BTreeMap<String, String>) = agent.state();
    meta.insert("algo".into(), agent.name().into());
    meta.insert(META_VERSION.into(), st.version.to_string());
    meta.insert(META_STEPS.into(), st.env_steps.to_string());
    meta.insert(META_EPISODES.into(), st.episodes.to_string());
    meta.insert(META_INSERTS.into(), limiter.inserts().to_string());
    meta.insert(META_SAMPLES.into(), limiter.samples().to_string());
    let path = dir.join(format!("{}.safetensors", st.version));
    checkpoint::save(&path, &tensors, &meta)?;
    checkpoint::write_atomic(&dir.join("latest"), format!("{}.safetensors\n", st.version).as_bytes())?;
    // Keep the newest `keep_checkpoints` files.
    let mut versions: Vec<u64> = std::fs::read_dir(&dir)
        .map_err(io(&dir))?
        .filter_map(|e| e.ok()?.file_name().to_str()?.strip_suffix(".safetensors")?.parse().ok())
        .collect();
    versions.sort_unstable();
    let n = versions.len().saturating_sub(p.learner.keep_checkpoints);
    for v in &versions[..n] {
        if *v != st.version {
            let _ = std::fs::remove_file(dir.join(format!("{v}.safetensors")));
        }
    }
    Ok(path)
}

/// Writes the replay to `checkpoints/replay.safetensors`, tagged with the version
/// of the checkpoint it goes with (atomically, replacing the previous one).
fn save_replay(replay: &Replay, st: &State, p: &LearnerParams) -> Result<PathBuf, LearnerError> {
    let path = replay_path(p);
    let bytes = replay_bytes(replay, st.version, &path)?;
    checkpoint::write_atomic(&path, &bytes)?;
    Ok(path)
}

fn replay_path(p: &LearnerParams) -> PathBuf {
    p.run_dir.join("checkpoints").join(REPLAY_FILE)
}

/// The replay as safetensors bytes, tagged with checkpoint `version`.
fn replay_bytes(replay: &Replay, version: u64, path: &Path) -> Result<Vec<u8>, LearnerError> {
    let (tensors, mut meta) = replay.state();
    meta.insert(META_VERSION.into(), version.to_string());
    let bytes = checkpoint::to_safetensors(&tensors, &meta)
        .map_err(|msg| roam_rl::checkpoint::CheckpointError::Format { path: path.to_path_buf(), msg })?;
    Ok(bytes)
}

/// A background replay write: `(path, transitions, version)` when it is done.
type ReplayWriter = std::thread::JoinHandle<Result<(PathBuf, usize, u64), LearnerError>>;

/// The periodic replay saves of `learner.replay_save_every_ms`: at a checkpoint,
/// when a save is due and the previous one has finished, the replay is serialised
/// here (one copy) and written by a background thread, so the update loop does not
/// wait for the disk. A failed background write is a warning: the run goes on, and
/// the final save tries again (and fails the run if it fails too).
struct ReplaySaver {
    every: Option<Duration>,
    last: Instant,
    writer: Option<ReplayWriter>,
    /// Background saves that completed.
    saves: u64,
}

impl ReplaySaver {
    fn new(p: &LearnerParams) -> Self {
        let every = (p.learner.save_replay && p.learner.replay_save_every_ms > 0)
            .then(|| Duration::from_millis(p.learner.replay_save_every_ms));
        ReplaySaver { every, last: Instant::now(), writer: None, saves: 0 }
    }

    /// Called after writing the checkpoint of `version`.
    fn at_checkpoint(
        &mut self,
        replay: &Replay,
        version: u64,
        p: &LearnerParams,
    ) -> Result<(), LearnerError> {
        let Some(every) = self.every else { return Ok(()) };
        if self.last.elapsed() < every || self.writer.as_ref().is_some_and(|w| !w.is_finished()) {
            return Ok(());
        }
        self.wait();
        let path = replay_path(p);
        let bytes = replay_bytes(replay, version, &path)?;
        let n = replay.len();
        self.last = Instant::now();
        let thread_path = path.clone();
        let writer = std::thread::Builder::new()
            .name("roam-replay-save".into())
            .spawn(move || {
                checkpoint::write_atomic(&thread_path, &bytes)?;
                Ok((thread_path, n, version))
            })
            .map_err(io(&path))?;
        self.writer = Some(writer);
        Ok(())
    }

    /// Waits for the background save in flight, if any (the final save writes the same file).
    fn wait(&mut self) {
        let Some(w) = self.writer.take() else { return };
        match w.join() {
            Ok(Ok((path, transitions, version))) => {
                self.saves += 1;
                tracing::info!(path = %path.display(), transitions, version, "replay saved (periodic)");
            }
            Ok(Err(e)) => tracing::warn!("periodic replay save failed (the run goes on): {e}"),
            Err(_) => tracing::warn!("the replay writer thread panicked (the run goes on)"),
        }
    }
}

/// On resume from `checkpoint`: refills `replay` from the `replay.safetensors`
/// beside it when that file belongs to the same version or an earlier one (a
/// periodic save, `learner.replay_save_every_ms`: the run was killed before its
/// final checkpoint, so the transitions since are missing — a warning says how
/// old), and returns whether it did. A missing file or one newer than the
/// checkpoint (resuming from an older checkpoint than the last) leaves the replay
/// empty with a warning; a corrupt one is an error that names it.
fn restore_replay(replay: &mut Replay, checkpoint: &Path, version: u64) -> Result<bool, LearnerError> {
    let path = checkpoint.with_file_name(REPLAY_FILE);
    if !path.is_file() {
        tracing::warn!(path = %path.display(), "no saved replay: the run refills replay.min_size first");
        return Ok(false);
    }
    let ck = Checkpoint::load(&path)?;
    let saved = ck.meta_u64(META_VERSION)?;
    if saved > version {
        tracing::warn!(
            path = %path.display(),
            replay_version = saved,
            checkpoint_version = version,
            "the saved replay is newer than the checkpoint: not restored"
        );
        return Ok(false);
    }
    let n = replay.restore(&ck)?;
    if saved < version {
        tracing::warn!(
            path = %path.display(),
            transitions = n,
            replay_version = saved,
            checkpoint_version = version,
            "replay restored from a periodic save: the transitions ingested after it are missing"
        );
    } else {
        tracing::info!(path = %path.display(), transitions = n, "replay restored");
    }
    Ok(true)
}

/// Runs the learner until `params.steps` transitions were ingested (then writes the
/// final checkpoint and returns `finished = true`) or `shutdown` is cancelled (then
/// writes a checkpoint too). `agent` is TD3, DDPG (actions in `[-1, 1]`) or Double
/// DQN (actions on its `action_grid()`).
pub fn run(
    params: &LearnerParams,
    mut agent: Box<dyn Agent>,
    transport: LearnerTransport,
    metrics: LearnerMetrics,
    shutdown: CancellationToken,
) -> Result<LearnerReport, LearnerError> {
    roam_config_core::Validate::validate(&params.learner, &"learner".into())
        .map_err(|e| LearnerError::Config(e.to_string()))?;
    let grid = agent.action_grid();
    let (od, ad) = (agent.obs_dim(), agent.act_dim());
    let mut limiter = RateLimiter::new(params.rate).map_err(|e| LearnerError::Config(e.to_string()))?;
    let mut replay = Replay::new(params.replay_capacity, od, ad, params.seed)?;
    let mut st = State { env_steps: 0, episodes: 0, version: 0 };
    if let Some(path) = &params.resume_from {
        let ck = Checkpoint::load(path)?;
        agent.load(path)?;
        st.version = ck.meta_u64(META_VERSION)?;
        st.env_steps = ck.meta_u64(META_STEPS)?;
        st.episodes = ck.meta_u64(META_EPISODES)?;
        // With the replay restored the limiter continues where it stopped; without
        // it a fresh limiter refills `min_size` before updating again.
        if restore_replay(&mut replay, path, st.version)? {
            limiter.restore(ck.meta_u64(META_INSERTS)?, ck.meta_u64(META_SAMPLES)?);
        }
        tracing::info!(version = st.version, env_steps = st.env_steps, updates = agent.updates(), "resumed");
    }
    std::fs::create_dir_all(&params.run_dir).map_err(io(&params.run_dir))?;
    let append = params.resume_from.is_some();
    let ep_path = params.run_dir.join("episodes.csv");
    let mut episodes_csv = open_csv(
        &ep_path,
        // The columns of `orchestrator train`'s episodes.csv, so the same plots and
        // experiment readers take both; success_rate_50 is the run-wide window.
        "env_step,actor,episode,return,length,outcome,success_rate_50,policy_version,wall_time_s",
        append,
    )?;
    let lc_path = params.run_dir.join("learner.csv");
    let mut learner_csv = open_csv(
        &lc_path,
        "update,env_steps,critic_loss,actor_loss,q_mean,updates_per_s,replay_size,version",
        append,
    )?;

    let LearnerTransport { source, mut publisher, rejected } = transport;
    let stop = shutdown.child_token();
    let (tx, rx): (SyncSender<pb::TransitionBatch>, Receiver<pb::TransitionBatch>) =
        sync_channel(params.learner.ingest_queue);
    let ingest_thread = {
        let stop = stop.clone();
        let rejected = rejected.clone();
        std::thread::Builder::new()
            .name("learner-ingest".into())
            .spawn(move || ingest(source, tx, stop, grid, rejected))
            .map_err(io(Path::new("learner-ingest thread")))?
    };

    // Version v of the weights: the initial weights (or the resumed ones) get v+1.
    st.version += 1;
    publisher.publish(st.version, agent.policy().params())?;
    metrics.policy_version.set(st.version as i64);
    metrics.updates.inc_by(agent.updates());
    metrics.env_steps.set(st.env_steps as i64);
    metrics.episodes.set(st.episodes as i64);
    let mut batch = Batch::new(agent.batch_size(), od, ad);
    let mut window = SuccessWindow::new(50);
    let mut last_checkpoint = None;
    let mut replay_saver = ReplaySaver::new(params);
    let (mut sum_critic, mut sum_actor, mut n_actor, mut sum_q, mut n_log) = (0f64, 0f64, 0u64, 0f64, 0u64);
    let mut log_t = Instant::now();
    let mut log_u = agent.updates();
    let started = Instant::now();
    // learner.csv gets every `log_every`-th update; the log line at most one per
    // INFO_EVERY (a fast learner would otherwise flood the console of `up`).
    let mut last_info: Option<Instant> = None;
    let mut pending: Option<pb::TransitionBatch> = None;
    let mut finished = false;
    let result: Result<(), LearnerError> = (|| {
        loop {
            if shutdown.is_cancelled() {
                break;
            }
            if st.env_steps >= params.steps {
                finished = true;
                break;
            }
            // 1. Insert while the limiter allows (keeping one batch back when it does not).
            let mut got = false;
            while limiter.can_insert() && st.env_steps < params.steps {
                let b = match pending.take() {
                    Some(b) => b,
                    None => match rx.try_recv() {
                        Ok(b) => b,
                        Err(_) => break,
                    },
                };
                got = true;
                let n = b.count as usize;
                for i in 0..n {
                    replay.push(Transition {
                        obs: &b.obs[i * od..(i + 1) * od],
                        action: &b.actions[i * ad..(i + 1) * ad],
                        reward: b.rewards[i],
                        next_obs: &b.next_obs[i * od..(i + 1) * od],
                        // Truncated steps are not terminal: they bootstrap from s'.
                        terminated: b.terminated[i],
                    })?;
                }
                limiter.on_insert(n as u64);
                st.env_steps += n as u64;
                metrics.env_steps.set(st.env_steps as i64);
                metrics.observe_data_version(b.policy_version as i64);
                for e in &b.episodes {
                    let o = outcome_str(e.outcome);
                    st.episodes += 1;
                    metrics.episodes.set(st.episodes as i64);
                    window.record(o == "success", e.episode_return);
                    writeln!(
                        episodes_csv,
                        "{},{},{},{},{},{},{:.4},{},{:.3}",
                        st.env_steps,
                        e.actor_id,
                        st.episodes,
                        e.episode_return,
                        e.length,
                        o,
                        window.success_rate(),
                        e.policy_version,
                        started.elapsed().as_secs_f64()
                    )
                    .map_err(io(&ep_path))?;
                }
            }
            metrics.replay_size.set(replay.len() as i64);
            // 2. Update while the limiter allows.
            let mut updated = false;
            while limiter.can_sample() && !shutdown.is_cancelled() {
                replay.sample(&mut batch)?;
                let s = agent.update(&batch);
                limiter.on_sample();
                metrics.updates.inc();
                updated = true;
                sum_critic += s.critic_loss as f64;
                sum_q += s.q_mean as f64;
                if let Some(a) = s.actor_loss {
                    sum_actor += a as f64;
                    n_actor += 1;
                }
                n_log += 1;
                let u = agent.updates();
                if u.is_multiple_of(params.learner.publish_every) {
                    st.version += 1;
                    publisher.publish(st.version, agent.policy().params())?;
                    metrics.policy_version.set(st.version as i64);
                }
                if u.is_multiple_of(params.learner.log_every) {
                    let dt = log_t.elapsed().as_secs_f64().max(1e-9);
                    let ups = (u - log_u) as f64 / dt;
                    let actor =
                        if n_actor > 0 { format!("{}", sum_actor / n_actor as f64) } else { String::new() };
                    writeln!(
                        learner_csv,
                        "{u},{},{},{actor},{},{ups:.1},{},{}",
                        st.env_steps,
                        sum_critic / n_log as f64,
                        sum_q / n_log as f64,
                        replay.len(),
                        st.version
                    )
                    .map_err(io(&lc_path))?;
                    learner_csv.flush().map_err(io(&lc_path))?;
                    episodes_csv.flush().map_err(io(&ep_path))?;
                    if last_info.is_none_or(|t| t.elapsed() >= INFO_EVERY) {
                        last_info = Some(Instant::now());
                        tracing::info!(
                            updates = u,
                            env_steps = st.env_steps,
                            updates_per_s = ups,
                            success_rate = window.success_rate(),
                            version = st.version,
                            "learner"
                        );
                    }
                    (sum_critic, sum_actor, n_actor, sum_q, n_log) = (0.0, 0.0, 0, 0.0, 0);
                    (log_t, log_u) = (Instant::now(), u);
                }
                if params.learner.checkpoint_every > 0 && u.is_multiple_of(params.learner.checkpoint_every) {
                    last_checkpoint = Some(save_checkpoint(agent.as_ref(), &limiter, &st, params)?);
                    replay_saver.at_checkpoint(&replay, st.version, params)?;
                }
            }
            sync_rejections(&metrics, &rejected);
            publisher.tick()?;
            if !got && !updated {
                // Nothing to do: wait for data (bounded, so shutdown stays prompt).
                match rx.recv_timeout(Duration::from_millis(20)) {
                    Ok(b) => pending = Some(b),
                    Err(RecvTimeoutError::Timeout) => {}
                    Err(RecvTimeoutError::Disconnected) => break,
                }
            }
        }
        Ok(())
    })();
    stop.cancel();
    let _ = ingest_thread.join();
    sync_rejections(&metrics, &rejected);
    episodes_csv.flush().map_err(io(&ep_path))?;
    learner_csv.flush().map_err(io(&lc_path))?;
    // The final checkpoint, also after an error in the loop (the state is consistent
    // between updates).
    last_checkpoint = Some(save_checkpoint(agent.as_ref(), &limiter, &st, params)?);
    replay_saver.wait();
    if params.learner.save_replay {
        let path = save_replay(&replay, &st, params)?;
        tracing::info!(path = %path.display(), transitions = replay.len(), "replay saved");
    }
    result?;
    Ok(LearnerReport {
        env_steps: st.env_steps,
        updates: agent.updates(),
        version: st.version,
        episodes: st.episodes,
        replay_size: replay.len(),
        last_checkpoint,
        replay_saves: replay_saver.saves,
        finished,
    })
}

/// Copies the endpoints' rejection counters into `roam_rejected_messages_total{reason}`.
fn sync_rejections(metrics: &LearnerMetrics, rejected: &RejectCounters) {
    for (reason, n) in rejected.snapshot() {
        let have = metrics.rejected.get(reason);
        if n > have {
            metrics.rejected.inc_by(reason, n - have);
        }
    }
}
