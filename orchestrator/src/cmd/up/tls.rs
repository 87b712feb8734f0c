//! `up`'s part of `[tls]`: with `tls.generate` it creates the run's throwaway CA and
//! certificates in `<run>/tls/` and points the configuration every child reads at
//! them (the servers, learner and inference, present `server.pem`; actors are given
//! `client.pem` on their command line). With `tls.metrics_tls` it serves its own
//! `/metrics` `/status` over TLS and scrapes and probes its children over `https://`
//! with the run's CA (and, for mTLS, the client certificate).

use std::net::IpAddr;
use std::sync::Arc;

use anyhow::{Context, Result};
use roam_config::Config;
use roam_proto::transport::tls_generate::run_certificates;
use roam_proto::transport::{Access, Link, TransportKind};
use roam_run::RunDir;
use roam_telemetry::{TlsContext, TlsFailures, TlsFiles, Token};

/// What `up` itself uses of `[tls]`.
pub(super) struct UpTls {
    /// `--set` arguments that give actors the client certificate (generated runs).
    pub actor_sets: Vec<String>,
    /// The context of `up`'s own metrics server (`tls.metrics_tls`).
    pub server: Option<TlsContext>,
}

/// The host part of `host:port`, when clients dial it by that name (not `0.0.0.0`).
fn dialled_host(addr: &str) -> Option<String> {
    let host = addr.rsplit_once(':')?.0.trim_start_matches('[').trim_end_matches(']');
    match host.parse::<IpAddr>() {
        Ok(ip) if ip.is_unspecified() => None,
        _ => Some(host.to_owned()),
    }
}

/// Creates `<run>/tls/` and sets the file keys of `cfg.tls` to it.
fn generate(cfg: &mut Config, run_dir: &RunDir) -> Result<()> {
    let hosts: Vec<String> = [&cfg.transport.learner_addr, &cfg.transport.inference_addr]
        .into_iter()
        .filter_map(|a| dialled_host(a))
        .collect();
    let run = run_dir.path().file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let c = run_certificates(&run, &hosts).map_err(anyhow::Error::msg).context("tls.generate")?;
    let files = [
        ("ca.pem", c.ca_pem.as_str()),
        ("server.pem", c.server_pem.as_str()),
        ("server-key.pem", c.server_key_pem.as_str()),
        ("client.pem", c.client_pem.as_str()),
        ("client-key.pem", c.client_key_pem.as_str()),
    ];
    let dir = run_dir.write_tls_files(&files).context("tls.generate")?;
    let dir = dir.canonicalize().unwrap_or(dir);
    let path = |name: &str| dir.join(name).display().to_string();
    cfg.tls.enabled = true;
    cfg.tls.ca_file = path("ca.pem");
    cfg.tls.cert_file = path("server.pem");
    cfg.tls.key_file = path("server-key.pem");
    tracing::info!("tls.generate: run CA and certificates in {}", dir.display());
    Ok(())
}

fn load(files: &TlsFiles) -> Result<TlsContext> {
    TlsContext::load(files, TlsFailures::default()).context("[tls]")
}

/// Refuses up front what the learner and inference would refuse at their bind: a gRPC
/// data port beyond loopback without TLS and the token (unless `--insecure`).
fn check_binds(cfg: &Config, token: Option<&Token>) -> Result<()> {
    let access = Access {
        token: token.cloned(),
        tls: if cfg.tls.on() { Some(Arc::new(load(&cfg.tls.files())?)) } else { None },
        allow_insecure_remote: cfg.tls.allow_insecure_remote,
    };
    let t = &cfg.transport;
    if t.kind_for(Link::Transitions) == TransportKind::Grpc
        || t.kind_for(Link::Weights) == TransportKind::Grpc
    {
        access.check_bind("transport.learner_addr", &t.learner_addr)?;
    }
    if t.kind_for(Link::Act) == TransportKind::Grpc {
        access.check_bind("transport.inference_addr", &t.inference_addr)?;
    }
    Ok(())
}

/// Prepares `[tls]` before the configuration is written for the children.
pub(super) fn prepare(cfg: &mut Config, run_dir: &RunDir, token: Option<&Token>) -> Result<UpTls> {
    if cfg.tls.generate {
        generate(cfg, run_dir)?;
    }
    check_binds(cfg, token)?;
    let mut up = UpTls { actor_sets: vec![], server: None };
    if !cfg.tls.on() {
        return Ok(up);
    }
    let mut client = cfg.tls.files();
    if cfg.tls.generate {
        let dir = run_dir.tls_dir();
        let file = |name: &str| dir.join(name).canonicalize().unwrap_or_else(|_| dir.join(name));
        client.cert_file = file("client.pem");
        client.key_file = file("client-key.pem");
        for (key, p) in [("cert_file", &client.cert_file), ("key_file", &client.key_file)] {
            up.actor_sets.extend(["--set".to_owned(), format!("tls.{key}={:?}", p.display().to_string())]);
        }
    }
    if cfg.tls.metrics_tls {
        up.server = Some(load(&cfg.tls.files())?);
        roam_telemetry::tls::set_http_client(load(&client)?);
    }
    Ok(up)
}

/// `https` when the children serve their metrics over TLS, else `http`.
pub(super) fn scheme(cfg: &Config) -> &'static str {
    if cfg.tls.on() && cfg.tls.metrics_tls { "https" } else { "http" }
}
