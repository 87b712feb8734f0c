//! Weight hot-swap by double buffering. The batching thread owns the *active* policy;
//! a weights thread owns the *spare*. When a new version arrives the weights thread
//! loads it into the spare (the slow part, off the hot path) and hands it over; the
//! batching thread swaps it in *between* two batches (one channel poll, no lock while
//! a batch runs) and hands the old one back to become the next spare. So a batch is
//! always computed by exactly one version, and no request waits for a load.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender, TryRecvError};
use std::thread::JoinHandle;
use std::time::Duration;

use roam_proto::transport::{CancellationToken, TransportError, WeightsSource, WeightsUpdate};

use crate::policy::Policy;
use crate::stats::InferenceStats;

/// A loaded policy and the version it holds.
pub type Versioned = (Box<dyn Policy>, u64);

/// The batching thread's end of the double buffer.
pub struct ActiveSlot {
    pub policy: Box<dyn Policy>,
    pub version: u64,
    loaded: Option<Receiver<Versioned>>,
    spent: Option<SyncSender<Box<dyn Policy>>>,
    /// Set by the weights thread once the learner said its run finished.
    run_finished: Arc<AtomicBool>,
}

impl ActiveSlot {
    /// A slot that never swaps (no weights source).
    pub fn fixed(policy: Box<dyn Policy>, version: u64) -> Self {
        ActiveSlot { policy, version, loaded: None, spent: None, run_finished: Arc::default() }
    }

    /// Whether the learner ended the run on purpose ([`TransportError::Finished`] on
    /// the weights link): no new version will come, and the actors are stopping.
    pub fn run_finished(&self) -> bool {
        self.run_finished.load(Ordering::Relaxed)
    }

    /// Swaps in a newly loaded policy if one is ready; returns the new version if it swapped.
    /// Called only between batches.
    pub fn swap_if_ready(&mut self) -> Option<u64> {
        let rx = self.loaded.as_ref()?;
        match rx.try_recv() {
            Ok((p, v)) => {
                let old = std::mem::replace(&mut self.policy, p);
                self.version = v;
                if let Some(tx) = &self.spent {
                    // The weights thread may have stopped; then the old buffer is just dropped.
                    let _ = tx.try_send(old);
                }
                Some(v)
            }
            Err(TryRecvError::Empty | TryRecvError::Disconnected) => None,
        }
    }
}

/// The weights thread's state: the spare buffer (when it holds it) and the newest
/// version received and not yet loaded.
struct Loader {
    spare: Option<Box<dyn Policy>>,
    pending: Option<WeightsUpdate>,
    source: Box<dyn WeightsSource>,
    loaded: SyncSender<Versioned>,
    spent: Receiver<Box<dyn Policy>>,
    stats: Arc<InferenceStats>,
    run_finished: Arc<AtomicBool>,
}

impl Loader {
    /// Takes back the spare buffer the batching thread returned after a swap; false
    /// once the batching side is gone.
    fn reclaim_spare(&mut self) -> bool {
        if self.spare.is_none() {
            match self.spent.recv_timeout(Duration::from_millis(5)) {
                Ok(p) => self.spare = Some(p),
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => return false,
            }
        }
        true
    }

    /// Receives weights; while a swap is outstanding it keeps receiving without
    /// waiting, so only the newest version is loaded next.
    fn receive(&mut self) {
        let idle = self.spare.is_some() && self.pending.is_none();
        let wait = if idle { Duration::from_millis(50) } else { Duration::ZERO };
        match self.source.recv_timeout(wait) {
            Ok(Some(w)) => self.pending = Some(w),
            Ok(None) => {}
            // The learner ended the run: keep serving the last version to the actors
            // still finishing their step; the batching thread stops once they are gone.
            Err(e @ TransportError::Finished { .. }) => {
                if !self.run_finished.swap(true, Ordering::Relaxed) {
                    tracing::info!("weights source: {e}");
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            // The learner is away: keep serving the current version (a restarted
            // learner publishes again).
            Err(e @ TransportError::Unavailable { .. }) => {
                tracing::warn!("weights source: {e}");
                std::thread::sleep(Duration::from_millis(50));
            }
            // A rejected set (counted by the source) or another error: keep serving the old version.
            Err(e) => tracing::warn!("weights not accepted: {e}"),
        }
    }

    /// Loads the pending version into the spare and offers it; false once the
    /// batching side is gone.
    fn load(&mut self) -> bool {
        if self.spare.is_none() || self.pending.is_none() {
            return true;
        }
        let (Some(mut p), Some(w)) = (self.spare.take(), self.pending.take()) else { return true };
        match p.load_params(w.version, &w.flat) {
            Ok(()) => return self.loaded.send((p, w.version)).is_ok(),
            Err(e) => {
                self.stats.weight_load_errors.fetch_add(1, Ordering::Relaxed);
                tracing::error!("cannot load weights: {e}");
                self.spare = Some(p);
            }
        }
        true
    }
}

/// Starts the weights thread: it receives weights from `source`, loads them into the
/// spare policy and offers it to the returned [`ActiveSlot`].
pub fn start(
    active: Box<dyn Policy>,
    spare: Box<dyn Policy>,
    initial_version: u64,
    source: Box<dyn WeightsSource>,
    stats: Arc<InferenceStats>,
    shutdown: CancellationToken,
) -> std::io::Result<(ActiveSlot, JoinHandle<()>)> {
    let (loaded_tx, loaded_rx) = mpsc::sync_channel::<Versioned>(1);
    let (spent_tx, spent_rx) = mpsc::sync_channel::<Box<dyn Policy>>(1);
    let run_finished = Arc::new(AtomicBool::new(false));
    let mut loader = Loader {
        spare: Some(spare),
        pending: None,
        source,
        loaded: loaded_tx,
        spent: spent_rx,
        stats,
        run_finished: run_finished.clone(),
    };
    let handle = std::thread::Builder::new().name("roam-weights".into()).spawn(move || {
        while !shutdown.is_cancelled() && loader.reclaim_spare() {
            loader.receive();
            if !loader.load() {
                break;
            }
        }
    })?;
    Ok((
        ActiveSlot {
            policy: active,
            version: initial_version,
            loaded: Some(loaded_rx),
            spent: Some(spent_tx),
            run_finished,
        },
        handle,
    ))
}
