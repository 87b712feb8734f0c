//! roam's wire protocol.
//!
//! The gRPC schema (`proto/roam.proto`) compiled to tonic/prost types at build time,
//! and the fixed-layout message types that iceoryx2 carries zero-copy between roles
//! on one host. Every message is validated on arrival by the role receiving it.

/// The generated prost messages and tonic services of `roam.proto` (package `roam.v1`).
pub mod pb {
    tonic::include_proto!("roam.v1");
}

pub mod shm;
pub mod transport;
pub mod validate;

/// Re-exported so roles and tests share the exact versions.
pub use {iceoryx2, tonic, tonic_health};
