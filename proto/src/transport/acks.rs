//! Acknowledged delivery of transition batches (`Learner.PushAcked`): the
//! bookkeeping of both ends, free of I/O.
//!
//! - [`ResendBuffer`], the actor's side: every batch pushed stays here until the
//!   learner acknowledges its seq; a reopened stream is fed again from the oldest
//!   unacknowledged one, so a broken link loses nothing that was pushed. The buffer
//!   is bounded: when it is full the sink waits for an acknowledgement, the same
//!   back-pressure as a learner that is behind.
//! - [`AckTable`], the learner's side: per actor id, the incarnation (drawn by the
//!   actor's sink when it connects) and one past the highest seq taken into the
//!   ingest queue. A batch with a seq below it for the same incarnation was taken before (a
//!   resend of a batch whose acknowledgement was lost with the link) and is dropped
//!   before the replay, counted as a duplicate. A new incarnation (the actor
//!   restarted) replaces its predecessor's entry; one entry per actor id, and the
//!   ids are bounded by `Limits::max_actors` before a batch gets here.

use std::collections::{HashMap, VecDeque};
use std::hash::{BuildHasher, Hasher};

use crate::pb;

/// How many unacknowledged batches an actor keeps at most (a few MB at roam's batch
/// sizes). The learner's 128 KiB HTTP/2 window holds about ten 64-transition
/// batches, so the window, not this, bounds what is in flight on a normal link.
pub const RESEND_CAPACITY: usize = 64;

/// A nonzero number that differs between two processes (and two sinks of one
/// process): the hasher keys std draws from the OS, mixed with the time and pid.
pub fn draw_incarnation() -> u64 {
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
    h.write_u128(now.as_nanos());
    h.write_u32(std::process::id());
    h.finish().max(1)
}

/// The actor's unacknowledged batches, oldest first, and how many of them the
/// current stream has been sent.
#[derive(Debug)]
pub struct ResendBuffer {
    batches: VecDeque<pb::TransitionBatch>,
    capacity: usize,
    /// The first `sent` batches went on the current stream.
    sent: usize,
    /// Every seq below this was acknowledged (the learner's `PushAck.next_seq`).
    acked_below: u64,
}

impl ResendBuffer {
    pub fn new(capacity: usize) -> Self {
        ResendBuffer { batches: VecDeque::new(), capacity: capacity.max(1), sent: 0, acked_below: 0 }
    }

    /// Whether a new batch must wait for an acknowledgement first.
    pub fn is_full(&self) -> bool {
        self.batches.len() >= self.capacity
    }

    /// Whether batch `seq` is kept already or was acknowledged (a push retried after
    /// a timeout offers the same seq again; it is not kept twice).
    pub fn holds(&self, seq: u64) -> bool {
        seq < self.acked_below || self.batches.back().is_some_and(|b| b.seq >= seq)
    }

    /// Keeps `batch` to send; `false` (and nothing kept) when full or already held.
    pub fn offer(&mut self, batch: pb::TransitionBatch) -> bool {
        if self.holds(batch.seq) || self.is_full() {
            return false;
        }
        self.batches.push_back(batch);
        true
    }

    /// The learner took every seq below `next_seq`: forget those.
    pub fn ack(&mut self, next_seq: u64) {
        self.acked_below = self.acked_below.max(next_seq);
        while self.batches.front().is_some_and(|b| b.seq < self.acked_below) {
            self.batches.pop_front();
            self.sent = self.sent.saturating_sub(1);
        }
    }

    /// The next batch the current stream has not been sent, if any.
    pub fn next_unsent(&self) -> Option<&pb::TransitionBatch> {
        self.batches.get(self.sent)
    }

    /// The batch from [`ResendBuffer::next_unsent`] went on the stream.
    pub fn mark_sent(&mut self) {
        self.sent = (self.sent + 1).min(self.batches.len());
    }

    /// A new stream: everything unacknowledged goes on it again. Returns how many
    /// batches will be sent again.
    pub fn rewind(&mut self) -> usize {
        std::mem::replace(&mut self.sent, 0)
    }

    /// The seq of the oldest batch kept: an acknowledgement beyond it makes room.
    pub fn oldest(&self) -> Option<u64> {
        self.batches.front().map(|b| b.seq)
    }

    /// Every seq below this was acknowledged.
    pub fn acked_below(&self) -> u64 {
        self.acked_below
    }

    /// Batches kept, unacknowledged.
    pub fn len(&self) -> usize {
        self.batches.len()
    }

    pub fn is_empty(&self) -> bool {
        self.batches.is_empty()
    }

    /// Transitions kept, unacknowledged (what ending the process now would lose).
    pub fn transitions(&self) -> u64 {
        self.unacknowledged_after(0)
    }

