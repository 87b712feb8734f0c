//! HTTP/2 keepalive notices a silent peer: a TCP proxy between an actor's Push sink
//! and the learner's server stops forwarding without closing anything (as a frozen
//! process or a dropped network path would), and both ends notice within
//! `interval + timeout`. A short keepalive keeps the test under a few seconds; the
//! links use [`super::KEEPALIVE`] through the same code.

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::KeepAlive;
use super::learner::{Intake, serve_learner_with};
use super::push::GrpcTransitionSink;
use crate::pb;
use crate::transport::{CancellationToken, TransitionSink, TransitionSource, TransportError};
use crate::validate::{Limits, RejectCounters};

/// Forwards one connection both ways until frozen; frozen, it reads and drops every
/// byte and never closes or shuts down either socket.
struct Proxy {
    addr: String,
    frozen: Arc<AtomicBool>,
    /// When the server side closed its connection (read 0 bytes or an error).
    upstream_closed: Arc<Mutex<Option<Instant>>>,
}

fn pump(
    mut from: TcpStream,
    mut to: TcpStream,
    frozen: Arc<AtomicBool>,
    closed: Option<Arc<Mutex<Option<Instant>>>>,
) {
    let mut buf = [0u8; 16 * 1024];
    loop {
        let n = match from.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => n,
        };
        if !frozen.load(Ordering::SeqCst) && to.write_all(&buf[..n]).is_err() {
            break;
        }
    }
    if let Some(c) = closed {
        *c.lock().unwrap() = Some(Instant::now());
    }
    // Keep `to` open: a frozen peer sends nothing, not even a FIN.
    std::mem::forget(to);
}

impl Proxy {
    fn start(upstream: std::net::SocketAddr) -> Proxy {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap().to_string();
        let frozen = Arc::new(AtomicBool::new(false));
        let upstream_closed = Arc::new(Mutex::new(None));
        let (f, c) = (frozen.clone(), upstream_closed.clone());
        std::thread::spawn(move || {
            let (client, _) = listener.accept().unwrap();
            let server = TcpStream::connect(upstream).unwrap();
            let (c2s, s2c) = (client.try_clone().unwrap(), server.try_clone().unwrap());
            let f2 = f.clone();
            std::thread::spawn(move || pump(c2s, server, f2, None));
            pump(s2c, client, f, Some(c));
        });
        Proxy { addr, frozen, upstream_closed }
    }
}

fn batch(seq: u64) -> pb::TransitionBatch {
    pb::TransitionBatch {
        actor_id: 0,
        seq,
        obs_dim: 2,
        act_dim: 1,
        count: 1,
        obs: vec![0.5; 2],
        actions: vec![0.1],
        rewards: vec![1.0],
        next_obs: vec![0.25; 2],
        terminated: vec![false],
        truncated: vec![false],
        ..Default::default()
    }
}

#[test]
fn a_silent_peer_is_noticed_within_the_keepalive() {
    let ka = KeepAlive { interval: Duration::from_millis(300), timeout: Duration::from_millis(700) };
    // Scheduling slack on a loaded machine; without keepalive nothing is ever noticed.
    let bound = ka.interval + ka.timeout + Duration::from_secs(4);
    let stop = CancellationToken::new();
    let counters = Arc::new(RejectCounters::default());
    let (mut src, _publisher, addr) = serve_learner_with(
        "127.0.0.1:0",
        Limits::new(2, 1),
        counters,
        Intake::queue(64),
        stop.clone(),
        &Default::default(),
        ka,
    )
    .unwrap();
    let proxy = Proxy::start(addr);
    // The sink reopens a broken Push call for up to its timeout, so the error comes that
    // much after the keepalive noticed the silence.
    let reopen = Duration::from_secs(2);
    let mut sink = GrpcTransitionSink::connect_with(&proxy.addr, reopen, &Default::default(), ka).unwrap();
    sink.push(&batch(1)).unwrap();
    assert_eq!(src.recv_timeout(Duration::from_secs(10)).unwrap().expect("the batch arrives").seq, 1);

    proxy.frozen.store(true, Ordering::SeqCst);
    let frozen_at = Instant::now();
    let mut seq = 2;
    let err = loop {
        match sink.push(&batch(seq)) {
            Ok(()) => seq += 1,
            Err(e) => break e,
        }
        assert!(frozen_at.elapsed() < 2 * (bound + reopen), "the client never noticed the silent learner");
        std::thread::sleep(Duration::from_millis(20));
    };
    let noticed = frozen_at.elapsed();
    assert!(sink.broken_links >= 1, "the keepalive broke the call: {err}");
    assert!(matches!(err, TransportError::Unavailable { .. } | TransportError::Timeout { .. }), "{err}");
    assert!(err.to_string().contains(&proxy.addr), "the error names the peer: {err}");
    assert!(noticed < bound + reopen, "the client noticed after {noticed:?}");

    // And the server dropped the silent client's connection by itself.
    let deadline = frozen_at + 2 * bound;
    let closed = loop {
        if let Some(t) = *proxy.upstream_closed.lock().unwrap() {
            break t;
        }
        assert!(Instant::now() < deadline, "the server never dropped the silent client");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(closed.duration_since(frozen_at) < bound, "the server noticed after {:?}", closed - frozen_at);
    stop.cancel();
}
