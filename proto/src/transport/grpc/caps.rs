//! What a gRPC server accepts per message and per connection, from the configured
//! dimensions instead of one fixed ceiling: a message is capped at about twice the
//! largest legitimate message of its kind ([`MessageCaps::for_limits`]), so a peer
//! cannot make a server buffer hundreds of MiB for a message that validation would
//! reject anyway. tonic checks the cap on the length prefix of each message before
//! it reads the body; the handlers count such a refusal as
//! `roam_rejected_messages_total{reason="too_large"}` ([`oversize`]). Each
//! connection may open at most [`MAX_STREAMS_PER_CONNECTION`] concurrent streams
//! (HTTP/2 `SETTINGS_MAX_CONCURRENT_STREAMS`): a roam peer opens one or two.

use tonic::{Code, Status};

use crate::validate::{Limits, RejectCounters, RejectReason, Rejection};

/// Concurrent HTTP/2 streams one connection may open on a roam server. An actor
/// holds one Act or one Push stream per connection, the inference server one
/// Weights stream, a probe one health call; 8 leaves room for reconnects and probes.
pub const MAX_STREAMS_PER_CONNECTION: u32 = 8;

/// Bytes of protobuf framing a message carries beyond its float payload (field tags,
/// lengths, scalars, episode reports), generously.
const SLACK: usize = 64 << 10;

/// The most bytes a server decodes in one message of each kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MessageCaps {
    pub transitions: usize,
    pub obs: usize,
    pub actions: usize,
    pub weights: usize,
}

impl MessageCaps {
    /// Twice the largest legitimate message of `limits` (its dims, row and
    /// transition caps, weight floats), plus [`SLACK`].
    pub fn for_limits(l: &Limits) -> Self {
        let floats = |n: usize| n.saturating_mul(4);
        // obs, next_obs, actions, reward as floats; terminated and truncated one byte each.
        let row = floats(2 * l.obs_dim + l.act_dim + 1) + 2;
        let episodes = l.max_episodes.saturating_mul(64);
        let weights = if l.weight_floats > 0 { l.weight_floats } else { l.max_weight_floats };
        let cap = |bytes: usize| bytes.saturating_mul(2).saturating_add(SLACK);
        MessageCaps {
            transitions: cap(l.max_transitions.saturating_mul(row).saturating_add(episodes)),
            obs: cap(floats(l.max_obs_rows.saturating_mul(l.obs_dim))),
            actions: cap(floats(l.max_obs_rows.saturating_mul(l.act_dim))),
            weights: cap(floats(weights)),
        }
    }
}

/// A failed read of the next message: one over the cap is counted as `too_large`
/// and answered as that rejection; anything else passes unchanged.
pub(crate) fn oversize(s: Status, counters: &RejectCounters) -> Status {
    if s.code() == Code::OutOfRange && s.message().contains("too large") {
        counters.reject(Rejection::new(RejectReason::TooLarge, s.message().to_owned())).to_status()
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn caps_follow_the_dimensions() {
        let l = Limits { weight_floats: 10_000, ..Limits::new(24, 2) };
        let c = MessageCaps::for_limits(&l);
        // 4096 transitions of 24-float observations: about 1.7 MiB, far below the old 256 MiB.
        assert!(c.transitions > 2 * 4096 * (2 * 24 + 2 + 1) * 4 && c.transitions < 2 << 20, "{c:?}");
        assert_eq!(c.weights, 2 * 40_000 + SLACK);
        assert!(c.obs >= 2 * 256 * 24 * 4 && c.actions < c.obs);
    }
}
