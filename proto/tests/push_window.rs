//! `transport.push_window_kib` reaches the learner's HTTP/2 server: the SETTINGS frame
//! it sends a new connection announces that receive window for every stream (the
//! window caps a Push stream at window / round trip, docs/benchmarks.md).

mod common;

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::sync::Arc;
use std::time::Duration;

use common::*;
use roam_proto::transport::{CancellationToken, TransportConfig, learner_ends};
use roam_proto::validate::RejectCounters;

/// HTTP/2's SETTINGS_INITIAL_WINDOW_SIZE (RFC 9113 §6.5.2).
const INITIAL_WINDOW_SIZE: u16 = 0x4;

/// The settings the server at `addr` announces first: (identifier, value) pairs.
fn server_settings(addr: SocketAddr) -> Vec<(u16, u32)> {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    // The client preface, then an empty SETTINGS frame (type 4, stream 0).
    s.write_all(b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n").unwrap();
    s.write_all(&[0, 0, 0, 4, 0, 0, 0, 0, 0]).unwrap();
    loop {
        let mut head = [0u8; 9];
        s.read_exact(&mut head).unwrap();
        let len = u32::from_be_bytes([0, head[0], head[1], head[2]]) as usize;
        let mut payload = vec![0u8; len];
        s.read_exact(&mut payload).unwrap();
        let is_ack = head[4] & 1 == 1;
        if head[3] == 4 && !is_ack {
            return payload
                .chunks_exact(6)
                .map(|c| (u16::from_be_bytes([c[0], c[1]]), u32::from_be_bytes([c[2], c[3], c[4], c[5]])))
                .collect();
        }
    }
}

fn announced_window(push_window_kib: Option<u32>) -> Option<u32> {
    let stop = CancellationToken::new();
    let mut cfg = TransportConfig { learner_addr: "127.0.0.1:0".into(), ..Default::default() };
    if let Some(kib) = push_window_kib {
        cfg.push_window_kib = kib;
    }
    let counters = Arc::new(RejectCounters::default());
    let (_src, _publisher, addr) = learner_ends(&cfg, limits(), counters, &stop).unwrap();
    let settings = server_settings(addr.expect("a gRPC learner has an address"));
    stop.cancel();
    settings.iter().find(|(id, _)| *id == INITIAL_WINDOW_SIZE).map(|(_, v)| *v)
}

#[test]
fn the_learner_announces_the_configured_push_window() {
    assert_eq!(announced_window(None), Some(128 * 1024), "the default: 128 KiB");
    assert_eq!(announced_window(Some(1024)), Some(1024 * 1024));
}

#[test]
fn a_push_window_out_of_range_is_refused_naming_the_key() {
    use roam_config_core::{KeyPath, Validate};
    let cfg = TransportConfig { push_window_kib: 32, ..Default::default() };
    let e = cfg.validate(&KeyPath::new("transport")).unwrap_err().to_string();
    assert_eq!(e, "`transport.push_window_kib` = 32; allowed: 64..=16384");
}
