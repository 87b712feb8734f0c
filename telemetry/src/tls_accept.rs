//! The server side of TLS on a listening socket: accepted TCP connections go through
//! their handshakes concurrently (one slow or hostile peer never stalls the others'
//! accepts), failures are counted by [`TlsContext::accept`], and the connections that
//! completed one come out of a channel — as a stream for tonic's
//! `serve_with_incoming` (the gRPC servers of `roam_proto`) or as an axum
//! [`Listener`] (the metrics server).

use std::net::SocketAddr;

use tokio::net::{TcpListener, TcpStream};
use tokio::sync::mpsc;
use tokio_rustls::TlsAcceptor;
use tokio_rustls::server::TlsStream;
use tokio_util::sync::CancellationToken;

use crate::tls::TlsContext;

/// Handshaken connections waiting for the server to take them.
const QUEUE: usize = 16;

/// A connection whose TLS handshake succeeded, with its peer's address.
pub type Accepted = (TlsStream<TcpStream>, SocketAddr);

/// The handshaken connections of `listener`, until `stop` (or the receiver is
/// dropped). Must be called inside a tokio runtime. `nodelay`: TCP_NODELAY on every
/// connection (gRPC's small answers must not wait for Nagle).
pub fn tls_incoming(
    listener: TcpListener,
    ctx: TlsContext,
    acceptor: TlsAcceptor,
    nodelay: bool,
    stop: CancellationToken,
) -> mpsc::Receiver<Accepted> {
    let (tx, rx) = mpsc::channel(QUEUE);
    tokio::spawn(async move {
        loop {
            let (tcp, peer) = tokio::select! {
                _ = stop.cancelled() => break,
                _ = tx.closed() => break,
                r = listener.accept() => match r {
                    Ok(a) => a,
                    Err(e) => {
                        // Out of descriptors and the like: wait, as axum and tonic do.
                        tracing::warn!("accepting a connection: {e}");
                        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
                        continue;
                    }
                },
            };
            let _ = tcp.set_nodelay(nodelay);
            let (ctx, acceptor, tx) = (ctx.clone(), acceptor.clone(), tx.clone());
            tokio::spawn(async move {
                if let Ok(s) = ctx.accept(&acceptor, tcp).await {
                    let _ = tx.send((s, peer)).await;
                }
            });
        }
    });
    rx
}

/// The handshaken connections as an axum [`Listener`].
pub struct TlsListener {
    rx: mpsc::Receiver<Accepted>,
    local: SocketAddr,
}

impl TlsListener {
    pub fn new(
        listener: TcpListener,
        ctx: TlsContext,
        acceptor: TlsAcceptor,
        stop: CancellationToken,
    ) -> Self {
        let local = listener.local_addr().unwrap_or_else(|_| SocketAddr::from(([0, 0, 0, 0], 0)));
        TlsListener { rx: tls_incoming(listener, ctx, acceptor, false, stop), local }
    }
}

impl axum::serve::Listener for TlsListener {
    type Io = TlsStream<TcpStream>;
    type Addr = SocketAddr;

    async fn accept(&mut self) -> (Self::Io, Self::Addr) {
        match self.rx.recv().await {
            Some(a) => a,
            // The accept loop ended (shutdown): nothing more comes; the server's
            // graceful shutdown is under way, so wait for it.
            None => std::future::pending().await,
        }
    }

    fn local_addr(&self) -> std::io::Result<Self::Addr> {
        Ok(self.local)
    }
}
