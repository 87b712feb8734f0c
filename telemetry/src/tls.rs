//! TLS for every roam link that may leave a host: the rustls server and client
//! configurations built from PEM files (the `[tls]` section's `cert_file`, `key_file`,
//! `ca_file`), the handshake on an accepted or dialled TCP stream, and why a handshake
//! failed, counted as `roam_tls_handshake_failures_total{reason}`.
//!
//! One [`TlsContext`] per process serves both sides: the gRPC servers and clients of
//! `roam_proto` (ALPN `h2`) and the metrics server and HTTP client of this crate
//! (ALPN `http/1.1`). rustls runs on the `ring` provider only (no aws-lc, nothing that
//! needs cmake to build), with its safe default protocol versions (TLS 1.2 and 1.3).
//!
//! Peers are verified against `ca_file` alone (no system roots: a roam run trusts its
//! own CA); a server demands a client certificate signed by it when
//! `require_client_cert` (mTLS). The failure reasons ([`FailureReason`]) are the same
//! on both sides: a client that rejects the server's certificate sends an alert that
//! names the problem, and the server counts that alert under the same label.

use std::io;
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};
use std::time::Duration;

use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::registry::Registry;
use tokio::net::TcpStream;
use tokio_rustls::rustls::pki_types::pem::PemObject;
use tokio_rustls::rustls::pki_types::{CertificateDer, PrivateKeyDer, ServerName};
use tokio_rustls::rustls::{self, AlertDescription, CertificateError, RootCertStore};
use tokio_rustls::{TlsAcceptor, TlsConnector, client, server};

/// ALPN of gRPC (HTTP/2).
pub const ALPN_H2: &[u8] = b"h2";
/// ALPN of the metrics server (HTTP/1.1).
pub const ALPN_HTTP1: &[u8] = b"http/1.1";

/// Longest a server waits for a peer's handshake; a peer that opens a connection and
/// says nothing must not hold a task forever.
pub const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(10);

#[derive(Debug, thiserror::Error)]
pub enum TlsError {
    #[error("tls.{key} = {path}: {detail}")]
    File { key: &'static str, path: PathBuf, detail: String },
    #[error("tls: {0}")]
    Setup(String),
    /// A handshake failed; `hint` says what to change.
    #[error("TLS handshake with {peer} failed ({reason}): {detail}; {hint}", reason = reason.as_str(), hint = reason.hint())]
    Handshake { peer: String, reason: FailureReason, detail: String },
}

/// Why a handshake failed: the label of `roam_tls_handshake_failures_total`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FailureReason {
    /// The certificate does not name the host the client dialled (`tls.server_name`).
    WrongName,
    /// A certificate is past its `not_after` (or before its `not_before`).
    Expired,
    /// A certificate is not signed by a CA in `tls.ca_file`.
    UnknownCa,
    /// The server demands a client certificate (mTLS) and none came.
    NoClientCert,
    /// Another certificate problem (bad signature, wrong purpose, bad encoding).
    BadCertificate,
    /// The peer does not speak TLS (a plaintext client or server).
    NotTls,
    /// The peer opened a connection and did not finish the handshake in time.
    Timeout,
    /// Anything else (protocol versions, ciphers, I/O).
    Other,
}

