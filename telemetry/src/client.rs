//! A minimal HTTP/1 GET client (hyper) for what roam fetches from its own
//! processes: `/healthz` polls of the supervisor and `/metrics` scrapes of the
//! orchestrator and the integration tests. One connection per request, a timeout
//! over the whole exchange, and a cap on the body size (a child is untrusted input).
//! `https://` URLs go over TLS with the process's context ([`crate::tls::set_http_client`]).

use std::time::Duration;

use http_body_util::{BodyExt, Empty, Limited};
use hyper::Uri;
use hyper::body::Bytes;
use hyper_util::rt::TokioIo;

use crate::auth::Token;
use crate::exposition::{ParseError, Sample, parse_exposition};

/// Largest body accepted (an exposition of roam's metrics is a few KiB).
pub const MAX_BODY_BYTES: usize = 16 << 20;

#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    #[error("{url}: not an http(s)://host:port/path URL")]
    BadUrl { url: String },
    #[error("{url}: no answer within {timeout:?}")]
    Timeout { url: String, timeout: Duration },
    #[error("{url}: {message}")]
    Http { url: String, message: String },
    #[error("{url}: answered HTTP {status}")]
    Status { url: String, status: u16 },
    #[error("{url}: {source}")]
    Parse { url: String, source: ParseError },
}

/// Status and body of one GET.
#[derive(Debug, Clone)]
pub struct HttpResponse {
    pub status: u16,
    pub body: String,
}

/// `GET url` with an optional bearer token, all within `timeout`.
pub async fn http_get(
    url: &str,
    token: Option<&Token>,
    timeout: Duration,
) -> Result<HttpResponse, ClientError> {
    match tokio::time::timeout(timeout, get_inner(url, token)).await {
        Ok(result) => result,
        Err(_) => Err(ClientError::Timeout { url: url.to_owned(), timeout }),
    }
}

async fn get_inner(url: &str, token: Option<&Token>) -> Result<HttpResponse, ClientError> {
    let bad_url = || ClientError::BadUrl { url: url.to_owned() };
    let http = |message: String| ClientError::Http { url: url.to_owned(), message };
    let uri: Uri = url.parse().map_err(|_| bad_url())?;
    let tls = match uri.scheme_str() {
        Some("http") => None,
        // `https://`: the process's TLS context (the run's CA), set once by its owner.
        Some("https") => Some(crate::tls::http_client().ok_or_else(|| {
            http("https:// URL, but this process has no TLS context (tls.metrics_tls)".into())
        })?),
        _ => return Err(bad_url()),
    };
    let host = uri.host().ok_or_else(bad_url)?.trim_start_matches('[').trim_end_matches(']');
    let port = uri.port_u16().unwrap_or(if tls.is_some() { 443 } else { 80 });
    let stream =
        tokio::net::TcpStream::connect((host, port)).await.map_err(|e| http(format!("connect: {e}")))?;
    let path = uri.path_and_query().map(|p| p.as_str()).unwrap_or("/");
    let authority = uri.authority().map(|a| a.as_str()).unwrap_or(host);
    let mut request = hyper::Request::get(path).header(hyper::header::HOST, authority);
    if let Some(t) = token {
        request = request.header(hyper::header::AUTHORIZATION, t.bearer_header());
    }
    let request = request.body(Empty::<Bytes>::new()).map_err(|e| http(format!("request: {e}")))?;
    let response = match tls {
        None => exchange(TokioIo::new(stream), request).await,
        Some(ctx) => {
            let connector = ctx.connector(crate::tls::ALPN_HTTP1);
            let s = ctx.connect(&connector, url, host, stream).await.map_err(|e| http(e.to_string()))?;
            exchange(TokioIo::new(s), request).await
        }
    }
    .map_err(http)?;
    let status = response.status().as_u16();
    let body = Limited::new(response.into_body(), MAX_BODY_BYTES)
        .collect()
        .await
        .map_err(|e| http(format!("body: {e}")))?
        .to_bytes();
    let body = String::from_utf8(body.to_vec()).map_err(|_| http("body is not UTF-8".into()))?;
    Ok(HttpResponse { status, body })
}

/// One HTTP/1 request on `io`.
async fn exchange<T>(
    io: TokioIo<T>,
    request: hyper::Request<Empty<Bytes>>,
) -> Result<hyper::Response<hyper::body::Incoming>, String>
where
    T: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin + Send + 'static,
{
    let (mut sender, connection) =
        hyper::client::conn::http1::handshake(io).await.map_err(|e| format!("handshake: {e}"))?;
    // The connection task ends when the response is read and `sender` dropped.
    tokio::spawn(async move {
        let _ = connection.await;
    });
    sender.send_request(request).await.map_err(|e| format!("request: {e}"))
}

/// Scrapes and parses a `/metrics` URL; a non-200 answer or a malformed exposition
/// is an error naming the URL.
pub async fn scrape(url: &str, token: Option<&Token>, timeout: Duration) -> Result<Vec<Sample>, ClientError> {
    let response = http_get(url, token, timeout).await?;
    if response.status != 200 {
        return Err(ClientError::Status { url: url.to_owned(), status: response.status });
    }
    parse_exposition(&response.body).map_err(|source| ClientError::Parse { url: url.to_owned(), source })
}
