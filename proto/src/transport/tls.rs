//! The `[tls]` section: TLS on every gRPC link (and, with `metrics_tls`, on
//! `/metrics` `/status` `/healthz`), its checks ([`Validate`]), the process's
//! [`TlsContext`] built from its files, and the rule that a data port on a
//! non-loopback address needs TLS and a token ([`Access::check_bind`]).
//!
//! This is the one place a role's TLS settings are turned into what its links use:
//! `TlsConfig::context` reads the files once, [`Access`] carries the context with the
//! run's token and `allow_insecure_remote` to the gRPC servers and clients
//! ([`super::grpc`]), which do the handshakes through `roam_telemetry::tls`.

use std::net::IpAddr;
use std::path::PathBuf;
use std::sync::Arc;

use roam_config_core::check::ensure;
use roam_config_core::{ConfigError, KeyPath, Validate};
use roam_telemetry::{TlsContext, TlsFailures, TlsFiles, Token};

use super::TransportError;

/// `[tls]` (see `config/default.toml` for every key).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TlsConfig {
    /// TLS on every gRPC link (both sides of each).
    pub enabled: bool,
    /// PEM certificate chain this role presents (servers; clients for mTLS).
    pub cert_file: String,
    /// PEM private key of `cert_file`.
    pub key_file: String,
    /// PEM CA bundle peers are verified against.
    pub ca_file: String,
    /// Name clients verify in the server certificate ("" = the host of the address).
    pub server_name: String,
    /// Servers demand a client certificate signed by `ca_file` (mTLS).
    pub require_client_cert: bool,
    /// `/metrics`, `/status`, `/healthz` over TLS with the same certificate.
    pub metrics_tls: bool,
    /// `up` creates a throwaway run CA and certificates in `<run>/tls/` and points
    /// every child at them (implies `enabled`).
    pub generate: bool,
    /// Allow a data port on a non-loopback address without TLS and a token.
    pub allow_insecure_remote: bool,
}

impl Validate for TlsConfig {
    fn validate(&self, at: &KeyPath) -> Result<(), ConfigError> {
        let on = self.enabled || self.generate;
        let files = !self.generate;
        ensure(
            !(on && files && self.ca_file.is_empty()),
            at,
            "ca_file",
            format!("{:?}", self.ca_file),
            "a PEM CA bundle when tls.enabled (or tls.generate = true under `up`)",
        )?;
        // Under `generate`, `up` writes the three files and sets them itself.
        ensure(
            !files || self.cert_file.is_empty() == self.key_file.is_empty(),
            at,
            "key_file",
            format!("{:?} (cert_file = {:?})", self.key_file, self.cert_file),
            "set together with tls.cert_file (both or neither)",
        )?;
        for (key, set) in
            [("require_client_cert", self.require_client_cert), ("metrics_tls", self.metrics_tls)]
        {
            ensure(!set || on, at, key, "true", "only with tls.enabled = true (or tls.generate = true)")?;
        }
        let name_ok = self.server_name.is_empty() || rustls_name_ok(&self.server_name);
        ensure(
            name_ok,
            at,
            "server_name",
            format!("{:?}", self.server_name),
            "\"\" or a DNS name or IP address",
        )
    }
}

fn rustls_name_ok(name: &str) -> bool {
    tokio_rustls::rustls::pki_types::ServerName::try_from(name.to_owned()).is_ok()
}

impl TlsConfig {
    /// Whether TLS is on (`enabled`, or `generate`, which `up` turns into files).
    pub fn on(&self) -> bool {
        self.enabled || self.generate
    }

    /// The files as `roam_telemetry` reads them.
    pub fn files(&self) -> TlsFiles {
        TlsFiles {
            cert_file: PathBuf::from(&self.cert_file),
            key_file: PathBuf::from(&self.key_file),
            ca_file: PathBuf::from(&self.ca_file),
            server_name: self.server_name.clone(),
            require_client_cert: self.require_client_cert,
        }
    }

    /// The process's TLS context when TLS is on (`None` otherwise), failures counted in
    /// `failures`; an error names the key and the file.
    pub fn context(&self, failures: TlsFailures) -> Result<Option<TlsContext>, ConfigError> {
        if !self.on() {
            return Ok(None);
        }
        let at = KeyPath::new("tls");
        if self.ca_file.is_empty() {
            let at = at.join("ca_file");
            let allowed = "tls.generate is done by `up`; a role started on its own needs tls.ca_file (and cert_file, key_file)";
            return Err(ConfigError::invalid(at, "\"\"", allowed));
        }
        TlsContext::load(&self.files(), failures)
            .map(Some)
            .map_err(|e| ConfigError::invalid(at, e.to_string(), "readable PEM files of one CA"))
    }
}