impl FailureReason {
    pub const ALL: [FailureReason; 8] = [
        Self::WrongName,
        Self::Expired,
        Self::UnknownCa,
        Self::NoClientCert,
        Self::BadCertificate,
        Self::NotTls,
        Self::Timeout,
        Self::Other,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Self::WrongName => "wrong_name",
            Self::Expired => "expired",
            Self::UnknownCa => "unknown_ca",
            Self::NoClientCert => "no_client_cert",
            Self::BadCertificate => "bad_certificate",
            Self::NotTls => "not_tls",
            Self::Timeout => "timeout",
            Self::Other => "other",
        }
    }

    /// What to change, for the error a client reports.
    pub fn hint(self) -> &'static str {
        match self {
            Self::WrongName => {
                "the server's certificate does not name the address dialled: set tls.server_name to a name in it, or reissue it for this host"
            }
            Self::Expired => "a certificate is expired or not yet valid: renew it (and check the clocks)",
            Self::UnknownCa => {
                "the certificate is not signed by a CA in tls.ca_file: use the run's CA on both sides"
            }
            Self::NoClientCert => {
                "the server requires a client certificate (tls.require_client_cert): set tls.cert_file and tls.key_file"
            }
            Self::BadCertificate => {
                "the peer's certificate was refused: check it was issued by the run's CA for this use"
            }
            Self::NotTls => "the peer does not speak TLS: set tls.enabled the same on both sides",
            Self::Timeout => "the peer did not finish the handshake in time",
            Self::Other => "check that both sides run roam with the same [tls] settings",
        }
    }

    /// The reason a rustls error stands for, on either side of the handshake.
    pub fn of(e: &rustls::Error) -> Self {
        use rustls::Error as E;
        match e {
            E::InvalidCertificate(c) => Self::of_certificate(c),
            E::NoCertificatesPresented => Self::NoClientCert,
            E::AlertReceived(a) => Self::of_alert(*a),
            E::InvalidMessage(_)
            | E::InappropriateMessage { .. }
            | E::InappropriateHandshakeMessage { .. } => Self::NotTls,
            _ => Self::Other,
        }
    }

    fn of_certificate(c: &CertificateError) -> Self {
        match c {
            CertificateError::NotValidForName | CertificateError::NotValidForNameContext { .. } => {
                Self::WrongName
            }
            CertificateError::Expired
            | CertificateError::ExpiredContext { .. }
            | CertificateError::NotValidYet
            | CertificateError::NotValidYetContext { .. } => Self::Expired,
            CertificateError::UnknownIssuer => Self::UnknownCa,
            _ => Self::BadCertificate,
        }
    }

    /// The alert a peer sends when it rejects our certificate (rustls's mapping from
    /// its certificate errors); `bad_certificate` also stands for a wrong name.
    fn of_alert(a: AlertDescription) -> Self {
        match a {
            AlertDescription::UnknownCA => Self::UnknownCa,
            AlertDescription::CertificateExpired => Self::Expired,
            AlertDescription::CertificateRequired => Self::NoClientCert,
            AlertDescription::BadCertificate
            | AlertDescription::UnsupportedCertificate
            | AlertDescription::CertificateUnknown => Self::BadCertificate,
            _ => Self::Other,
        }
    }

    /// The reason of an I/O error from a tokio-rustls handshake (which wraps the
    /// rustls error); `None` for a peer that closed before saying anything (a port
    /// probe, not a failed handshake).
    pub fn of_io(e: &io::Error) -> Option<Self> {
        if let Some(r) = e.get_ref().and_then(|i| i.downcast_ref::<rustls::Error>()) {
            return Some(Self::of(r));
        }
        match e.kind() {
            io::ErrorKind::UnexpectedEof | io::ErrorKind::ConnectionReset => None,
            io::ErrorKind::InvalidData => Some(Self::NotTls),
            _ => Some(Self::Other),
        }
    }
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct ReasonLabel {
    reason: String,
}

/// `roam_tls_handshake_failures_total{reason}`: TLS handshakes that failed, on the
/// server side (this process refused a peer, or a peer refused its certificate) and
/// the client side (this process refused the server's certificate).
#[derive(Clone, Debug, Default)]
pub struct TlsFailures {
    family: Family<ReasonLabel, Counter>,
}

impl TlsFailures {
    /// Registers the family in `registry` (a clone shares the counts).
    pub fn register(&self, registry: &mut Registry) {
        registry.register(
            "roam_tls_handshake_failures",
            "TLS handshakes that failed, by reason",
            self.family.clone(),
        );
    }

    pub fn inc(&self, reason: FailureReason) {
        self.family.get_or_create(&ReasonLabel { reason: reason.as_str().into() }).inc();
    }

    pub fn get(&self, reason: FailureReason) -> u64 {
        self.family.get(&ReasonLabel { reason: reason.as_str().into() }).map_or(0, |c| c.get())
    }

    pub fn total(&self) -> u64 {
        FailureReason::ALL.iter().map(|&r| self.get(r)).sum()
    }
}

/// The files a [`TlsContext`] is built from (the `[tls]` keys).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TlsFiles {
    /// Certificate chain this process presents ("" = none: a client without mTLS).
    pub cert_file: PathBuf,
    pub key_file: PathBuf,
    /// CA bundle peers are verified against.
    pub ca_file: PathBuf,
    /// Name clients verify in the server certificate ("" = the host dialled).
    pub server_name: String,
    pub require_client_cert: bool,
}