    /// [`ResendBuffer::transitions`] once an acknowledgement of `next_seq` that
    /// arrived meanwhile is taken into account.
    pub fn unacknowledged_after(&self, next_seq: u64) -> u64 {
        let below = next_seq.max(self.acked_below);
        self.batches.iter().filter(|b| b.seq >= below).map(|b| b.count as u64).sum()
    }
}

/// What the learner does with an arriving batch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Admit {
    /// Not seen before: to the replay, then acknowledged.
    Take,
    /// Taken before (a resend): dropped, counted, acknowledged again.
    Duplicate,
}

/// The learner's record, per actor id, of (incarnation, one past the highest seq
/// taken: every lower seq was taken; seqs start at 0).
#[derive(Debug, Default)]
pub struct AckTable {
    last: HashMap<u32, (u64, u64)>,
}

impl AckTable {
    /// Decides on batch `seq` of `actor`'s `incarnation` and records it when taken.
    /// Incarnation 0 (no acknowledgements) is always taken.
    pub fn admit(&mut self, actor: u32, incarnation: u64, seq: u64) -> Admit {
        if incarnation == 0 {
            return Admit::Take;
        }
        let entry = self.last.entry(actor).or_insert((incarnation, 0));
        if entry.0 != incarnation {
            *entry = (incarnation, 0); // the actor restarted: its predecessor is gone
        }
        if seq < entry.1 {
            return Admit::Duplicate;
        }
        entry.1 = seq + 1;
        Admit::Take
    }

    /// One past the highest seq taken from `actor`'s `incarnation` (0: none), the
    /// acknowledgement `PushAck.next_seq`.
    pub fn next_seq(&self, actor: u32, incarnation: u64) -> u64 {
        match self.last.get(&actor) {
            Some(&(inc, seq)) if inc == incarnation => seq,
            _ => 0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn b(seq: u64) -> pb::TransitionBatch {
        pb::TransitionBatch { seq, count: 4, ..Default::default() }
    }

    /// Sends every unsent batch: their seqs.
    fn drain(r: &mut ResendBuffer) -> Vec<u64> {
        std::iter::from_fn(|| {
            let s = r.next_unsent()?.seq;
            r.mark_sent();
            Some(s)
        })
        .collect()
    }

    #[test]
    fn a_rewound_buffer_sends_every_unacknowledged_batch_again_in_order() {
        let mut r = ResendBuffer::new(3);
        for s in 0..3 {
            assert!(r.offer(b(s)));
        }
        assert_eq!(drain(&mut r), vec![0, 1, 2]);
        assert!(r.is_full() && !r.offer(b(3)), "full: the fourth waits");
        assert!(r.holds(2) && !r.offer(b(2)), "a retried push of a kept seq is not kept twice");
        r.ack(0);
        assert_eq!(r.len(), 3, "next_seq 0 acknowledges nothing");
        r.ack(2);
        assert_eq!((r.len(), r.transitions(), r.oldest()), (1, 4, Some(2)));
        r.ack(1);
        assert_eq!((r.len(), r.acked_below()), (1, 2), "acknowledgements never go back");
        assert!(r.offer(b(3)));
        assert_eq!(drain(&mut r), vec![3], "2 is on the stream already");
        // The stream broke: a new one is sent everything unacknowledged, oldest first.
        assert_eq!(r.rewind(), 2);
        assert_eq!(drain(&mut r), vec![2, 3]);
        r.ack(4);
        assert!(r.is_empty() && r.next_unsent().is_none());
        assert!(r.holds(2) && !r.offer(b(2)), "an acknowledged seq is never kept again");
        assert!(r.offer(b(4)) && r.next_unsent().unwrap().seq == 4);
    }

    #[test]
    fn the_table_takes_each_seq_of_an_incarnation_once() {
        let mut t = AckTable::default();
        assert_eq!(t.next_seq(0, 7), 0);
        assert_eq!(t.admit(0, 7, 0), Admit::Take, "seqs start at 0");
        assert_eq!(t.admit(0, 7, 1), Admit::Take);
        assert_eq!(t.admit(0, 7, 1), Admit::Duplicate);
        assert_eq!(t.admit(0, 7, 0), Admit::Duplicate);
        assert_eq!(t.admit(1, 7, 0), Admit::Take, "another actor has its own seqs");
        assert_eq!(t.next_seq(0, 7), 2);
        assert_eq!(t.admit(0, 9, 0), Admit::Take, "a restarted actor starts again");
        assert_eq!((t.next_seq(0, 9), t.next_seq(0, 7)), (1, 0));
        assert_eq!(t.admit(0, 0, 1), Admit::Take);
        assert_eq!(t.admit(0, 0, 1), Admit::Take, "incarnation 0 has no duplicate check");
        assert_ne!(draw_incarnation(), draw_incarnation());
    }
}
