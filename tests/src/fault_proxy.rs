//! A fault-injecting TCP proxy for the multi-host tests ([`crate::netns`]): the kernels
//! roam is tested on have no `netem`, so latency, loss and partitions on a link come
//! from this proxy, which the test runs between two roles' namespaces.
//!
//! Each connection is copied in both directions in chunks of at most one MSS
//! ([`MSS`], 1448 bytes, what one Ethernet-sized TCP segment carries). Every chunk is
//! held for the link's one-way delay ± jitter and never overtakes the chunk before it
//! (TCP delivers in order, so a late segment holds back those behind it). A chosen
//! fraction of chunks is stalled for a retransmission timeout ([`Faults::rto`], ~200
//! ms): what a lost segment costs a TCP connection, which is how loss looks to the
//! application. [`FaultProxy::set_blackhole`] forwards nothing (data waits, as TCP
//! would retransmit it, so peers see silence and their keepalives fire);
//! [`FaultProxy::reset`] aborts every connection with a TCP RST.
//!
//! Randomness is a seeded SplitMix64 stream per direction, so a scenario's faults are
//! the same on every run.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::os::fd::{AsFd, AsRawFd, OwnedFd};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::tcp::{OwnedReadHalf, OwnedWriteHalf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{mpsc, watch};
use tokio::time::Instant;

/// The most bytes one chunk carries: one TCP segment on a 1500-byte MTU link with timestamps.
pub const MSS: usize = 1448;

/// Chunks queued per direction before the proxy stops reading (back-pressure to the sender).
const QUEUE_CHUNKS: usize = 1024;

/// The most bytes of due chunks one write carries.
const COALESCE_BYTES: usize = 64 * 1024;

/// A chunk due this soon after the one being written goes with it (so it may leave up
/// to this much early): the proxy's timing precision on a busy link.
const GRAIN: Duration = Duration::from_micros(200);

/// What the proxy does to every chunk, per direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Faults {
    /// One-way delay of every chunk.
    pub delay: Duration,
    /// Uniform jitter: each chunk's delay is `delay ± jitter`.
    pub jitter: Duration,
    /// Fraction of chunks (0..=1) stalled for `rto` on top of their delay.
    pub stall_fraction: f64,
    /// The stall of one "lost" chunk: a retransmission timeout.
    pub rto: Duration,
    /// Seed of the per-direction random streams.
    pub seed: u64,
}

impl Faults {
    /// A link that forwards at once.
    pub fn none() -> Self {
        Faults {
            delay: Duration::ZERO,
            jitter: Duration::ZERO,
            stall_fraction: 0.0,
            rto: Duration::from_millis(200),
            seed: 0,
        }
    }

    /// `delay ± jitter` one way, `stall_fraction` of chunks stalled for 200 ms.
    pub fn delayed(delay: Duration, jitter: Duration, stall_fraction: f64, seed: u64) -> Self {
        Faults { delay, jitter, stall_fraction, seed, ..Faults::none() }
    }
}

/// SplitMix64: small, seeded, good enough to pick delays.
struct Rng(u64);

impl Rng {
    fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Counters of what the proxy did (all connections, both directions).
#[derive(Debug, Default)]
pub struct ProxyStats {
    pub connections: AtomicU64,
    pub chunks: AtomicU64,
    pub stalled: AtomicU64,
    pub bytes: AtomicU64,
    pub resets: AtomicU64,
}

struct Shared {
    faults: watch::Sender<Faults>,
    blackhole: watch::Sender<bool>,
    /// Holds the server-to-client direction only (answers, acknowledgements).
    hold_answers: watch::Sender<bool>,
    stats: ProxyStats,
    /// Duplicates of the open client-side and upstream sockets, by connection id: a
    /// reset sets SO_LINGER 0 on them, so closing the connection sends a RST.
    open: Mutex<HashMap<u64, [OwnedFd; 2]>>,
    /// Bumped by every reset: each connection ends when it changes.
    resets: watch::Sender<u64>,
    next_conn: AtomicU64,
    stopped: AtomicBool,
}

/// One proxy: listens on [`FaultProxy::addr`] and forwards every connection to its
/// upstream, with the faults set. Dropping it stops accepting and resets every connection.
pub struct FaultProxy {
    addr: SocketAddr,
    shared: Arc<Shared>,
    stop: watch::Sender<bool>,
}

impl FaultProxy {
    /// Binds `listen` (port 0 picks one) on the runtime `rt` and forwards to `upstream`.
    pub fn start(
        rt: &tokio::runtime::Handle,
        listen: SocketAddr,
        upstream: SocketAddr,
        faults: Faults,
    ) -> std::io::Result<FaultProxy> {
        let std_listener = std::net::TcpListener::bind(listen)?;
        std_listener.set_nonblocking(true)?;
        let addr = std_listener.local_addr()?;
        let shared = Arc::new(Shared {
            faults: watch::Sender::new(faults),
            blackhole: watch::Sender::new(false),
            hold_answers: watch::Sender::new(false),
            stats: ProxyStats::default(),
            open: Mutex::new(HashMap::new()),
            resets: watch::Sender::new(0),
            next_conn: AtomicU64::new(0),
            stopped: AtomicBool::new(false),
        });
        let (stop, stop_rx) = watch::channel(false);
        let listener = {
            let _guard = rt.enter();
            TcpListener::from_std(std_listener)?
        };
        rt.spawn(accept_loop(listener, upstream, shared.clone(), stop_rx));
        Ok(FaultProxy { addr, shared, stop })
    }

