//! Shared bearer-token authentication on roam's gRPC links: the check of
//! `roam_telemetry::auth` (`authorization: Bearer <token>`, constant time), counted
//! here with the link's other rejections as `unauthenticated`. Servers wrap roam's own
//! services, never `grpc.health.v1.Health` (kubelet `grpc` probes send no token);
//! clients add the header to every call. Without a token both are pass-through, so
//! one code path serves authenticated and open runs alike.

use std::sync::Arc;

use roam_telemetry::Token;
use tonic::metadata::AsciiMetadataValue;
use tonic::service::Interceptor;
use tonic::{Request, Status};

use crate::validate::{RejectCounters, RejectReason, Rejection};

/// Server side: refuses a call without the token with `UNAUTHENTICATED`.
#[derive(Clone)]
pub struct RequireToken {
    token: Option<Token>,
    counters: Arc<RejectCounters>,
}

impl RequireToken {
    pub fn new(token: Option<Token>, counters: Arc<RejectCounters>) -> Self {
        RequireToken { token, counters }
    }
}

impl Interceptor for RequireToken {
    fn call(&mut self, request: Request<()>) -> Result<Request<()>, Status> {
        let Some(token) = &self.token else { return Ok(request) };
        if request.metadata().get("authorization").is_some_and(|v| token.check_header(v.as_bytes())) {
            return Ok(request);
        }
        let why = "missing or wrong bearer token (authorization: Bearer <the run's token>)";
        self.counters.reject(Rejection::new(RejectReason::Unauthenticated, why));
        Err(Status::unauthenticated(why))
    }
}

/// Client side: adds `authorization: Bearer <token>` to every call.
#[derive(Clone, Default)]
pub struct SendToken(Option<AsciiMetadataValue>);

impl SendToken {
    pub fn new(token: Option<&Token>) -> Self {
        // `Token::parse` admits only visible ASCII: always a valid header value.
        SendToken(token.map(|t| t.bearer_header().parse().expect("a token is visible ASCII")))
    }
}

impl Interceptor for SendToken {
    fn call(&mut self, mut request: Request<()>) -> Result<Request<()>, Status> {
        if let Some(h) = &self.0 {
            request.metadata_mut().insert("authorization", h.clone());
        }
        Ok(request)
    }
}
