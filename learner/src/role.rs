//! [`Learner`]: the learner role as named stages. `restore` continues a run from a
//! checkpoint (and the replay snapshot that belongs to it); `ingest` inserts
//! batches while the rate limiter allows; `update` trains while it allows;
//! `publish` sends a new weight version; `checkpoint` writes one through the run
//! directory and prunes; `run_loop` alternates ingest and update; `finish` writes
//! the final checkpoint and replay. Every update, publish and checkpoint passes the
//! divergence guard (`crate::guard`): only finite states leave the learner.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

use roam_proto::pb;
use roam_proto::transport::{CancellationToken, WeightsPublisher};
use roam_proto::validate::RejectCounters;
use roam_rl::agent::Agent;
use roam_rl::rate_limiter::RateLimiter;
use roam_rl::replay::{Batch, Replay, Transition};
use roam_run::tensorboard::RunEvents;
use roam_run::{CheckpointMeta, CsvWriter, EpisodeRow, LearnerCounters, LearnerRow, OpenMode, RunDirError};
use roam_telemetry::{LearnerMetrics, SuccessWindow};

use crate::guard::FiniteGuard;
use crate::interval::Interval;
use crate::replay_saver::ReplaySaver;
use crate::{LearnerError, LearnerParams, LearnerReport};

/// Least time between two INFO progress lines of the update loop.
const INFO_EVERY: Duration = Duration::from_secs(10);

/// The learner's state between two stages (the replay, the agent and the counters
/// are consistent whenever a stage returns).
pub(crate) struct Learner<'p> {
    p: &'p LearnerParams,
    agent: Box<dyn Agent>,
    replay: Replay,
    limiter: RateLimiter,
    batch: Batch,
    version: u64,
    env_steps: u64,
    episodes: u64,
    publisher: Box<dyn WeightsPublisher>,
    rejected: Arc<RejectCounters>,
    metrics: LearnerMetrics,
    episodes_csv: CsvWriter<EpisodeRow>,
    learner_csv: CsvWriter<LearnerRow>,
    /// The TensorBoard scalars of the same rows.
    events: RunEvents,
    window: SuccessWindow,
    interval: Interval,
    last_info: Option<Instant>,
    replay_saver: ReplaySaver,
    last_checkpoint: Option<PathBuf>,
    pending: Option<pb::TransitionBatch>,
    started: Instant,
    guard: FiniteGuard,
}

impl<'p> Learner<'p> {
    /// A learner at version 0 with an empty replay; its CSV files are appended to
    /// when resuming and started over otherwise.
    pub(crate) fn new(
        p: &'p LearnerParams,
        agent: Box<dyn Agent>,
        publisher: Box<dyn WeightsPublisher>,
        rejected: Arc<RejectCounters>,
        metrics: LearnerMetrics,
    ) -> Result<Self, LearnerError> {
        roam_config_core::Validate::validate(&p.learner, &"learner".into())
            .map_err(|e| LearnerError::Config(e.to_string()))?;
        let (od, ad) = (agent.obs_dim(), agent.act_dim());
        let limiter = RateLimiter::new(p.rate).map_err(|e| LearnerError::Config(e.to_string()))?;
        let replay = Replay::new(p.replay_capacity, od, ad, p.seed)?.with_priorities(p.replay_priority);
        // This learner is the run's only writer of checkpoints/: a temp file there is
        // a crash's leftover.
        p.run_dir.remove_temp_files()?;
        let mode = if p.resume_from.is_some() { OpenMode::Append } else { OpenMode::Replace };
        Ok(Learner {
            batch: Batch::new(agent.batch_size(), od, ad),
            interval: Interval::starting_at(agent.updates()),
            agent,
            replay,
            limiter,
            version: 0,
            env_steps: 0,
            episodes: 0,
            publisher,
            rejected,
            metrics,
            episodes_csv: p.run_dir.episodes_writer(mode)?,
            learner_csv: p.run_dir.learner_writer(mode)?,
            events: p.run_dir.events_writer(mode)?,
            window: SuccessWindow::new(50),
            last_info: None,
            replay_saver: ReplaySaver::new(&p.learner),
            last_checkpoint: None,
            pending: None,
            started: Instant::now(),
            guard: FiniteGuard::new(p.q_bound, p.health.clone()),
            p,
        })
    }

