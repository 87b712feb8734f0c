//! The metrics server over real sockets: endpoints, token, port-in-use error,
//! graceful shutdown.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use roam_telemetry::{
    ActorMetrics, AggregateView, CancellationToken, Endpoints, MetricsServer, Registry, Samples,
    ServerConfig, ServerError, SupervisorMetrics, Target, Token, http_get, names, scrape,
};

const T: Duration = Duration::from_secs(10);

fn any_port() -> ServerConfig {
    ServerConfig::new("127.0.0.1:0".parse().unwrap())
}

#[tokio::test]
async fn serves_metrics_status_and_health_then_shuts_down() {
    let mut reg = Registry::default();
    let actor = ActorMetrics::register(&mut reg);
    actor.env_steps.inc_by(42);
    actor.record_episode("success", 1.0);
    let ready = Arc::new(AtomicBool::new(false));
    let endpoints = Endpoints::registry(Arc::new(reg))
        .with_status(|| async { serde_json::json!({"role": "actor", "envs": 4}) })
        .with_ready(ready.clone());
    let server = MetricsServer::bind(&any_port(), endpoints).await.unwrap();
    let addr = server.local_addr();
    let shutdown = CancellationToken::new();
    let task = server.spawn(shutdown.clone());

    let base = format!("http://{addr}");
    assert_eq!(http_get(&format!("{base}/healthz"), None, T).await.unwrap().status, 503);
    ready.store(true, Ordering::Release);
    let health = http_get(&format!("{base}/healthz"), None, T).await.unwrap();
    assert_eq!((health.status, health.body.as_str()), (200, "ok\n"));

    let s = Samples::new(scrape(&format!("{base}/metrics"), None, T).await.unwrap());
    assert_eq!(s.get(names::ENV_STEPS_TOTAL, &[]), Some(42.0));
    assert_eq!(s.get(names::SUCCESS_RATE, &[]), Some(1.0));

    let status = http_get(&format!("{base}/status"), None, T).await.unwrap();
    let json: serde_json::Value = serde_json::from_str(&status.body).unwrap();
    assert_eq!(json["envs"], 4);
    assert_eq!(http_get(&format!("{base}/nope"), None, T).await.unwrap().status, 404);

    shutdown.cancel();
    task.await.unwrap().unwrap();
    assert!(http_get(&format!("{base}/healthz"), None, T).await.is_err(), "server still answers");
}

#[tokio::test]
async fn token_guards_metrics_and_status_but_not_healthz() {
    let token = Token::parse("tok-123", "test").unwrap();
    let config = ServerConfig { token: Some(token.clone()), ..any_port() };
    let endpoints = Endpoints::metrics_fn(|| async { "# TYPE x gauge\nx 1\n".to_owned() })
        .with_status(|| async { serde_json::json!({}) });
    let server = MetricsServer::bind(&config, endpoints).await.unwrap();
    let base = format!("http://{}", server.local_addr());
    let shutdown = CancellationToken::new();
    let task = server.spawn(shutdown.clone());

    assert_eq!(http_get(&format!("{base}/healthz"), None, T).await.unwrap().status, 200);
    assert_eq!(http_get(&format!("{base}/metrics"), None, T).await.unwrap().status, 401);
    assert_eq!(http_get(&format!("{base}/status"), None, T).await.unwrap().status, 401);
    let wrong = Token::parse("tok-124", "test").unwrap();
    assert_eq!(http_get(&format!("{base}/metrics"), Some(&wrong), T).await.unwrap().status, 401);
    let err = scrape(&format!("{base}/metrics"), None, T).await.unwrap_err();
    assert!(err.to_string().contains("401"), "{err}");
    let s = Samples::new(scrape(&format!("{base}/metrics"), Some(&token), T).await.unwrap());
    assert_eq!(s.get("x", &[]), Some(1.0));
    assert_eq!(http_get(&format!("{base}/status"), Some(&token), T).await.unwrap().status, 200);

    shutdown.cancel();
    task.await.unwrap().unwrap();
}

#[tokio::test]
async fn port_in_use_is_a_clear_error() {
    let holder = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = holder.local_addr().unwrap();
    let endpoints = Endpoints::metrics_fn(|| async { String::new() });
    let err = MetricsServer::bind(&ServerConfig::new(addr), endpoints).await.err().expect("bind must fail");
    assert!(matches!(err, ServerError::AddrInUse { .. }), "{err:?}");
    let msg = err.to_string();
    assert!(msg.contains(&addr.to_string()) && msg.contains("already in use"), "{msg}");
}

#[tokio::test]
async fn client_errors_name_the_url() {
    let e = http_get("ftp://x/metrics", None, T).await.unwrap_err();
    assert!(e.to_string().contains("ftp://x/metrics"), "{e}");
    // A port nobody listens on (bound then released).
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let url = format!("http://127.0.0.1:{port}/healthz");
    let e = http_get(&url, None, T).await.unwrap_err();
    assert!(e.to_string().contains(&url), "{e}");
    // A server that answers garbage metrics.
    let endpoints = Endpoints::metrics_fn(|| async { "bad{ 1\n".to_owned() });
    let server = MetricsServer::bind(&any_port(), endpoints).await.unwrap();
    let url = format!("http://{}/metrics", server.local_addr());
    let shutdown = CancellationToken::new();
    let task = server.spawn(shutdown.clone());
    let e = scrape(&url, None, T).await.unwrap_err();
    assert!(e.to_string().contains(&url) && e.to_string().contains("line 1"), "{e}");
    shutdown.cancel();
    task.await.unwrap().unwrap();
}

