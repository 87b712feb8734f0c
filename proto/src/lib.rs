//! roam's wire protocol.
//!
//! The gRPC schema (`proto/roam.proto`) compiled to tonic/prost types at build time,
//! and the fixed-layout message types that iceoryx2 carries zero-copy between roles
//! on one host. Every message is validated on arrival by the role receiving it.
