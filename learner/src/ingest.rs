//! The ingest thread: pulls validated transition batches from the
//! [`TransitionSource`] (which already rejected malformed messages) into a bounded
//! channel the update loop drains. With a discrete action set (Double DQN) it also
//! rejects batches with an off-grid action, since only the learner knows the
//! algorithm. A full channel blocks it, which fills the transport queue and blocks
//! the actors' `push`: back-pressure end to end.

use std::sync::Arc;
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::time::Duration;

use roam_proto::pb;
use roam_proto::transport::{CancellationToken, TransitionSource};
use roam_proto::validate::{RejectCounters, RejectReason, Rejection};
use roam_rl::ddqn::ActionGrid;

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

/// The ingest thread; it hands its source back when it ends.
pub(crate) type IngestThread = std::thread::JoinHandle<Box<dyn TransitionSource>>;

/// Starts the ingest thread; its batches arrive on the returned receiver (at most
/// `queue` waiting) until `stop` is cancelled. The thread hands the source back when
/// it ends, so the learner can tell the actors how the run ended
/// ([`TransitionSource::end_run`]) after its final checkpoint.
pub(crate) fn spawn(
    source: Box<dyn TransitionSource>,
    queue: usize,
    stop: CancellationToken,
    grid: Option<ActionGrid>,
    rejected: Arc<RejectCounters>,
) -> std::io::Result<(IngestThread, Receiver<pb::TransitionBatch>)> {
    let (tx, rx) = sync_channel(queue);
    let thread = std::thread::Builder::new()
        .name("learner-ingest".into())
        .spawn(move || ingest(source, tx, stop, grid, rejected))?;
    Ok((thread, rx))
}

fn ingest(
    mut source: Box<dyn TransitionSource>,
    tx: SyncSender<pb::TransitionBatch>,
    stop: CancellationToken,
    grid: Option<ActionGrid>,
    rejected: Arc<RejectCounters>,
) -> Box<dyn TransitionSource> {
    pull(source.as_mut(), &tx, &stop, grid.as_ref(), &rejected);
    source
}

fn pull(
    source: &mut dyn TransitionSource,
    tx: &SyncSender<pb::TransitionBatch>,
    stop: &CancellationToken,
    grid: Option<&ActionGrid>,
    rejected: &RejectCounters,
) {
    while !stop.is_cancelled() {
        match source.recv_timeout(Duration::from_millis(50)) {
            Ok(Some(b)) => {
                if let Some(g) = grid
                    && let Err(r) = check_on_grid(&b, g)
                {
                    let r = rejected.reject(r);
                    // The first one loudly (likely a misconfigured actor), the rest in the metric.
                    if rejected.get(RejectReason::OffGrid) == 1 {
                        tracing::warn!("{r}");
                    }
                    continue;
                }
                if !hand_over(tx, b, stop) {
                    return;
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

/// Puts `b` into the channel, waiting while it is full; `false` once the update
/// loop is gone or the run stops.
fn hand_over(
    tx: &SyncSender<pb::TransitionBatch>,
    mut b: pb::TransitionBatch,
    stop: &CancellationToken,
) -> bool {
    loop {
        match tx.try_send(b) {
            Ok(()) => return true,
            Err(TrySendError::Full(back)) => {
                if stop.is_cancelled() {
                    return false;
                }
                b = back;
                std::thread::sleep(Duration::from_millis(1));
            }
            Err(TrySendError::Disconnected(_)) => return false,
        }
    }
}
