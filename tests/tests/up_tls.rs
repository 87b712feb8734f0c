//! `orchestrator up --set tls.generate=true` with the real roles: `up` creates the
//! run's CA and certificates in `<run>/tls/` (owner-only), every gRPC link runs over
//! mTLS with the token, a plaintext client is refused and counted in the aggregate
//! `roam_tls_handshake_failures_total{reason="not_tls"}`, and the run trains to its
//! budget and ends by itself.

use std::os::unix::fs::PermissionsExt;
use std::process::{Command, Stdio};
use std::time::Duration;

use roam_proto::transport::TransitionSink;
use roam_proto::transport::grpc::GrpcTransitionSink;
use roam_tests::{Reaper, free_port, logged_addr, orchestrator_bin, scrape_with, scratch as tmp, wait_until};

const LIMIT: Duration = Duration::from_secs(240);
const TOKEN: &str = "up-tls-test-token_0123456789";

#[test]
fn up_generates_a_run_ca_and_trains_over_mtls_with_the_token() {
    let run_dir = tmp("up-tls");
    let log = run_dir.with_extension("log");
    let port = free_port();
    let mut cmd = Command::new(orchestrator_bin());
    cmd.args(["up", "--actors", "2", "--run-dir"]).arg(&*run_dir);
    for s in [
        "env.scene=1".to_string(),
        "run.steps=4000".into(),
        "metrics.learner_addr=127.0.0.1:0".into(),
        "metrics.inference_addr=127.0.0.1:0".into(),
        "metrics.actor_base_port=0".into(),
        "transport.learner_addr=127.0.0.1:0".into(),
        "transport.inference_addr=127.0.0.1:0".into(),
        format!("metrics.addr=127.0.0.1:{port}"),
        "tls.generate=true".into(),
        "tls.require_client_cert=true".into(),
    ] {
        cmd.args(["--set", &s]);
    }
    cmd.env_remove("ROAM_TOKEN_FILE").env("ROAM_TOKEN", TOKEN);
    let mut up = cmd
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .expect("orchestrator up starts");
    let _reaper = Reaper(vec![up.id()]);
    let text = |p: &std::path::Path| std::fs::read_to_string(p).unwrap_or_default();

    // A plaintext client at the learner's TLS port is refused and counted.
    let learner_log = run_dir.join("logs").join("learner.log");
    let addr =
        logged_addr(&mut up, &learner_log, "learner gRPC on ", LIMIT).unwrap_or_else(|e| panic!("{e}"));
    let token = roam_telemetry::Token::parse(TOKEN, "test").unwrap();
    let plain = GrpcTransitionSink::connect(&addr.to_string(), Duration::from_secs(3), Some(&token))
        .and_then(|mut s| s.push(&Default::default()).and_then(|_| s.finish().map(|_| ())));
    assert!(plain.is_err(), "a plaintext Push to a TLS learner went through");
    let url = format!("http://127.0.0.1:{port}/metrics");
    let not_tls = || {
        scrape_with(&url, Some(&token))
            .map(|m| m.sum("roam_tls_handshake_failures_total", &[("reason", "not_tls")]))
            .unwrap_or(0.0)
    };
    assert!(wait_until(LIMIT, || not_tls() >= 1.0), "not_tls never counted\n{}", text(&log));

    let mut status = None;
    assert!(
        wait_until(LIMIT, || {
            status = up.try_wait().unwrap();
            status.is_some()
        }),
        "up did not end\n{}",
        text(&log)
    );
    assert!(status.unwrap().success(), "up failed\n{}", text(&log));

    let dir = run_dir.join("tls");
    let mode = |p: std::path::PathBuf| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode(dir.clone()), 0o700);
    for f in ["ca.pem", "server.pem", "server-key.pem", "client.pem", "client-key.pem"] {
        assert_eq!(mode(dir.join(f)), 0o600, "{f}");
    }
    let config = text(&run_dir.join("config.toml"));
    assert!(config.contains("[tls]") && config.contains("enabled = true"), "{config}");
    assert!(config.contains(&dir.join("ca.pem").canonicalize().unwrap().display().to_string()), "{config}");
    // Trained over the links: the learner wrote its rows, nobody's credentials were refused.
    let rows = text(&run_dir.join("learner.csv")).lines().count();
    assert!(rows > 1, "learner.csv has {rows} lines\n{}", text(&log));
    for role in ["learner", "inference", "actor-0", "actor-1"] {
        let l = text(&run_dir.join("logs").join(format!("{role}.log")));
        assert!(!l.contains("credentials refused"), "{role}: {l}");
    }
}