/// A process's TLS context in a configuration struct: equal when it is the same one.
#[derive(Debug, Clone)]
pub struct TlsHandle(pub Arc<TlsContext>);

impl PartialEq for TlsHandle {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

/// What guards a role's gRPC links: the run's token, TLS, and whether a data port may
/// be bound on a non-loopback address without them.
#[derive(Debug, Clone, Default)]
pub struct Access {
    pub token: Option<Token>,
    pub tls: Option<Arc<TlsContext>>,
    pub allow_insecure_remote: bool,
}

impl Access {
    /// A token only (plain TCP), for loopback links and tests.
    pub fn token(token: Option<Token>) -> Self {
        Access { token, ..Access::default() }
    }

    /// Refuses to listen on `addr` (the key `key`) outside loopback unless TLS and a
    /// token guard it or `allow_insecure_remote` says so; the error says how.
    pub fn check_bind(&self, key: &str, addr: &str) -> Result<(), TransportError> {
        if self.allow_insecure_remote || is_loopback(addr) || (self.tls.is_some() && self.token.is_some()) {
            return Ok(());
        }
        let missing = match (self.tls.is_some(), self.token.is_some()) {
            (false, false) => "without TLS and without a token",
            (false, true) => "without TLS",
            _ => "without a token",
        };
        Err(TransportError::Config(format!(
            "{key} = {addr:?} listens beyond this host {missing}: anyone on the network could join or read the run. \
             Enable both: tls.enabled = true with tls.cert_file, tls.key_file, tls.ca_file (or tls.generate = true \
             under `up`) and the run's token in ROAM_TOKEN or a file named by ROAM_TOKEN_FILE ([auth]); \
             or bind a loopback address; or accept the risk with --insecure (tls.allow_insecure_remote = true)"
        )))
    }
}

/// Whether `addr` (`host:port`) names this host only: a loopback IP or `localhost`.
pub fn is_loopback(addr: &str) -> bool {
    let host = match addr.rsplit_once(':') {
        Some((h, _)) => h,
        None => addr,
    };
    let host = host.trim_start_matches('[').trim_end_matches(']');
    host.eq_ignore_ascii_case("localhost") || host.parse::<IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loopback_addresses() {
        for a in ["127.0.0.1:1", "127.3.2.1:0", "[::1]:5", "localhost:9", "LOCALHOST:9"] {
            assert!(is_loopback(a), "{a}");
        }
        for a in ["0.0.0.0:1", "[::]:5", "10.0.0.1:5", "learner:9462", "192.168.1.2:0"] {
            assert!(!is_loopback(a), "{a}");
        }
    }

    #[test]
    fn validation_names_the_key() {
        let at = KeyPath::new("tls");
        let c = TlsConfig { enabled: true, ..TlsConfig::default() };
        assert!(c.validate(&at).unwrap_err().to_string().contains("tls.ca_file"));
        let c = TlsConfig { generate: true, ..TlsConfig::default() };
        c.validate(&at).unwrap();
        let c =
            TlsConfig { enabled: true, ca_file: "ca".into(), cert_file: "c".into(), ..TlsConfig::default() };
        assert!(c.validate(&at).unwrap_err().to_string().contains("tls.key_file"));
        let c = TlsConfig { metrics_tls: true, ..TlsConfig::default() };
        assert!(c.validate(&at).unwrap_err().to_string().contains("tls.metrics_tls"));
        let c = TlsConfig { generate: true, server_name: "bad name".into(), ..TlsConfig::default() };
        assert!(c.validate(&at).unwrap_err().to_string().contains("tls.server_name"));
    }

    #[test]
    fn remote_bind_needs_tls_and_token_or_insecure() {
        let open = Access::default();
        open.check_bind("transport.learner_addr", "127.0.0.1:0").unwrap();
        let e = open.check_bind("transport.learner_addr", "0.0.0.0:9462").unwrap_err().to_string();
        for want in ["transport.learner_addr", "0.0.0.0:9462", "tls.enabled", "ROAM_TOKEN", "--insecure"] {
            assert!(e.contains(want), "{want} missing in {e}");
        }
        let token = Some(Token::parse("t0ken", "test").unwrap());
        let e = Access::token(token).check_bind("k", "0.0.0.0:1").unwrap_err().to_string();
        assert!(e.contains("without TLS:"), "{e}");
        Access { allow_insecure_remote: true, ..Access::default() }.check_bind("k", "0.0.0.0:1").unwrap();
    }
}
