//! `tls.generate`: a throwaway CA for one run and the certificates it signs — one for
//! the servers (learner, inference: they are clients too, of each other) and one for
//! the clients (actors, `up`'s scrapes). Pure: PEM text in memory; `up` writes it
//! into `<run>/tls/` through `roam_run` and points every child at it.
//!
//! Keys are ECDSA P-256 (rcgen on ring). The CA may sign only end-entity
//! certificates (path length 0); the leaves are valid from an hour ago (clock skew
//! between hosts) for `days`.

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use time::{Duration, OffsetDateTime};

/// The PEM files of one run, by the names `up` gives them.
#[derive(Debug, Clone)]
pub struct RunCertificates {
    pub ca_pem: String,
    pub server_pem: String,
    pub server_key_pem: String,
    pub client_pem: String,
    pub client_key_pem: String,
}

/// What one leaf is for.
#[derive(Debug, Clone)]
pub struct LeafSpec {
    pub common_name: String,
    /// DNS names and IP addresses the certificate names (servers).
    pub names: Vec<String>,
    pub server: bool,
    pub client: bool,
    pub not_before: OffsetDateTime,
    pub not_after: OffsetDateTime,
}

impl LeafSpec {
    /// A leaf valid from an hour ago for `days`.
    pub fn new(common_name: &str, names: Vec<String>, days: i64) -> Self {
        let now = OffsetDateTime::now_utc();
        LeafSpec {
            common_name: common_name.into(),
            names,
            server: true,
            client: true,
            not_before: now - Duration::hours(1),
            not_after: now + Duration::days(days),
        }
    }
}

/// A CA that signs leaves, with its certificate.
pub struct TestCa {
    issuer: Issuer<'static, KeyPair>,
    pub pem: String,
}

fn err(what: &str) -> impl Fn(rcgen::Error) -> String + '_ {
    move |e| format!("generating the {what}: {e}")
}

impl TestCa {
    /// A new CA named `name`, valid from an hour ago for `days`.
    pub fn new(name: &str, days: i64) -> Result<Self, String> {
        let mut p = CertificateParams::new(Vec::<String>::new()).map_err(err("CA"))?;
        p.distinguished_name.push(DnType::CommonName, name);
        p.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
        p.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
        let now = OffsetDateTime::now_utc();
        (p.not_before, p.not_after) = (now - Duration::hours(1), now + Duration::days(days));
        let key = KeyPair::generate().map_err(err("CA key"))?;
        let cert = p.self_signed(&key).map_err(err("CA certificate"))?;
        Ok(TestCa { pem: cert.pem(), issuer: Issuer::new(p, key) })
    }

    /// A leaf signed by this CA: `(certificate PEM, private key PEM)`.
    pub fn leaf(&self, spec: &LeafSpec) -> Result<(String, String), String> {
        let mut p = CertificateParams::new(spec.names.clone()).map_err(err("certificate names"))?;
        p.distinguished_name.push(DnType::CommonName, spec.common_name.as_str());
        p.is_ca = IsCa::ExplicitNoCa;
        p.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        p.extended_key_usages = [
            (spec.server, ExtendedKeyUsagePurpose::ServerAuth),
            (spec.client, ExtendedKeyUsagePurpose::ClientAuth),
        ]
        .into_iter()
        .filter_map(|(on, u)| on.then_some(u))
        .collect();
        (p.not_before, p.not_after) = (spec.not_before, spec.not_after);
        let key = KeyPair::generate().map_err(err("key"))?;
        let cert = p.signed_by(&key, &self.issuer).map_err(err("certificate"))?;
        Ok((cert.pem(), key.serialize_pem()))
    }
}

/// The CA and the two leaves of one run. `hosts`: the names the servers are dialled
/// by, beyond `localhost`, `127.0.0.1` and `::1`. Valid for 30 days (a run's CA is
/// thrown away with the run; `up` makes a new one each time it starts).
pub fn run_certificates(run: &str, hosts: &[String]) -> Result<RunCertificates, String> {
    let ca = TestCa::new(&format!("roam run CA {run}"), 30)?;
    let mut names: Vec<String> = ["localhost", "127.0.0.1", "::1"].map(String::from).into();
    for h in hosts {
        if !names.contains(h) {
            names.push(h.clone());
        }
    }
    let (server_pem, server_key_pem) = ca.leaf(&LeafSpec::new("roam server", names, 30))?;
    let client = LeafSpec { server: false, ..LeafSpec::new("roam client", vec!["roam-client".into()], 30) };
    let (client_pem, client_key_pem) = ca.leaf(&client)?;
    Ok(RunCertificates { ca_pem: ca.pem, server_pem, server_key_pem, client_pem, client_key_pem })
}
