//! The bearer-token interceptors over a real tonic connection: a guarded service
//! (here the standard health service stands in for roam's own) refuses calls without
//! the token or with a wrong one, and answers calls that carry it.

use std::time::Duration;

use roam_telemetry::{ClientAuth, LearnerMetrics, Registry, ServerAuth, Token};
use tonic::service::interceptor::InterceptedService;
use tonic_health::pb::HealthCheckRequest;
use tonic_health::pb::health_client::HealthClient;

#[tokio::test]
async fn guarded_grpc_service_needs_the_token() {
    let token = Token::parse("grpc-shared-token", "test").unwrap();
    let mut registry = Registry::default();
    let metrics = LearnerMetrics::register(&mut registry);
    let (_reporter, health) = tonic_health::server::health_reporter();
    let guarded = InterceptedService::new(
        health,
        ServerAuth::new(token.clone()).with_rejected(metrics.rejected.clone()),
    );

    let addr = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap();
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(tonic::transport::Server::builder().add_service(guarded).serve_with_shutdown(
        addr,
        async {
            stop_rx.await.ok();
        },
    ));
    let endpoint = tonic::transport::Endpoint::from_shared(format!("http://{addr}")).unwrap();
    let mut tries = 0;
    let channel = loop {
        match endpoint.connect().await {
            Ok(c) => break c,
            Err(e) => {
                tries += 1;
                assert!(tries < 500, "server never came up: {e}");
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        }
    };
    let request = || HealthCheckRequest { service: String::new() };

    let mut open = HealthClient::new(channel.clone());
    let status = open.check(request()).await.unwrap_err();
    assert_eq!(status.code(), tonic::Code::Unauthenticated);

    let wrong = Token::parse("not-the-token", "test").unwrap();
    let mut wrong = HealthClient::with_interceptor(channel.clone(), ClientAuth::new(&wrong));
    assert_eq!(wrong.check(request()).await.unwrap_err().code(), tonic::Code::Unauthenticated);

    let mut authed = HealthClient::with_interceptor(channel, ClientAuth::new(&token));
    let reply = authed.check(request()).await.unwrap().into_inner();
    assert_eq!(reply.status, tonic_health::pb::health_check_response::ServingStatus::Serving as i32);
    assert_eq!(metrics.rejected.get("unauthenticated"), 2);

    stop_tx.send(()).unwrap();
    server.await.unwrap().unwrap();
}
