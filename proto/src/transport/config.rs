//! The `[transport]` section: which transport carries each link, and where; its
//! range checks ([`Validate`]).

use std::time::Duration;

use roam_config_core::check::{ensure, in_range};
use roam_config_core::{ConfigError, KeyPath, Validate};

use super::{Spin, TransportKind};
use crate::shm::ShmConfig;

impl Validate for TransportConfig {
    /// Checks every key; the error names key, value and allowed range. The addresses
    /// are checked where they are bound or dialled (a host name is allowed).
    fn validate(&self, at: &KeyPath) -> Result<(), ConfigError> {
        in_range(at, "timeout_ms", self.timeout_ms, 1, 600_000)?;
        in_range(at, "sleep_us", self.sleep_us, 0, 100_000)?;
        in_range(at, "spin_us", self.spin_us, 0, 1_000_000)?;
        in_range(at, "transitions_queue", self.transitions_queue, 1, 4096)?;
        in_range(at, "push_window_kib", self.push_window_kib, 64, 16 * 1024)?;
        let ok = |c: char| c.is_ascii_alphanumeric() || c == '-' || c == '_';
        let run = &self.shm.run;
        let fine = !run.is_empty() && run.chars().all(ok) && run.len() <= 64;
        ensure(fine, &at.join("shm"), "run", format!("{run:?}"), "1..=64 characters of [A-Za-z0-9_-]")
    }
}

/// One of the three flows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Link {
    /// Observations → actions (actor ↔ inference).
    Act,
    /// Transitions and episode reports (actor → learner).
    Transitions,
    /// Weights (learner → inference).
    Weights,
}

/// Transport choice and addresses. `kind` applies to every link unless the link's own
/// key (`act`, `transitions`, `weights`) overrides it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TransportConfig {
    /// `grpc`, `shm` or `inproc`.
    pub kind: TransportKind,
    pub act: Option<TransportKind>,
    pub transitions: Option<TransportKind>,
    pub weights: Option<TransportKind>,
    /// gRPC address the inference server listens on / actors connect to.
    pub inference_addr: String,
    /// gRPC address the learner listens on / actors and inference connect to.
    pub learner_addr: String,
    /// The iceoryx2 world of this run.
    pub shm: ShmConfig,
    /// Longest a blocking call waits for its peer, in ms (1..=600000).
    pub timeout_ms: u64,
    /// Shared-memory waiting: spin this long (µs) before sleeping.
    pub spin_us: u64,
    /// Shared-memory waiting: sleep this long (µs) per check after spinning.
    pub sleep_us: u64,
    /// Transition batches queued at the learner before actors feel back-pressure (1..=4096);
    /// both sides of an shm run must agree on it, so it lives here.
    pub transitions_queue: usize,
    /// HTTP/2 receive window of each actor's Push stream at the learner, KiB
    /// (64..=16384). Transitions in the window are policy lag, and a stream carries
    /// at most window / round trip: a link with a long round trip needs at least its
    /// bandwidth × round trip (e.g. 1024 KiB for ~100 MB/s at 10 ms).
    pub push_window_kib: u32,
    /// The run's shared bearer token for the gRPC links, if any: servers refuse calls
    /// without it, clients send it. Never read from or written to a config file
    /// (a secret): the roles set it from the environment (`[auth]`).
    #[serde(skip)]
    pub token: Option<roam_telemetry::Token>,
    /// The process's TLS context when `[tls]` is on, set by the roles from that
    /// section (files read once); not a key of this section.
    #[serde(skip)]
    pub tls: Option<super::tls::TlsHandle>,
    /// `tls.allow_insecure_remote`, set by the roles with `tls`.
    #[serde(skip)]
    pub allow_insecure_remote: bool,
}

impl Default for TransportConfig {
    fn default() -> Self {
        TransportConfig {
            kind: TransportKind::Grpc,
            act: None,
            transitions: None,
            weights: None,
            inference_addr: "127.0.0.1:9461".into(),
            learner_addr: "127.0.0.1:9462".into(),
            shm: ShmConfig::new("default"),
            timeout_ms: 10_000,
            spin_us: 200,
            sleep_us: 50,
            transitions_queue: 16,
            push_window_kib: crate::transport::grpc::DEFAULT_PUSH_WINDOW / 1024,
            token: None,
            tls: None,
            allow_insecure_remote: false,
        }
    }
}

impl TransportConfig {
    pub fn kind_for(&self, link: Link) -> TransportKind {
        match link {
            Link::Act => self.act,
            Link::Transitions => self.transitions,
            Link::Weights => self.weights,
        }
        .unwrap_or(self.kind)
    }

    pub fn timeout(&self) -> Duration {
        Duration::from_millis(self.timeout_ms)
    }

    pub fn spin(&self) -> Spin {
        Spin { spin: Duration::from_micros(self.spin_us), sleep: Duration::from_micros(self.sleep_us) }
    }

    /// What guards this configuration's gRPC links: its token, TLS, the bind rule.
    pub fn access(&self) -> super::tls::Access {
        super::tls::Access {
            token: self.token.clone(),
            tls: self.tls.as_ref().map(|h| h.0.clone()),
            allow_insecure_remote: self.allow_insecure_remote,
        }
    }

    /// The shared-memory links of this configuration.
    pub fn shm_links(&self, limits: crate::validate::Limits) -> super::shm::ShmLinks {
        let mut l = super::shm::ShmLinks::new(self.shm.clone(), limits);
        l.spin = self.spin();
        l.timeout = self.timeout();
        l.transitions_queue = self.transitions_queue;
        l
    }
}
