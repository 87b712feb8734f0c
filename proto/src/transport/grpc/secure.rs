//! TLS on the gRPC links: a server serves its router on plain TCP or on the
//! connections that completed a TLS handshake (`roam_telemetry::tls_accept`, which
//! counts the failed ones); a client dials through its own connector that does the
//! handshake, so a refused certificate comes back as [`TransportError::Unauthenticated`]
//! naming the reason instead of a bare "transport error".
//!
//! tonic's own TLS (`ServerTlsConfig`, `ClientTlsConfig`) would do the handshakes
//! where roam cannot see them fail; running them here keeps one rustls configuration
//! (`roam_telemetry::TlsContext`) for gRPC and the metrics server, and one counter.

use std::sync::Arc;

use futures::StreamExt;
use hyper_util::rt::TokioIo;
use roam_telemetry::TlsContext;
use roam_telemetry::tls::{ALPN_H2, TlsError};
use roam_telemetry::tls_accept::tls_incoming;
use tokio::net::{TcpListener, TcpStream};
use tokio_rustls::TlsAcceptor;
use tokio_stream::wrappers::ReceiverStream;
use tonic::transport::server::Router;

use super::incoming;
use crate::transport::{CancellationToken, TransportError};

/// How a server listens: the context and its acceptor when TLS is on.
pub(crate) type ServerTls = Option<(Arc<TlsContext>, TlsAcceptor)>;

/// The acceptor of `tls` (an error when TLS is on and no certificate is set).
pub(crate) fn server_tls(tls: Option<&Arc<TlsContext>>) -> Result<ServerTls, TransportError> {
    match tls {
        None => Ok(None),
        Some(ctx) => {
            let acceptor = ctx.acceptor(ALPN_H2).map_err(|e| TransportError::Config(e.to_string()))?;
            Ok(Some((ctx.clone(), acceptor)))
        }
    }
}

/// Serves `router` on `listener` until `stop`, over TLS when `tls` says so.
pub(crate) async fn serve(
    router: Router,
    listener: TcpListener,
    tls: ServerTls,
    stop: CancellationToken,
) -> Result<(), tonic::transport::Error> {
    match tls {
        None => router.serve_with_incoming_shutdown(incoming(listener), stop.cancelled()).await,
        Some((ctx, acceptor)) => {
            let rx = tls_incoming(listener, (*ctx).clone(), acceptor, true, stop.clone());
            let conns = ReceiverStream::new(rx).map(|(s, _)| Ok::<_, std::io::Error>(s));
            router.serve_with_incoming_shutdown(conns, stop.cancelled()).await
        }
    }
}

/// Dials `uri`'s host and port and completes a TLS handshake with it as `peer`.
async fn dial(
    ctx: Arc<TlsContext>,
    peer: String,
    uri: tonic::codegen::http::Uri,
) -> Result<TokioIo<tokio_rustls::client::TlsStream<TcpStream>>, tonic::codegen::StdError> {
    let host = uri.host().ok_or_else(|| format!("{uri}: no host"))?;
    let host = host.trim_start_matches('[').trim_end_matches(']').to_owned();
    let port = uri.port_u16().ok_or_else(|| format!("{uri}: no port"))?;
    let tcp = TcpStream::connect((host.as_str(), port)).await?;
    tcp.set_nodelay(true)?;
    let connector = ctx.connector(ALPN_H2);
    Ok(TokioIo::new(ctx.connect(&connector, &peer, &host, tcp).await?))
}

/// Connects `endpoint` to `peer`, over TLS when `tls` is set.
pub(crate) async fn connect(
    endpoint: tonic::transport::Endpoint,
    peer: &str,
    tls: Option<&Arc<TlsContext>>,
) -> Result<tonic::transport::Channel, TransportError> {
    let Some(ctx) = tls else {
        return endpoint.connect().await.map_err(|e| super::connect_error(peer, e));
    };
    let (ctx, p) = (ctx.clone(), peer.to_owned());
    let connector = tower::service_fn(move |uri| dial(ctx.clone(), p.clone(), uri));
    endpoint.connect_with_connector(connector).await.map_err(|e| match handshake_error(&e) {
        Some(tls) => TransportError::Unauthenticated { peer: peer.into(), detail: tls.to_string() },
        None => super::connect_error(peer, e),
    })
}

/// The failed handshake somewhere in `e`'s chain of causes, if that is why it failed.
fn handshake_error<'a>(e: &'a (dyn std::error::Error + 'static)) -> Option<&'a TlsError> {
    let mut cur = Some(e);
    while let Some(err) = cur {
        if let Some(t @ TlsError::Handshake { .. }) = err.downcast_ref::<TlsError>() {
            return Some(t);
        }
        cur = err.source();
    }
    None
}
