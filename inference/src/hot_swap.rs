//! Weight hot-swap by double buffering. The batching thread owns the *active* policy;
//! a weights thread owns the *spare*. When a new version arrives the weights thread
//! loads it into the spare (the slow part, off the hot path) and hands it over; the
//! batching thread swaps it in *between* two batches (one channel poll, no lock while
//! a batch runs) and hands the old one back to become the next spare. So a batch is
//! always computed by exactly one version, and no request waits for a load.

use std::sync::Arc;
use std::sync::atomic::Ordering;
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
}

impl ActiveSlot {
    /// A slot that never swaps (no weights source).
    pub fn fixed(policy: Box<dyn Policy>, version: u64) -> Self {
        ActiveSlot { policy, version, loaded: None, spent: None }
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

/// Starts the weights thread: it receives weights from `source`, loads them into the
/// spare policy and offers it to the returned [`ActiveSlot`].
pub fn start(
    active: Box<dyn Policy>,
    spare: Box<dyn Policy>,
    initial_version: u64,
    mut source: Box<dyn WeightsSource>,
    stats: Arc<InferenceStats>,
    shutdown: CancellationToken,
) -> std::io::Result<(ActiveSlot, JoinHandle<()>)> {
    let (loaded_tx, loaded_rx) = mpsc::sync_channel::<Versioned>(1);
    let (spent_tx, spent_rx) = mpsc::sync_channel::<Box<dyn Policy>>(1);
    let handle = std::thread::Builder::new().name("roam-weights".into()).spawn(move || {
        let mut spare = Some(spare);
        let mut pending: Option<WeightsUpdate> = None;
        while !shutdown.is_cancelled() {
            if spare.is_none() {
                match spent_rx.recv_timeout(Duration::from_millis(5)) {
                    Ok(p) => spare = Some(p),
                    Err(mpsc::RecvTimeoutError::Timeout) => {}
                    Err(mpsc::RecvTimeoutError::Disconnected) => break,
                }
            }
            // While a swap is outstanding keep receiving, so only the newest version is loaded next.
            let wait =
                if spare.is_some() && pending.is_none() { Duration::from_millis(50) } else { Duration::ZERO };
            match source.recv_timeout(wait) {
                Ok(Some(w)) => pending = Some(w),
                Ok(None) => {}
                Err(TransportError::Disconnected(why)) => {
                    tracing::warn!("weights source disconnected: {why}");
                    std::thread::sleep(Duration::from_millis(50));
                }
                // A rejected set (counted by the source) or a transient error: keep serving the old version.
                Err(e) => tracing::warn!("weights not accepted: {e}"),
            }
            if let (Some(_), Some(w)) = (&spare, &pending) {
                let mut p = spare.take().expect("checked above");
                match p.load_params(w.version, &w.flat) {
                    Ok(()) => {
                        let v = w.version;
                        pending = None;
                        if loaded_tx.send((p, v)).is_err() {
                            break;
                        }
                    }
                    Err(e) => {
                        stats.weight_load_errors.fetch_add(1, Ordering::Relaxed);
                        tracing::error!("cannot load weights: {e}");
                        pending = None;
                        spare = Some(p);
                    }
                }
            }
        }
    })?;
    Ok((
        ActiveSlot {
            policy: active,
            version: initial_version,
            loaded: Some(loaded_rx),
            spent: Some(spent_tx),
        },
        handle,
    ))
}