/// The ring provider. rustls 0.23.48 deprecated it for lacking post-quantum key
/// exchange (which only its aws-lc provider has); aws-lc needs cmake to build, which
/// roam does not require, so ring it is (X25519 / P-256 / P-384 key exchange).
#[allow(deprecated)]
fn provider() -> Arc<rustls::crypto::CryptoProvider> {
    Arc::new(rustls::crypto::ring::default_provider())
}

fn read_certs(key: &'static str, path: &Path) -> Result<Vec<CertificateDer<'static>>, TlsError> {
    let err = |detail: String| TlsError::File { key, path: path.to_owned(), detail };
    let certs = CertificateDer::pem_file_iter(path)
        .map_err(|e| err(format!("cannot read PEM certificates: {e}")))?
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| err(format!("not a PEM certificate: {e}")))?;
    if certs.is_empty() {
        return Err(err("holds no PEM certificate (-----BEGIN CERTIFICATE-----)".into()));
    }
    Ok(certs)
}

fn read_key(path: &Path) -> Result<PrivateKeyDer<'static>, TlsError> {
    PrivateKeyDer::from_pem_file(path).map_err(|e| TlsError::File {
        key: "key_file",
        path: path.to_owned(),
        detail: format!("no usable PEM private key: {e}"),
    })
}

fn roots(ca_file: &Path) -> Result<Arc<RootCertStore>, TlsError> {
    let mut store = RootCertStore::empty();
    for c in read_certs("ca_file", ca_file)? {
        store.add(c).map_err(|e| TlsError::File {
            key: "ca_file",
            path: ca_file.to_owned(),
            detail: format!("not a usable CA certificate: {e}"),
        })?;
    }
    Ok(Arc::new(store))
}

/// The identity (chain and key) this process presents, if `cert_file` is set.
type Identity = (Vec<CertificateDer<'static>>, PrivateKeyDer<'static>);

fn identity(files: &TlsFiles) -> Result<Option<Identity>, TlsError> {
    match (files.cert_file.as_os_str().is_empty(), files.key_file.as_os_str().is_empty()) {
        (true, true) => Ok(None),
        (false, false) => Ok(Some((read_certs("cert_file", &files.cert_file)?, read_key(&files.key_file)?))),
        _ => Err(TlsError::Setup("cert_file and key_file must be set together".into())),
    }
}

fn server_config(
    files: &TlsFiles,
    roots: &Arc<RootCertStore>,
) -> Result<Option<rustls::ServerConfig>, TlsError> {
    let Some((certs, key)) = identity(files)? else { return Ok(None) };
    let b = rustls::ServerConfig::builder_with_provider(provider())
        .with_safe_default_protocol_versions()
        .map_err(|e| TlsError::Setup(e.to_string()))?;
    let b = if files.require_client_cert {
        let v = rustls::server::WebPkiClientVerifier::builder_with_provider(roots.clone(), provider())
            .build()
            .map_err(|e| TlsError::Setup(format!("client certificate verifier: {e}")))?;
        b.with_client_cert_verifier(v)
    } else {
        b.with_no_client_auth()
    };
    let cfg = b.with_single_cert(certs, key).map_err(|e| TlsError::File {
        key: "cert_file",
        path: files.cert_file.clone(),
        detail: format!("certificate and key_file do not make a usable identity: {e}"),
    })?;
    Ok(Some(cfg))
}

fn client_config(files: &TlsFiles, roots: Arc<RootCertStore>) -> Result<rustls::ClientConfig, TlsError> {
    let b = rustls::ClientConfig::builder_with_provider(provider())
        .with_safe_default_protocol_versions()
        .map_err(|e| TlsError::Setup(e.to_string()))?
        .with_root_certificates(roots);
    match identity(files)? {
        Some((certs, key)) => b.with_client_auth_cert(certs, key).map_err(|e| TlsError::File {
            key: "cert_file",
            path: files.cert_file.clone(),
            detail: format!("certificate and key_file do not make a usable client identity: {e}"),
        }),
        None => Ok(b.with_no_client_auth()),
    }
}

fn with_alpn<C: Clone>(cfg: &C, set: impl FnOnce(&mut C)) -> Arc<C> {
    let mut c = cfg.clone();
    set(&mut c);
    Arc::new(c)
}