    /// Where clients connect.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// New faults, for chunks read from now on.
    pub fn set_faults(&self, f: Faults) {
        self.shared.faults.send_replace(f);
    }

    /// Partition (`true`): nothing is forwarded until healed (`false`).
    pub fn set_blackhole(&self, on: bool) {
        self.shared.blackhole.send_replace(on);
    }

    /// Holds (`true`) what the server sends, forwarding what the client sends: the
    /// server takes requests whose answers (a learner's acknowledgements) do not
    /// arrive. Held data is forwarded when released, or lost with a reset.
    pub fn set_hold_answers(&self, on: bool) {
        self.shared.hold_answers.send_replace(on);
    }

    /// Aborts every open connection with a TCP RST on both sides.
    pub fn reset(&self) {
        let open = self.shared.open.lock().unwrap();
        for fds in open.values() {
            for fd in fds {
                abortive_close(fd);
            }
        }
        self.shared.stats.resets.fetch_add(open.len() as u64, Ordering::Relaxed);
        self.shared.resets.send_modify(|g| *g += 1);
    }

    pub fn stats(&self) -> &ProxyStats {
        &self.shared.stats
    }
}

impl Drop for FaultProxy {
    fn drop(&mut self) {
        self.shared.stopped.store(true, Ordering::Relaxed);
        self.stop.send_replace(true);
        self.reset();
    }
}

/// Aborts the connection now: SO_LINGER 0, then `connect(AF_UNSPEC)`, which makes
/// Linux send a RST and drop the connection's state at once (closing the tasks'
/// halves would send a FIN first).
fn abortive_close(fd: &OwnedFd) {
    let linger = libc::linger { l_onoff: 1, l_linger: 0 };
    // SAFETY: `fd` is an open socket descriptor we own; both arguments are plain structs.
    unsafe {
        libc::setsockopt(
            fd.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_LINGER,
            (&linger as *const libc::linger).cast(),
            std::mem::size_of::<libc::linger>() as libc::socklen_t,
        );
        let mut unspec: libc::sockaddr = std::mem::zeroed();
        unspec.sa_family = libc::AF_UNSPEC as libc::sa_family_t;
        libc::connect(fd.as_raw_fd(), &unspec, std::mem::size_of::<libc::sockaddr>() as libc::socklen_t);
    }
}

async fn accept_loop(
    listener: TcpListener,
    upstream: SocketAddr,
    shared: Arc<Shared>,
    mut stop: watch::Receiver<bool>,
) {
    loop {
        let accepted = tokio::select! {
            a = listener.accept() => a,
            _ = stop.changed() => return,
        };
        let Ok((client, _)) = accepted else { continue };
        let shared = shared.clone();
        tokio::spawn(async move {
            let Ok(server) = TcpStream::connect(upstream).await else { return };
            if shared.stopped.load(Ordering::Relaxed) {
                return;
            }
            let _ = (client.set_nodelay(true), server.set_nodelay(true));
            connection(client, server, shared).await;
        });
    }
}

/// Copies one connection both ways until either side ends (or is reset).
async fn connection(client: TcpStream, server: TcpStream, shared: Arc<Shared>) {
    let id = shared.next_conn.fetch_add(1, Ordering::Relaxed);
    let (Ok(c), Ok(s)) = (client.as_fd().try_clone_to_owned(), server.as_fd().try_clone_to_owned()) else {
        return;
    };
    let mut resets = shared.resets.subscribe();
    shared.open.lock().unwrap().insert(id, [c, s]);
    shared.stats.connections.fetch_add(1, Ordering::Relaxed);
    let (cr, cw) = client.into_split();
    let (sr, sw) = server.into_split();
    let seed = shared.faults.borrow().seed ^ id.wrapping_mul(0x2545_F491_4F6C_DD1D);
    let up = direction(cr, sw, shared.clone(), Rng(seed), None);
    let held = Some(shared.hold_answers.subscribe());
    let down = direction(sr, cw, shared.clone(), Rng(seed ^ 0xD1B5_4A32_D192_ED03), held);
    // Either direction ending, or a reset, ends the connection (gRPC never half-closes).
    tokio::select! {
        _ = up => {}
        _ = down => {}
        _ = resets.changed() => {}
    }
    // The halves are closed; closing the duplicates closes the sockets (RST after a reset).
    shared.open.lock().unwrap().remove(&id);
}

/// One direction: a reader stamps each chunk with when it may leave, a writer sends it
/// then (and not while `held` says so).
async fn direction(
    mut from: OwnedReadHalf,
    mut to: OwnedWriteHalf,
    shared: Arc<Shared>,
    mut rng: Rng,
    mut held: Option<watch::Receiver<bool>>,
) {
    let (tx, mut rx) = mpsc::channel::<(Instant, Vec<u8>)>(QUEUE_CHUNKS);
    let reader_shared = shared.clone();
    let reader = async move {
        let mut last_due = Instant::now();
        loop {
            let mut buf = vec![0u8; MSS];
            let n = match from.read(&mut buf).await {
                Ok(0) | Err(_) => return,
                Ok(n) => n,
            };
            buf.truncate(n);
            let f = *reader_shared.faults.borrow();
            let due = (Instant::now() + chunk_delay(&f, &mut rng, &reader_shared.stats)).max(last_due);
            last_due = due;
            reader_shared.stats.chunks.fetch_add(1, Ordering::Relaxed);
            reader_shared.stats.bytes.fetch_add(n as u64, Ordering::Relaxed);
            if tx.send((due, buf)).await.is_err() {
                return;
            }
        }
    };
    let writer = async move {
        let mut blackhole = shared.blackhole.subscribe();
        let mut next = rx.recv().await;
        while let Some((due, mut out)) = next.take() {
            wait_until(due).await;
            // A partition holds the chunk until it heals (TCP would retransmit it).
            if blackhole.wait_for(|on| !on).await.is_err() {
                return;
            }
            if let Some(h) = held.as_mut()
                && h.wait_for(|on| !on).await.is_err()
            {
                return;
            }
            next = take_due_with(&mut out, &mut rx);
            if to.write_all(&out).await.is_err() {
                return;
            }
            if next.is_none() {
                next = rx.recv().await;
            }
        }
    };
    // The writer finishes sending what was read before the direction ends.
    let (_, _) = tokio::join!(reader, writer);
}

/// Appends to `out` the queued chunks due within [`GRAIN`] (they leave with it in one
/// write, as segments that arrive together are delivered together: a wake-up and a
/// write per chunk cost the proxy more CPU than the roles it carries on a busy
/// link); returns the first chunk that is not due yet, if one was queued.
fn take_due_with(
    out: &mut Vec<u8>,
    rx: &mut mpsc::Receiver<(Instant, Vec<u8>)>,
) -> Option<(Instant, Vec<u8>)> {
    let soon = Instant::now() + GRAIN;
    loop {
        match rx.try_recv() {
            Ok((d, b)) if d <= soon && out.len() < COALESCE_BYTES => out.extend_from_slice(&b),
            Ok(later) => return Some(later),
            Err(_) => return None,
        }
    }
}

/// Waits until `due` to within ~0.1 ms. tokio's timer fires on whole milliseconds
/// (a sleep is rounded up to the next tick, even a sleep until now), which would add
/// up to a millisecond to every delayed chunk and made an undelayed link a 1-2 ms
/// round trip; so tokio sleeps only the whole milliseconds and a blocking-pool thread
/// the rest.
async fn wait_until(due: Instant) {
    let coarse = due.checked_sub(Duration::from_millis(2));
    if let Some(c) = coarse.filter(|c| *c > Instant::now()) {
        tokio::time::sleep_until(c).await;
    }
    let rest = due.saturating_duration_since(Instant::now());
    if !rest.is_zero() {
        let _ = tokio::task::spawn_blocking(move || std::thread::sleep(rest)).await;
    }
}

/// The delay of one chunk: `delay ± jitter`, plus `rto` for the stalled fraction.
fn chunk_delay(f: &Faults, rng: &mut Rng, stats: &ProxyStats) -> Duration {
    let jitter = f.jitter.as_secs_f64() * (2.0 * rng.next_f64() - 1.0);
    let mut d = (f.delay.as_secs_f64() + jitter).max(0.0);
    if f.stall_fraction > 0.0 && rng.next_f64() < f.stall_fraction {
        stats.stalled.fetch_add(1, Ordering::Relaxed);
        d += f.rto.as_secs_f64();
    }
    Duration::from_secs_f64(d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delays_stay_within_jitter_and_the_stalled_fraction_is_close() {
        let f = Faults::delayed(Duration::from_millis(5), Duration::from_millis(2), 0.01, 7);
        let (mut rng, stats) = (Rng(7), ProxyStats::default());
        let n = 100_000;
        let mut stalled = 0;
        for _ in 0..n {
            let d = chunk_delay(&f, &mut rng, &stats);
            if d >= Duration::from_millis(100) {
                stalled += 1;
                assert!(d >= Duration::from_millis(203) && d <= Duration::from_millis(207), "{d:?}");
            } else {
                assert!(d >= Duration::from_millis(3) && d <= Duration::from_millis(7), "{d:?}");
            }
        }
        assert!((800..1200).contains(&stalled), "{stalled} of {n} stalled, expected ~1%");
        assert_eq!(stats.stalled.load(Ordering::Relaxed), stalled);
    }

    /// An echo server on loopback and a proxy in front of it with `faults`.
    fn echo_behind_proxy(rt: &tokio::runtime::Runtime, faults: Faults) -> FaultProxy {
        let echo = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let upstream = echo.local_addr().unwrap();
        std::thread::spawn(move || {
            for s in echo.incoming() {
                let Ok(mut s) = s else { return };
                std::thread::spawn(move || {
                    let mut r = s.try_clone().unwrap();
                    let _ = std::io::copy(&mut r, &mut s);
                });
            }
        });
        FaultProxy::start(rt.handle(), "127.0.0.1:0".parse().unwrap(), upstream, faults).unwrap()
    }

    fn runtime() -> tokio::runtime::Runtime {
        tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().unwrap()
    }

    fn connect(p: &FaultProxy) -> std::net::TcpStream {
        let s = std::net::TcpStream::connect(p.addr()).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        s.set_nodelay(true).unwrap();
        s
    }

    #[test]
    fn every_byte_comes_back_in_order_and_never_before_the_delay() {
        use std::io::{Read, Write};
        let rt = runtime();
        let faults = Faults::delayed(Duration::from_millis(20), Duration::from_millis(5), 0.05, 3);
        let proxy = echo_behind_proxy(&rt, faults);
        let mut s = connect(&proxy);
        // Many chunks, each with its own delay: jitter and stalls must not reorder them.
        let sent: Vec<u8> = (0..200_000u32).map(|i| (i % 251) as u8).collect();
        let mut w = s.try_clone().unwrap();
        let data = sent.clone();
        let writer = std::thread::spawn(move || w.write_all(&data).unwrap());
        let t0 = std::time::Instant::now();
        let mut got = vec![0u8; sent.len()];
        s.read_exact(&mut got[..1]).unwrap();
        // Two one-way delays of at least 15 ms each (the echo sends it back through the proxy).
        assert!(t0.elapsed() >= Duration::from_millis(30), "first byte after {:?}", t0.elapsed());
        s.read_exact(&mut got[1..]).unwrap();
        writer.join().unwrap();
        assert!(got == sent, "the echoed bytes differ from those sent (order or content)");
        let st = proxy.stats();
        assert!(st.chunks.load(Ordering::Relaxed) >= 2 * (sent.len() / MSS) as u64);
        assert!(st.stalled.load(Ordering::Relaxed) > 0, "5% of the chunks are stalled");
    }

    #[test]
    fn a_blackhole_forwards_nothing_until_healed_then_everything() {
        use std::io::{Read, Write};
        let rt = runtime();
        let proxy = echo_behind_proxy(&rt, Faults::none());
        let mut s = connect(&proxy);
        proxy.set_blackhole(true);
        s.write_all(b"held").unwrap();
        s.set_read_timeout(Some(Duration::from_millis(500))).unwrap();
        let mut buf = [0u8; 4];
        let e = s.read(&mut buf).unwrap_err();
        assert!(matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut), "{e}");
        proxy.set_blackhole(false);
        s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        s.read_exact(&mut buf).unwrap();
        assert_eq!(&buf, b"held");
    }

    #[test]
    fn a_reset_aborts_open_connections_and_new_ones_work() {
        use std::io::{Read, Write};
        let rt = runtime();
        let proxy = echo_behind_proxy(&rt, Faults::none());
        let mut s = connect(&proxy);
        s.write_all(b"ping").unwrap();
        let mut buf = [0u8; 4];
        s.read_exact(&mut buf).unwrap();
        proxy.reset();
        let e = s.read(&mut buf);
        assert!(
            matches!(&e, Err(e) if e.kind() == std::io::ErrorKind::ConnectionReset),
            "a reset connection reads ECONNRESET, got {e:?}"
        );
        assert_eq!(proxy.stats().resets.load(Ordering::Relaxed), 1);
        let mut s = connect(&proxy);
        s.write_all(b"pong").unwrap();
        s.read_exact(&mut buf).unwrap();
        assert_eq!(&buf, b"pong");
    }
}
