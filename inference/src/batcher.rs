//! Dynamic batching across actors (SEED RL's central inference): gather the waiting
//! requests of all actors into one batch, run the network once, answer each request
//! with its rows and the policy version that computed them.
//!
//! One gather: take the first request (waiting up to `idle_poll` for one), then keep
//! taking requests until the batch holds `max_batch_rows` rows, or every actor seen in
//! the last second has a request in (no one else is coming), or `max_wait` has passed
//! since the first. Buffers are allocated once; a batch allocates nothing.

use std::collections::HashMap;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use roam_proto::transport::{CancellationToken, ObsEndpoint, Ticket, TransportError};

use crate::config::InferenceConfig;
use crate::hot_swap::ActiveSlot;
use crate::stats::InferenceStats;

/// Actors not heard from for this long no longer hold a batch open.
const ACTOR_TTL: Duration = Duration::from_secs(1);

/// How long the server keeps answering after the learner finished the run: an actor
/// learns of the end on its next push, and acts every step until then.
pub const FINISHED_IDLE: Duration = Duration::from_secs(3);

pub struct Batcher {
    cfg: InferenceConfig,
    obs_dim: usize,
    act_dim: usize,
    obs: Vec<f32>,
    out: Vec<f32>,
    tickets: Vec<(Ticket, Instant)>,
    recent_actors: HashMap<u32, Instant>,
    last_prune: Instant,
}

impl Batcher {
    pub fn new(cfg: InferenceConfig, obs_dim: usize, act_dim: usize) -> Self {
        // A request is never split, so a batch can exceed max_batch_rows by one request
        // (at most 256 rows by default limits); a larger one grows the buffers once.
        let cap_rows = cfg.max_batch_rows + 256;
        Batcher {
            obs: Vec::with_capacity(cap_rows * obs_dim),
            out: vec![0.0; cap_rows * act_dim],
            tickets: Vec::with_capacity(256),
            recent_actors: HashMap::with_capacity(64),
            last_prune: Instant::now(),
            cfg,
            obs_dim,
            act_dim,
        }
    }

    fn seen(&mut self, actor: u32, now: Instant) {
        if let Some(t) = self.recent_actors.get_mut(&actor) {
            *t = now;
        } else {
            self.recent_actors.insert(actor, now);
        }
    }

    fn take(&mut self, ep: &mut dyn ObsEndpoint) -> Result<bool, TransportError> {
        match ep.try_next(&mut self.obs)? {
            Some(t) => {
                let now = Instant::now();
                self.seen(t.actor_id, now);
                self.tickets.push((t, now));
                Ok(true)
            }
            None => Ok(false),
        }
    }

    /// Every recently seen actor has a request in this batch.
    fn everyone_in(&self) -> bool {
        self.tickets.len() >= self.recent_actors.len()
    }

    /// Gathers and answers one batch; returns the number of requests answered (0 if none came).
    pub fn step(
        &mut self,
        ep: &mut dyn ObsEndpoint,
        slot: &mut ActiveSlot,
        stats: &InferenceStats,
    ) -> Result<usize, TransportError> {
        stats.beat();
        // Swap only here, between batches: a batch is computed by exactly one version.
        if let Some(v) = slot.swap_if_ready() {
            stats.weight_swaps.fetch_add(1, Ordering::Relaxed);
            stats.set_policy_version(v);
            tracing::debug!(version = v, "policy swapped in");
        }
        self.obs.clear();
        self.tickets.clear();
        if !self.take(ep)? {
            ep.wait(self.cfg.idle_poll())?;
            if !self.take(ep)? {
                // Rejected requests never make a batch: keep their metric current while idle.
                stats.sync_rejections();
                return Ok(0);
            }
        }
        let deadline = self.tickets[0].1 + self.cfg.max_wait();
        let max_rows = self.cfg.max_batch_rows;
        loop {
            let rows = self.obs.len() / self.obs_dim;
            if rows >= max_rows {
                break;
            }
            if self.take(ep)? {
                continue;
            }
            if self.everyone_in() {
                break;
            }
            let now = Instant::now();
            if now >= deadline {
                break;
            }
            ep.wait(deadline - now)?;
        }
        self.answer(ep, slot, stats)
    }

    /// Runs the network once over the gathered rows and answers every request with
    /// its rows and the version that computed them; returns the requests answered.
    fn answer(
        &mut self,
        ep: &mut dyn ObsEndpoint,
        slot: &mut ActiveSlot,
        stats: &InferenceStats,
    ) -> Result<usize, TransportError> {
        let rows = self.obs.len() / self.obs_dim;
        if self.out.len() < rows * self.act_dim {
            self.out.resize(rows * self.act_dim, 0.0);
        }
        let out = &mut self.out[..rows * self.act_dim];
        slot.policy.act(&self.obs, rows, out);
        let version = slot.version;
        let mut row = 0;
        for &(t, taken) in &self.tickets {
            let n = t.batch * self.act_dim;
            ep.respond(t, &out[row..row + n], version)?;
            row += n;
            stats.observe_latency_us(taken.elapsed().as_micros() as u64);
        }
        let answered = self.tickets.len();
        stats.batches.fetch_add(1, Ordering::Relaxed);
        stats.requests.fetch_add(answered as u64, Ordering::Relaxed);
        stats.rows.fetch_add(rows as u64, Ordering::Relaxed);
        stats.observe_batch(rows);
        self.prune(stats);
        Ok(answered)
    }

    /// Once a second: forget silent actors, copy rejections into the metrics.
    fn prune(&mut self, stats: &InferenceStats) {
        let now = Instant::now();
        if now.duration_since(self.last_prune) >= ACTOR_TTL {
            stats.sync_rejections();
            self.recent_actors.retain(|_, t| now.duration_since(*t) < ACTOR_TTL);
            self.last_prune = now;
        }
    }

    /// Runs batches until `shutdown` is cancelled, or until the learner has finished
    /// its run ([`ActiveSlot::run_finished`]) and no request came for
    /// [`FINISHED_IDLE`]: its actors, told by the learner, have stopped too, so the
    /// server ends cleanly (a Kubernetes Job completes) instead of waiting for a signal.
    pub fn run(
        &mut self,
        ep: &mut dyn ObsEndpoint,
        slot: &mut ActiveSlot,
        stats: &InferenceStats,
        shutdown: &CancellationToken,
    ) -> Result<(), TransportError> {
        let mut last_request = Instant::now();
        let mut finished_seen = false;
        while !shutdown.is_cancelled() {
            match self.step(ep, slot, stats) {
                Ok(0) => {}
                Ok(_) => last_request = Instant::now(),
                // The transport going away because we are stopping is a clean end.
                Err(_) if shutdown.is_cancelled() => break,
                Err(e) => return Err(e),
            }
            if slot.run_finished() {
                if !finished_seen {
                    // The idle time counts from when the end became known.
                    (finished_seen, last_request) = (true, Instant::now());
                }
                if last_request.elapsed() >= FINISHED_IDLE {
                    tracing::info!(
                        "the learner finished the run and no actor asked for {FINISHED_IDLE:?}: stopping"
                    );
                    break;
                }
            }
        }
        Ok(())
    }
}
