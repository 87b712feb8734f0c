//! Overlapping scrapes of the aggregate view must not invent a restart.
//!
//! `up` scrapes its children for `/metrics`, `/status` and the progress line, and
//! those callers overlap. When a child answers a later-started scrape before an
//! earlier-started one, the earlier scrape carries the *newer* (higher) counters; if
//! it is applied first, the later scrape's older (lower) values look like a counter
//! drop, i.e. a restart, and the child's whole count is added once more as an offset.
//! This test stages exactly that interleaving with two fake children and checks the
//! merged counter equals the child's own.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use roam_telemetry::{AggregateView, Samples, Target};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{Notify, Semaphore};

/// Reads one HTTP/1.1 request head (the scraper sends no body).
async fn read_request(stream: &mut TcpStream) {
    let mut buf = Vec::new();
    let mut chunk = [0u8; 1024];
    while !buf.windows(4).any(|w| w == b"\r\n\r\n") {
        let n = stream.read(&mut chunk).await.unwrap();
        assert!(n > 0, "scraper closed the connection before its request was complete");
        buf.extend_from_slice(&chunk[..n]);
    }
}

async fn answer(mut stream: TcpStream, body: String) {
    let head = format!(
        "HTTP/1.1 200 OK\r\ncontent-type: text/plain; version=0.0.4\r\ncontent-length: {}\r\nconnection: close\r\n\r\n",
        body.len()
    );
    stream.write_all(head.as_bytes()).await.unwrap();
    stream.write_all(body.as_bytes()).await.unwrap();
    stream.shutdown().await.ok();
}

fn steps_body(steps: u64) -> String {
    format!("# TYPE roam_env_steps counter\nroam_env_steps_total {steps}\n")
}

/// A child whose counter is 100 × (number of answers so far, this one included),
/// as a real child's counter grows with time. It holds its first request until a
/// second one has arrived (or `hold` passes) and answers the second one first.
async fn reordering_child(listener: TcpListener, first_arrived: Arc<Notify>, hold: Duration) {
    let answered = Arc::new(AtomicU64::new(0));
    let second_answered = Arc::new(Semaphore::new(0));
    let mut arrivals = 0u64;
    loop {
        let (mut stream, _) = listener.accept().await.unwrap();
        arrivals += 1;
        let (answered, second_answered) = (answered.clone(), second_answered.clone());
        let arrival = arrivals;
        if arrival == 1 {
            first_arrived.notify_one();
        }
        tokio::spawn(async move {
            read_request(&mut stream).await;
            if arrival == 1 {
                let _ = tokio::time::timeout(hold, second_answered.acquire()).await;
            }
            let n = answered.fetch_add(1, Ordering::SeqCst) + 1;
            answer(stream, steps_body(100 * n)).await;
            if arrival == 2 {
                second_answered.add_permits(1);
            }
        });
    }
}

/// A child with a constant counter that answers its second request `delay` late,
/// so the scrape it belongs to finishes last.
async fn slow_second_child(listener: TcpListener, delay: Duration) {
    let mut arrivals = 0u64;
    loop {
        let (mut stream, _) = listener.accept().await.unwrap();
        arrivals += 1;
        let arrival = arrivals;
        tokio::spawn(async move {
            read_request(&mut stream).await;
            if arrival == 2 {
                tokio::time::sleep(delay).await;
            }
            answer(stream, "# TYPE roam_other counter\nroam_other_total 1\n".to_owned()).await;
        });
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn overlapping_scrapes_answered_out_of_order_invent_no_restart() {
    let x = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let y = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let (x_addr, y_addr) = (x.local_addr().unwrap(), y.local_addr().unwrap());
    let first_arrived = Arc::new(Notify::new());
    tokio::spawn(reordering_child(x, first_arrived.clone(), Duration::from_millis(1500)));
    tokio::spawn(slow_second_child(y, Duration::from_millis(500)));

    let view = AggregateView::new(vec![
        Target::new("actor", "actor-0", format!("http://{x_addr}/metrics")),
        Target::new("actor", "actor-1", format!("http://{y_addr}/metrics")),
    ])
    .with_timeout(Duration::from_secs(10));

    // Scrape A starts first; scrape B starts once A's request has reached child X.
    let a = tokio::spawn({
        let view = view.clone();
        async move { view.collect().await }
    });
    first_arrived.notified().await;
    let b = tokio::spawn({
        let view = view.clone();
        async move { view.collect().await }
    });
    let (a, b) = (a.await.unwrap(), b.await.unwrap());
    for (name, merged) in [("A", &a), ("B", &b)] {
        let steps = Samples::new(merged.clone()).get("roam_env_steps_total", &[]);
        assert!(
            matches!(steps, Some(v) if v <= 200.0),
            "scrape {name}: {steps:?} is above any value X served"
        );
    }

    // A third scrape, alone: X serves 300 and that is all it ever counted.
    let c = Samples::new(view.collect().await);
    assert_eq!(
        c.get("roam_env_steps_total", &[]),
        Some(300.0),
        "the merged counter must equal the child's own (no restart happened)"
    );
    assert_eq!(c.get("roam_other_total", &[]), Some(1.0));
}