    pub(crate) fn agent(&self) -> &dyn Agent {
        self.agent.as_ref()
    }

    /// Continues from the checkpoint at `path`: the agent, the counters, and (with
    /// the replay snapshot that belongs to it) the replay and the rate limiter.
    pub(crate) fn restore(&mut self, path: &Path) -> Result<(), LearnerError> {
        let meta = self.p.run_dir.load_checkpoint(path, self.agent.as_mut())?;
        let c = meta.learner.ok_or_else(|| RunDirError::Meta {
            path: path.to_owned(),
            key: format!("{}.learner", CheckpointMeta::KEY),
            message: "missing: not a learner checkpoint (orchestrator train's checkpoints cannot be resumed)"
                .into(),
        })?;
        (self.version, self.env_steps, self.episodes) = (c.version, c.env_steps, c.episodes);
        // With the replay restored the limiter continues where it stopped; without
        // it a fresh limiter refills `min_size` before updating again.
        if self.restore_replay(c.version)? {
            self.limiter.restore(c.rate_inserts, c.rate_samples);
        }
        self.interval = Interval::starting_at(self.agent.updates());
        tracing::info!(
            version = self.version,
            env_steps = self.env_steps,
            updates = self.agent.updates(),
            "resumed"
        );
        Ok(())
    }

    /// Refills the replay saved with checkpoint `version` (`replay_saver.rs`) and
    /// cuts the CSV files back to the checkpoint; returns whether a replay was restored.
    fn restore_replay(&mut self, version: u64) -> Result<bool, LearnerError> {
        let (learner_rows, episode_rows) =
            self.p.run_dir.truncate_to_checkpoint(self.agent.updates(), self.episodes)?;
        if learner_rows + episode_rows > 0 {
            tracing::info!(learner_rows, episode_rows, "dropped the CSV rows written after the checkpoint");
        }
        let events = self.p.run_dir.truncate_events_to_checkpoint(self.agent.updates(), self.env_steps)?;
        if events > 0 {
            tracing::info!(events, "dropped the TensorBoard events written after the checkpoint");
        }
        Ok(self.replay_saver.restore(&mut self.replay, version, &self.p.run_dir)?.is_some())
    }

    /// Publishes the agent's served network as the next version, if the agent's
    /// state is finite (else the guard restored the last published one: nothing new).
    pub(crate) fn publish(&mut self) -> Result<(), LearnerError> {
        if !self.guard.verify(self.agent.as_mut(), &self.metrics)? {
            return Ok(());
        }
        self.version += 1;
        self.publisher.publish(self.version, self.agent.policy().params())?;
        self.metrics.policy_version.set(self.version as i64);
        Ok(())
    }

    /// The run-wide gauges at the start (a resumed run's earlier part included).
    pub(crate) fn show_counters(&self) {
        self.metrics.updates.inc_by(self.agent.updates());
        self.metrics.env_steps.set(self.env_steps as i64);
        self.metrics.episodes.set(self.episodes as i64);
    }

    /// Alternates ingest and update until `run.steps` transitions were ingested
    /// (`Ok(true)`), `shutdown` or the ingest thread ends (`Ok(false)`), or an error.
    pub(crate) fn run_loop(
        &mut self,
        rx: &Receiver<pb::TransitionBatch>,
        shutdown: &CancellationToken,
    ) -> Result<bool, LearnerError> {
        loop {
            self.metrics.heartbeat.beat();
            if shutdown.is_cancelled() {
                return Ok(false);
            }
            if self.env_steps >= self.p.steps {
                return Ok(true);
            }
            let got = self.ingest(rx)?;
            let updated = self.update(shutdown)?;
            sync_rejections(&self.metrics, &self.rejected);
            self.publisher.tick()?;
            if !got && !updated {
                // Nothing to do: wait for data (bounded, so shutdown stays prompt).
                match rx.recv_timeout(Duration::from_millis(20)) {
                    Ok(b) => self.pending = Some(b),
                    Err(RecvTimeoutError::Timeout) => {}
                    Err(RecvTimeoutError::Disconnected) => return Ok(false),
                }
            }
        }
    }