#[tokio::test]
async fn aggregate_view_scrapes_children_and_marks_missing_ones() {
    let shutdown = CancellationToken::new();
    let mut targets = Vec::new();
    let mut tasks = Vec::new();
    for (i, steps) in [100u64, 250].into_iter().enumerate() {
        let mut reg = Registry::default();
        let actor = ActorMetrics::register(&mut reg);
        actor.env_steps.inc_by(steps);
        actor.record_episode(if i == 0 { "success" } else { "collision" }, 1.0);
        let server = MetricsServer::bind(&any_port(), Endpoints::registry(Arc::new(reg))).await.unwrap();
        targets.push(Target::new(
            "actor",
            format!("actor-{i}"),
            format!("http://{}/metrics", server.local_addr()),
        ));
        tasks.push(server.spawn(shutdown.clone()));
    }
    let dead = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap();
    targets.push(Target::new("learner", "learner", format!("http://{dead}/metrics")));
    let mut own = Registry::default();
    let sup = SupervisorMetrics::register(&mut own);
    sup.record_restart("actor");

    let view = AggregateView::new(targets).with_local("orchestrator", "orchestrator", Arc::new(own));
    let server = MetricsServer::bind(&any_port(), view.endpoints()).await.unwrap();
    let url = format!("http://{}/metrics", server.local_addr());
    tasks.push(server.spawn(shutdown.clone()));

    let s = Samples::new(scrape(&url, None, T).await.unwrap());
    assert_eq!(s.get(names::ENV_STEPS_TOTAL, &[]), Some(350.0));
    assert_eq!(s.sum(names::EPISODES_TOTAL, &[]), 2.0);
    assert_eq!(s.get(names::SUCCESS_RATE, &[("instance", "actor-0")]), Some(1.0));
    assert_eq!(s.get(names::SUCCESS_RATE, &[("instance", "actor-1")]), Some(0.0));
    assert_eq!(s.get(names::PROCESS_RESTARTS_TOTAL, &[("role", "actor")]), Some(1.0));
    assert_eq!(s.get("roam_scrape_up", &[("instance", "actor-1")]), Some(1.0));
    assert_eq!(s.get("roam_scrape_up", &[("instance", "learner")]), Some(0.0));
    shutdown.cancel();
    for t in tasks {
        t.await.unwrap().unwrap();
    }
}

/// `/healthz` fails (503, naming the check and the heartbeat's age) once the main
/// loop's heartbeat is older than its limit, and while a named check fails.
#[tokio::test]
async fn a_stale_heartbeat_or_a_failing_check_fails_healthz() {
    let heartbeat = roam_telemetry::Heartbeat::new();
    let broken = Arc::new(AtomicBool::new(false));
    let flag = broken.clone();
    let endpoints =
        Endpoints::metrics_fn(|| async { String::new() })
            .with_heartbeat(heartbeat.clone(), Duration::from_millis(1))
            .with_check("weights", move || {
                if flag.load(Ordering::Relaxed) { Err("not finite".into()) } else { Ok(()) }
            });
    let server = MetricsServer::bind(&any_port(), endpoints).await.unwrap();
    let url = format!("http://{}/healthz", server.local_addr());
    let shutdown = CancellationToken::new();
    let task = server.spawn(shutdown.clone());

    // Never beat (still restoring): live.
    assert_eq!(http_get(&url, None, T).await.unwrap().status, 200);
    heartbeat.beat();
    tokio::time::sleep(Duration::from_millis(50)).await;
    let h = http_get(&url, None, T).await.unwrap();
    assert_eq!(h.status, 503, "{}", h.body);
    assert!(h.body.contains("heartbeat") && h.body.contains("s old (limit 0.0 s)"), "{}", h.body);

    let endpoints = Endpoints::metrics_fn(|| async { String::new() })
        .with_heartbeat(heartbeat.clone(), Duration::from_secs(3600))
        .with_check("weights", {
            let flag = broken.clone();
            move || if flag.load(Ordering::Relaxed) { Err("not finite".into()) } else { Ok(()) }
        });
    let server = MetricsServer::bind(&any_port(), endpoints).await.unwrap();
    let url = format!("http://{}/healthz", server.local_addr());
    let task2 = server.spawn(shutdown.clone());
    assert_eq!(http_get(&url, None, T).await.unwrap().status, 200);
    broken.store(true, Ordering::Relaxed);
    let h = http_get(&url, None, T).await.unwrap();
    assert_eq!((h.status, h.body.as_str()), (503, "unhealthy: weights: not finite\n"));
    shutdown.cancel();
    task.await.unwrap().unwrap();
    task2.await.unwrap().unwrap();
}
