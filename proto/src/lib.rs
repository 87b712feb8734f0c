//! roam's wire protocol and transports.
//!
//! - [`pb`]: the gRPC schema (`proto/roam.proto`) compiled to prost messages and tonic
//!   services at build time by `protox` (no system `protoc`).
//! - [`validate`]: the checks every message passes on arrival, with stable reason
//!   labels for `roam_rejected_messages_total{reason}`.
//! - [`shm`]: the fixed-layout `#[repr(C)]` headers iceoryx2 carries zero-copy between
//!   roles on one host, service naming, and shared-memory cleanup.
//! - [`transport`]: the three flows (observations → actions, transitions, weights)
//!   behind synchronous client/server traits, over gRPC, iceoryx2 or in-process
//!   channels, chosen by [`transport::TransportConfig`].

/// The generated prost messages and tonic services of `roam.proto` (package `roam.v1`).
pub mod pb {
    tonic::include_proto!("roam.v1");
}

pub mod shm;
pub mod transport;
pub mod validate;

/// Re-exported so roles and tests share the exact versions.
pub use {iceoryx2, tonic, tonic_health};