    /// Inserts batches while the limiter allows (keeping one back when it does not);
    /// returns whether any arrived.
    fn ingest(&mut self, rx: &Receiver<pb::TransitionBatch>) -> Result<bool, LearnerError> {
        let mut got = false;
        while self.limiter.can_insert() && self.env_steps < self.p.steps {
            let Some(b) = self.pending.take().or_else(|| rx.try_recv().ok()) else { break };
            got = true;
            self.insert(&b)?;
            self.record_episodes(&b)?;
        }
        self.metrics.replay_size.set(self.replay.len() as i64);
        Ok(got)
    }

    fn insert(&mut self, b: &pb::TransitionBatch) -> Result<(), LearnerError> {
        let (od, ad) = (self.agent.obs_dim(), self.agent.act_dim());
        let n = b.count as usize;
        for i in 0..n {
            self.replay.push(Transition {
                obs: &b.obs[i * od..(i + 1) * od],
                action: &b.actions[i * ad..(i + 1) * ad],
                reward: b.rewards[i],
                next_obs: &b.next_obs[i * od..(i + 1) * od],
                // Truncated steps are not terminal: they bootstrap from s'.
                terminated: b.terminated[i],
                // An actor without n-step returns sends no step counts: one each.
                steps: b.steps.get(i).copied().unwrap_or(1),
            })?;
        }
        self.limiter.on_insert(n as u64);
        self.env_steps += n as u64;
        self.metrics.env_steps.set(self.env_steps as i64);
        self.metrics.observe_data_version(b.policy_version as i64);
        Ok(())
    }

    /// One `episodes.csv` row per episode that ended in the batch.
    fn record_episodes(&mut self, b: &pb::TransitionBatch) -> Result<(), LearnerError> {
        for e in &b.episodes {
            let outcome = outcome_str(e.outcome);
            self.episodes += 1;
            self.metrics.episodes.set(self.episodes as i64);
            self.window.record(outcome == "success", e.episode_return);
            let row = EpisodeRow {
                env_step: self.env_steps,
                actor: e.actor_id,
                episode: self.episodes,
                episode_return: e.episode_return,
                length: e.length,
                outcome: outcome.to_owned(),
                success_rate_50: self.window.success_rate(),
                policy_version: e.policy_version,
                wall_time_s: self.started.elapsed().as_secs_f64(),
            };
            self.episodes_csv.write(&row)?;
            self.events.episode(&row)?;
        }
        Ok(())
    }

    /// Updates while the limiter allows, publishing, logging and checkpointing on
    /// their cadences; returns whether it updated.
    fn update(&mut self, shutdown: &CancellationToken) -> Result<bool, LearnerError> {
        let p = self.p;
        let mut updated = false;
        while self.limiter.can_sample() && !shutdown.is_cancelled() {
            self.replay.sample(&mut self.batch)?;
            let stats = self.agent.update(&self.batch);
            self.replay.update_priorities(&self.batch, self.agent.td_errors());
            self.limiter.on_sample();
            self.metrics.updates.inc();
            updated = true;
            if !self.guard.after_update(self.agent.as_mut(), &stats, &self.metrics)? {
                continue;
            }
            self.interval.add(&stats);
            let (u, cfg) = (self.agent.updates(), &p.learner);
            if u.is_multiple_of(cfg.publish_every) {
                self.publish()?;
            }
            if u.is_multiple_of(cfg.log_every) {
                self.log(u)?;
            }
            if cfg.checkpoint_every > 0 && u.is_multiple_of(cfg.checkpoint_every) {
                self.checkpoint()?;
                self.replay_saver.at_checkpoint(&self.replay, self.version, &p.run_dir)?;
            }
        }
        Ok(updated)
    }

