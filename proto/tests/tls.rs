//! TLS on the gRPC links, over 127.0.0.1 with ephemeral ports and certificates made
//! for each test (rcgen): a learner and an actor's clients over TLS with the token;
//! mTLS with and without a client certificate; a wrong server name, an expired
//! certificate and an unknown CA refused, counted on both sides, and named in the
//! client's error; a plaintext client refused; the non-loopback bind rule.

mod common;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::*;
use roam_proto::transport::grpc::{self, GrpcActionClient, GrpcTransitionSink, GrpcWeightsSource};
use roam_proto::transport::tls_generate::{LeafSpec, TestCa};
use roam_proto::transport::{
    Access, ActionClient, CancellationToken, TransitionSink, TransitionSource, TransportError,
    WeightsPublisher, WeightsSource,
};
use roam_proto::validate::RejectCounters;
use roam_telemetry::{FailureReason, TlsContext, TlsFailures, TlsFiles, Token};

const T: Duration = Duration::from_secs(10);

/// A CA, a server certificate for 127.0.0.1 / localhost, a client certificate, and the
/// odd ones (another CA, an expired server certificate), as files in a temp dir.
struct Pki {
    _tmp: roam_tests::TempDir,
    dir: PathBuf,
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

impl Pki {
    fn new() -> Self {
        let tmp = roam_tests::tempdir("tls");
        let dir = tmp.path().to_owned();
        let ca = TestCa::new("test CA", 1).unwrap();
        let other = TestCa::new("another CA", 1).unwrap();
        write(&dir, "ca.pem", &ca.pem);
        write(&dir, "other-ca.pem", &other.pem);
        let names = vec!["127.0.0.1".to_string(), "localhost".to_string()];
        let leaves = [
            ("server", LeafSpec::new("server", names.clone(), 1)),
            ("client", LeafSpec { server: false, ..LeafSpec::new("client", vec!["client".into()], 1) }),
            ("expired", {
                let mut s = LeafSpec::new("server", names, 1);
                s.not_before -= time::Duration::days(30);
                s.not_after = s.not_before + time::Duration::days(2);
                s
            }),
        ];
        for (name, spec) in leaves {
            let (cert, key) = ca.leaf(&spec).unwrap();
            write(&dir, &format!("{name}.pem"), &cert);
            write(&dir, &format!("{name}-key.pem"), &key);
        }
        Pki { _tmp: tmp, dir }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// Files with `ca` as the CA and the identity `who` ("" = none).
    fn files(&self, ca: &str, who: &str) -> TlsFiles {
        let (cert_file, key_file) = match who {
            "" => (PathBuf::new(), PathBuf::new()),
            w => (self.path(&format!("{w}.pem")), self.path(&format!("{w}-key.pem"))),
        };
        TlsFiles { cert_file, key_file, ca_file: self.path(ca), ..TlsFiles::default() }
    }

    fn context(&self, files: TlsFiles) -> (Arc<TlsContext>, TlsFailures) {
        let failures = TlsFailures::default();
        (Arc::new(TlsContext::load(&files, failures.clone()).unwrap()), failures)
    }
}

fn token() -> Token {
    Token::parse("tls-test-token_0123456789", "test").unwrap()
}

fn access(tls: &Arc<TlsContext>, token: Option<Token>) -> Access {
    Access { token, tls: Some(tls.clone()), allow_insecure_remote: false }
}

/// Waits (generously) until `failures` counted `reason`; a server counts after the
/// client already returned.
fn counted(failures: &TlsFailures, reason: FailureReason) -> u64 {
    let start = Instant::now();
    while failures.get(reason) == 0 && start.elapsed() < T {
        std::thread::sleep(Duration::from_millis(10));
    }
    failures.get(reason)
}

type Learner = (grpc::GrpcTransitionSource, grpc::GrpcWeightsPublisher, String);

fn learner(server: &Arc<TlsContext>, token: Option<Token>, stop: &CancellationToken) -> Learner {
    let counters = Arc::new(RejectCounters::default());
    let a = access(server, token);
    let (src, publisher, addr) = grpc::serve_learner_secured(
        "127.0.0.1:0",
        limits(),
        counters,
        grpc::Intake::queue(4),
        stop.clone(),
        &a,
    )
    .unwrap();
    (src, publisher, addr.to_string())
}

/// The error of a Push connection from a client with `client` TLS to a TLS learner.
fn push_error(learner_addr: &str, client: &Arc<TlsContext>) -> TransportError {
    match GrpcTransitionSink::connect_secured(learner_addr, T, &access(client, Some(token()))) {
        Err(e) => e,
        Ok(mut sink) => {
            sink.push(&transition_batch(0, 1, 2)).err().or_else(|| sink.finish().err()).expect("accepted")
        }
    }
}

#[test]
fn learner_and_actor_clients_over_tls_with_the_token() {
    let pki = Pki::new();
    let (server, server_failures) = pki.context(pki.files("ca.pem", "server"));
    let (client, client_failures) = pki.context(pki.files("ca.pem", ""));
    let stop = CancellationToken::new();
    let (mut src, mut publisher, laddr) = learner(&server, Some(token()), &stop);

    let mut sink = GrpcTransitionSink::connect_secured(&laddr, T, &access(&client, Some(token()))).unwrap();
    sink.push(&transition_batch(0, 1, 3)).unwrap();
    assert_eq!(src.recv_timeout(T).unwrap().expect("a batch over TLS").seq, 1);

    publisher.publish(3, &[0.5; 100]).unwrap();
    let counters = Arc::new(RejectCounters::default());
    let mut ws = GrpcWeightsSource::connect_secured(
        &laddr,
        limits(),
        counters.clone(),
        stop.clone(),
        &access(&client, Some(token())),
    )
    .unwrap();
    assert_eq!(ws.recv_timeout(T).unwrap().expect("weights over TLS").version, 3);

    // The token is still required over TLS.
    let mut no_token = GrpcTransitionSink::connect_secured(&laddr, T, &access(&client, None)).unwrap();
    let e = no_token.push(&transition_batch(0, 1, 3)).err().or_else(|| no_token.finish().err()).unwrap();
    assert!(matches!(e, TransportError::Unauthenticated { .. }), "{e}");

    // Act over TLS.
    let (mut ep, iaddr) = grpc::serve_inference_secured(
        "127.0.0.1:0",
        limits(),
        counters,
        stop.clone(),
        &access(&server, Some(token())),
    )
    .unwrap();
    let echo_thread = std::thread::spawn(move || {
        echo(&mut ep, 1);
        ep
    });
    let mut act =
        GrpcActionClient::connect_secured(&iaddr.to_string(), 0, T, &access(&client, Some(token()))).unwrap();
    let obs = obs_rows(2, 1.0);
    let mut a = vec![0.0; 2 * ACT_DIM];
    act.act(&obs, 2, &mut a).unwrap();
    assert_eq!(a, expected_actions(&obs, 2));
    drop(echo_thread.join().unwrap());
    assert_eq!(server_failures.total() + client_failures.total(), 0);
    stop.cancel();
}

#[test]
fn mtls_admits_a_client_certificate_and_refuses_none() {
    let pki = Pki::new();
    let files = TlsFiles { require_client_cert: true, ..pki.files("ca.pem", "server") };
    let (server, server_failures) = pki.context(files);
    let stop = CancellationToken::new();
    let (mut src, _p, laddr) = learner(&server, Some(token()), &stop);

    let (with_cert, _) = pki.context(pki.files("ca.pem", "client"));
    let mut sink =
        GrpcTransitionSink::connect_secured(&laddr, T, &access(&with_cert, Some(token()))).unwrap();
    sink.push(&transition_batch(0, 1, 3)).unwrap();
    assert_eq!(src.recv_timeout(T).unwrap().expect("a batch over mTLS").seq, 1);

    let (without, _) = pki.context(pki.files("ca.pem", ""));
    let e = push_error(&laddr, &without);
    assert!(!matches!(e, TransportError::Finished { .. }), "{e}");
    // tonic may dial twice before the call fails: at least once, and for no other reason.
    assert!(counted(&server_failures, FailureReason::NoClientCert) >= 1, "{e}");
    assert_eq!(server_failures.total(), server_failures.get(FailureReason::NoClientCert), "{e}");
    stop.cancel();
}

/// A client refusing the server's certificate: its error names `reason` (and what to
/// change), both sides count it (the server under the alert the client sent).
fn refused(
    server_files: TlsFiles,
    client_files: TlsFiles,
    reason: FailureReason,
    server_reason: FailureReason,
) {
    let (server, server_failures) = {
        let f = TlsFailures::default();
        (Arc::new(TlsContext::load(&server_files, f.clone()).unwrap()), f)
    };
    let (client, client_failures) = {
        let f = TlsFailures::default();
        (Arc::new(TlsContext::load(&client_files, f.clone()).unwrap()), f)
    };
    let stop = CancellationToken::new();
    let (_src, _p, laddr) = learner(&server, Some(token()), &stop);
    let e = push_error(&laddr, &client);
    let text = e.to_string();
    assert!(matches!(e, TransportError::Unauthenticated { .. }), "{text}");
    assert!(text.contains(reason.as_str()) && text.contains(reason.hint()), "{text}");
    assert!(client_failures.get(reason) >= 1, "{text}");
    assert!(counted(&server_failures, server_reason) >= 1, "{text}");
    assert_eq!(server_failures.total(), server_failures.get(server_reason), "{text}");
    assert_eq!(client_failures.total(), client_failures.get(reason), "{text}");
    stop.cancel();
}

#[test]
fn wrong_server_name_is_refused_and_counted() {
    let pki = Pki::new();
    let client = TlsFiles { server_name: "learner.example".into(), ..pki.files("ca.pem", "") };
    refused(pki.files("ca.pem", "server"), client, FailureReason::WrongName, FailureReason::BadCertificate);
}

#[test]
fn expired_certificate_is_refused_and_counted() {
    let pki = Pki::new();
    refused(
        pki.files("ca.pem", "expired"),
        pki.files("ca.pem", ""),
        FailureReason::Expired,
        FailureReason::Expired,
    );
}

#[test]
fn unknown_ca_is_refused_and_counted() {
    let pki = Pki::new();
    let client = pki.files("other-ca.pem", "");
    refused(pki.files("ca.pem", "server"), client, FailureReason::UnknownCa, FailureReason::UnknownCa);
}

#[test]
fn a_plaintext_client_is_refused_and_counted() {
    let pki = Pki::new();
    let (server, failures) = pki.context(pki.files("ca.pem", "server"));
    let stop = CancellationToken::new();
    let (_src, _p, laddr) = learner(&server, None, &stop);
    let e = match GrpcTransitionSink::connect(&laddr, Duration::from_secs(3), None) {
        Err(e) => e,
        Ok(mut s) => s.push(&transition_batch(0, 1, 2)).err().or_else(|| s.finish().err()).expect("accepted"),
    };
    assert!(!matches!(e, TransportError::Finished { .. }), "{e}");
    assert!(counted(&failures, FailureReason::NotTls) >= 1, "{e}");
    assert_eq!(failures.total(), failures.get(FailureReason::NotTls), "{e}");
    stop.cancel();
}

#[test]
fn a_non_loopback_data_port_needs_tls_and_a_token_or_insecure() {
    let pki = Pki::new();
    let (server, _) = pki.context(pki.files("ca.pem", "server"));
    let counters = Arc::new(RejectCounters::default());
    let stop = CancellationToken::new();
    let serve = |a: &Access| {
        grpc::serve_learner_secured(
            "0.0.0.0:0",
            limits(),
            counters.clone(),
            grpc::Intake::queue(4),
            stop.clone(),
            a,
        )
    };
    for a in [Access::default(), Access::token(Some(token())), access(&server, None)] {
        let e = serve(&a).err().expect("a non-loopback bind without TLS and a token");
        let text = e.to_string();
        assert!(matches!(e, TransportError::Config(_)), "{text}");
        for want in ["transport.learner_addr", "0.0.0.0:0", "tls.enabled = true", "ROAM_TOKEN", "--insecure"]
        {
            assert!(text.contains(want), "{want:?} missing in: {text}");
        }
    }
    let counters2 = counters.clone();
    let e = grpc::serve_inference_secured("0.0.0.0:0", limits(), counters2, stop.clone(), &Access::default());
    assert!(e.err().expect("refused").to_string().contains("transport.inference_addr"));
    // Both guards, or the explicit opt-out, are allowed.
    let _ok = serve(&access(&server, Some(token()))).unwrap();
    let _ok2 = serve(&Access { allow_insecure_remote: true, ..Access::default() }).unwrap();
    stop.cancel();
}

#[test]
fn metrics_server_over_tls_answers_https_only() {
    use roam_telemetry::{Endpoints, MetricsServer, ServerConfig};
    let pki = Pki::new();
    let (server, failures) = pki.context(pki.files("ca.pem", "server"));
    let (client, _) = pki.context(pki.files("ca.pem", ""));
    roam_telemetry::tls::set_http_client((*client).clone());
    let rt = tokio::runtime::Runtime::new().unwrap();
    let mut registry = roam_telemetry::Registry::default();
    failures.register(&mut registry);
    let mut sc = ServerConfig::new("127.0.0.1:0".parse().unwrap());
    sc.tls = Some((*server).clone());
    sc.token = Some(token());
    let endpoints = Endpoints::registry(Arc::new(registry));
    let srv = rt.block_on(MetricsServer::bind(&sc, endpoints)).unwrap();
    let addr = srv.local_addr();
    let stop = CancellationToken::new();
    let _h = rt.spawn(srv.serve(stop.clone()));
    let get = |url: String, t: Option<&Token>| rt.block_on(roam_telemetry::http_get(&url, t, T));
    let r = get(format!("https://{addr}/metrics"), Some(&token())).unwrap();
    assert_eq!(r.status, 200, "{}", r.body);
    let r = get(format!("https://{addr}/healthz"), None).unwrap();
    assert_eq!(r.status, 200);
    assert_eq!(get(format!("https://{addr}/metrics"), None).unwrap().status, 401);
    // Plain HTTP gets no answer, and is counted.
    assert!(get(format!("http://{addr}/metrics"), Some(&token())).is_err());
    assert_eq!(counted(&failures, FailureReason::NotTls), 1);
    let r = get(format!("https://{addr}/metrics"), Some(&token())).unwrap();
    assert!(r.body.contains("roam_tls_handshake_failures_total{reason=\"not_tls\"} 1"), "{}", r.body);
    stop.cancel();
}