/// Everything a process needs to speak TLS on its links, built once from the files.
#[derive(Clone)]
pub struct TlsContext {
    server: Option<rustls::ServerConfig>,
    client: rustls::ClientConfig,
    server_name: Option<String>,
    failures: TlsFailures,
}

impl std::fmt::Debug for TlsContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TlsContext")
            .field("server", &self.server.is_some())
            .field("server_name", &self.server_name)
            .finish_non_exhaustive()
    }
}

impl TlsContext {
    /// Reads and checks the files; every failure names the key and the file.
    pub fn load(files: &TlsFiles, failures: TlsFailures) -> Result<Self, TlsError> {
        let roots = roots(&files.ca_file)?;
        let server = server_config(files, &roots)?;
        let client = client_config(files, roots)?;
        let server_name = (!files.server_name.is_empty()).then(|| files.server_name.clone());
        Ok(TlsContext { server, client, server_name, failures })
    }

    pub fn failures(&self) -> &TlsFailures {
        &self.failures
    }

    /// The acceptor of a server speaking `alpn`; an error when no certificate is set.
    pub fn acceptor(&self, alpn: &[u8]) -> Result<TlsAcceptor, TlsError> {
        let cfg = self.server.as_ref().ok_or_else(|| {
            TlsError::Setup(
                "tls.cert_file and tls.key_file are empty: a TLS server needs its certificate".into(),
            )
        })?;
        Ok(TlsAcceptor::from(with_alpn(cfg, |c| c.alpn_protocols = vec![alpn.to_vec()])))
    }

    /// The connector of a client speaking `alpn`.
    pub fn connector(&self, alpn: &[u8]) -> TlsConnector {
        TlsConnector::from(with_alpn(&self.client, |c| c.alpn_protocols = vec![alpn.to_vec()]))
    }

    /// The name verified in the certificate of the server at `host`: `tls.server_name`,
    /// else `host` itself (a DNS name or an IP address).
    pub fn server_name(&self, host: &str) -> Result<ServerName<'static>, TlsError> {
        let name = self.server_name.as_deref().unwrap_or(host).trim_start_matches('[').trim_end_matches(']');
        ServerName::try_from(name.to_owned())
            .map_err(|e| TlsError::Setup(format!("{name:?} is not a DNS name or IP address to verify: {e}")))
    }

    /// The server side of one handshake; a failure is counted (a peer that closed
    /// before a byte, e.g. a port probe, is not) and returned.
    pub async fn accept(
        &self,
        acceptor: &TlsAcceptor,
        tcp: TcpStream,
    ) -> Result<server::TlsStream<TcpStream>, io::Error> {
        let r = match tokio::time::timeout(HANDSHAKE_TIMEOUT, acceptor.accept(tcp)).await {
            Ok(r) => r,
            Err(_) => {
                self.failures.inc(FailureReason::Timeout);
                return Err(io::Error::new(io::ErrorKind::TimedOut, "TLS handshake timed out"));
            }
        };
        if let Err(e) = &r
            && let Some(reason) = FailureReason::of_io(e)
        {
            self.failures.inc(reason);
            tracing::debug!(reason = reason.as_str(), "TLS handshake refused: {e}");
        }
        r
    }

    /// The client side of one handshake with `peer` at `host`; a failure is counted and
    /// returned naming its reason and what to change.
    pub async fn connect(
        &self,
        connector: &TlsConnector,
        peer: &str,
        host: &str,
        tcp: TcpStream,
    ) -> Result<client::TlsStream<TcpStream>, TlsError> {
        let name = self.server_name(host)?;
        connector.connect(name, tcp).await.map_err(|e| {
            let reason = FailureReason::of_io(&e).unwrap_or(FailureReason::NotTls);
            self.failures.inc(reason);
            TlsError::Handshake { peer: peer.to_owned(), reason, detail: e.to_string() }
        })
    }
}

static CLIENT: OnceLock<TlsContext> = OnceLock::new();

/// Sets the context the HTTP client ([`crate::client`]) uses for `https://` URLs: one
/// per process, as every scrape and probe of a run trusts the same CA. Later calls
/// keep the first.
pub fn set_http_client(ctx: TlsContext) {
    let _ = CLIENT.set(ctx);
}

/// The context for `https://` URLs, if set.
pub fn http_client() -> Option<&'static TlsContext> {
    CLIENT.get()
}