    /// Closes the logging interval: a `learner.csv` row (both CSV files flushed) and,
    /// at most every [`INFO_EVERY`], a progress line.
    fn log(&mut self, updates: u64) -> Result<(), LearnerError> {
        let row = LearnerRow {
            env_step: self.env_steps,
            replay_size: self.replay.len(),
            policy_version: self.version,
            ..self.interval.close(updates)
        };
        self.learner_csv.write(&row)?;
        self.events.learner(&row, self.metrics.policy_lag.get() as f64)?;
        // Events first: a row anyone sees on disk has its event there too.
        self.events.flush()?;
        self.learner_csv.flush()?;
        self.episodes_csv.flush()?;
        if self.last_info.is_none_or(|t| t.elapsed() >= INFO_EVERY) {
            self.last_info = Some(Instant::now());
            tracing::info!(
                updates,
                env_steps = self.env_steps,
                updates_per_s = row.updates_per_s,
                success_rate = self.window.success_rate(),
                version = self.version,
                "learner"
            );
        }
        Ok(())
    }

    /// Writes the checkpoint of the current version through the run directory
    /// (atomically, `latest` updated) and keeps the newest `keep_checkpoints`; a
    /// state that is not finite is first replaced by the last finite snapshot.
    pub(crate) fn checkpoint(&mut self) -> Result<PathBuf, LearnerError> {
        self.guard.verify(self.agent.as_mut(), &self.metrics)?;
        let mut meta = CheckpointMeta::for_agent(self.agent.as_ref());
        meta.observation =
            roam_run::ObservationLayout { obs_dim: self.agent.obs_dim(), ..self.p.observation.clone() };
        meta.env = self.p.env.clone();
        meta.learner = Some(LearnerCounters {
            version: self.version,
            env_steps: self.env_steps,
            episodes: self.episodes,
            rate_inserts: self.limiter.inserts(),
            rate_samples: self.limiter.samples(),
        });
        // Every row up to the checkpoint on disk first: a resume keeps exactly those.
        self.episodes_csv.flush()?;
        self.learner_csv.flush()?;
        self.events.flush()?;
        let path = self.p.run_dir.write_checkpoint(self.version, self.agent.as_ref(), &meta)?;
        self.p.run_dir.prune_checkpoints(self.p.learner.keep_checkpoints)?;
        self.last_checkpoint = Some(path.clone());
        Ok(path)
    }

    /// After the loop (also after an error in it: the state is consistent between
    /// updates): flushes the CSV files, writes the final checkpoint and replay, and
    /// reports; `result` is the loop's.
    pub(crate) fn finish(
        mut self,
        result: Result<bool, LearnerError>,
    ) -> Result<LearnerReport, LearnerError> {
        // Writing the final checkpoint and replay may take long: that is no stuck loop.
        self.metrics.heartbeat.pause();
        sync_rejections(&self.metrics, &self.rejected);
        self.episodes_csv.flush()?;
        self.learner_csv.flush()?;
        self.events.flush()?;
        // A background replay save must never be cut off by an exit (its temp file
        // would stay): wait for it whether or not the final checkpoint could be written.
        if let Err(e) = self.checkpoint() {
            let _ = self.replay_saver.wait();
            return Err(e);
        }
        self.replay_saver.finish(&self.replay, self.version, &self.p.run_dir)?;
        let finished = result?;
        Ok(LearnerReport {
            env_steps: self.env_steps,
            updates: self.agent.updates(),
            version: self.version,
            episodes: self.episodes,
            replay_size: self.replay.len(),
            last_checkpoint: self.last_checkpoint,
            replay_saves: self.replay_saver.saves,
            finished,
        })
    }
}

fn outcome_str(o: i32) -> &'static str {
    match pb::EpisodeOutcome::try_from(o).unwrap_or(pb::EpisodeOutcome::Unspecified) {
        pb::EpisodeOutcome::Success => "success",
        pb::EpisodeOutcome::Collision => "collision",
        pb::EpisodeOutcome::Timeout => "timeout",
        pb::EpisodeOutcome::Unspecified => "none",
    }
}

/// Copies the endpoints' rejection counters into `roam_rejected_messages_total{reason}`
/// and their duplicate count into `roam_learner_duplicate_batches_total`.
pub(crate) fn sync_rejections(metrics: &LearnerMetrics, rejected: &RejectCounters) {
    for (reason, n) in rejected.snapshot() {
        let have = metrics.rejected.get(reason);
        if n > have {
            metrics.rejected.inc_by(reason, n - have);
        }
    }
    let (dups, have) = (rejected.duplicates(), metrics.duplicate_batches.get());
    if dups > have {
        metrics.duplicate_batches.inc_by(dups - have);
    }
}
