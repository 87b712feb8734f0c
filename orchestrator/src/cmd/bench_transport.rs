//! `orchestrator bench transport`: the inference round trip (actor → inference server
//! → actor) over each transport at several batch sizes, the raw network forward
//! throughput it is compared with, and the weight-broadcast latency (learner →
//! inference) for the actor network of `--hidden` (the default config's 64×64).
//!
//! The server is the real inference role (`roam_inference::run`: batcher, stats,
//! validation); with `--policy linear` its network is a one-layer stand-in, so the
//! figures isolate the transport; with `--policy mlp` it is the actor network
//! (`roam_rl::nn::Mlp`, 24 → `--hidden` → 2, ReLU/tanh; the default config's 64×64). Each of `--clients` actor
//! threads (default one) makes blocking round trips, as an actor does; latency is
//! measured per round trip with `Instant`, throughput over all clients together (with
//! several clients the server batches their requests into one forward pass).

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use roam_inference::{InferenceConfig, InferenceStats, InferenceTransport, LinearPolicy, Policies, Policy};
use roam_proto::shm::ShmConfig;
use roam_proto::transport::grpc::{self, GrpcActionClient, GrpcWeightsSource};
use roam_proto::transport::{
    ActionClient, CancellationToken, TransportConfig, TransportKind, WeightsPublisher, WeightsSource, inproc,
};
use roam_proto::validate::{Limits, RejectCounters};
use roam_telemetry::Token;
use serde::Serialize;

use crate::cli::BenchTransportArgs;

/// Observation and action sizes of the default navigation actor (24 → hidden → 2).
const OBS_DIM: usize = 24;
const ACT_DIM: usize = 2;

/// Layer widths of the actor network for `--hidden`: OBS_DIM → hidden… → ACT_DIM.
fn actor_dims(hidden: &[usize]) -> Vec<usize> {
    std::iter::once(OBS_DIM).chain(hidden.iter().copied()).chain(std::iter::once(ACT_DIM)).collect()
}

/// Parameters (weights and biases) of the actor network with these widths.
fn actor_params(hidden: &[usize]) -> usize {
    actor_dims(hidden).windows(2).map(|w| w[0] * w[1] + w[1]).sum()
}

#[derive(Debug, Serialize)]
struct RoundTrip {
    transport: String,
    batch: usize,
    clients: usize,
    n: usize,
    p50_us: f64,
    p99_us: f64,
    mean_us: f64,
    requests_per_s: f64,
    rows_per_s: f64,
}

#[derive(Debug, Serialize)]
struct Broadcast {
    transport: String,
    floats: usize,
    n: usize,
    p50_us: f64,
    p99_us: f64,
}

#[derive(Debug, Serialize)]
struct Report {
    policy: String,
    round_trip: Vec<RoundTrip>,
    raw_forward_rows_per_s_batch64: f64,
    weights: Vec<Broadcast>,
}

fn make_policy(name: &str, hidden: &[usize]) -> anyhow::Result<Box<dyn Policy>> {
    match name {
        "linear" => {
            let mut p = LinearPolicy::new(OBS_DIM, ACT_DIM);
            let flat: Vec<f32> = (0..p.params_len()).map(|i| ((i * 37 % 11) as f32 - 5.0) * 0.01).collect();
            p.load_params(0, &flat)?;
            Ok(Box::new(p))
        }
        "mlp" => {
            use rand::SeedableRng;
            let mut rng = rand::rngs::StdRng::seed_from_u64(7);
            let mut m = roam_rl::nn::Mlp::new(
                &actor_dims(hidden),
                roam_rl::nn::Activation::Relu,
                roam_rl::nn::Activation::Tanh,
                &mut rng,
            );
            m.reserve(512);
            Ok(Box::new(m))
        }
        other => bail!("--policy {other:?}: allowed values are linear, mlp"),
    }
}

fn limits() -> Limits {
    let mut l = Limits::new(OBS_DIM, ACT_DIM);
    l.max_obs_rows = 256;
    l
}

/// Percentile of sorted nanosecond samples, in µs.
fn pct_us(sorted: &[u64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i] as f64 / 1e3
}

fn shm_config(tag: &str) -> ShmConfig {
    let pid = std::process::id();
    ShmConfig { run: format!("bench{tag}{pid}"), prefix: Some(format!("roamb{pid}{tag}_")), root_path: None }
}

/// The server's observation endpoint and one action client per actor thread.
type Links = (Box<dyn roam_proto::transport::ObsEndpoint>, Vec<Box<dyn ActionClient>>);

/// Connects `clients` action clients to an observation endpoint over `kind`.
fn links(
    kind: TransportKind,
    tcfg: &TransportConfig,
    clients: usize,
    counters: &Arc<RejectCounters>,
    stop: &CancellationToken,
    token: Option<&Token>,
) -> anyhow::Result<Links> {
    let mut actors: Vec<Box<dyn ActionClient>> = Vec::with_capacity(clients);
    let obs_ep: Box<dyn roam_proto::transport::ObsEndpoint> = match kind {
        TransportKind::Inproc => {
            let (ep, conn) = inproc::inference_link(limits(), counters.clone());
            for i in 0..clients {
                actors.push(Box::new(conn.client(i as u32)));
            }
            Box::new(ep)
        }
        TransportKind::Shm => {
            let links = tcfg.shm_links(limits());
            let ep = links.obs_endpoint(counters.clone())?;
            for i in 0..clients {
                actors.push(Box::new(links.action_client(i as u32)?));
            }
            Box::new(ep)
        }
        TransportKind::Grpc => {
            let (ep, addr) = grpc::serve_inference(
                "127.0.0.1:0",
                limits(),
                counters.clone(),
                stop.clone(),
                token.cloned(),
            )?;
            for i in 0..clients {
                let timeout = Duration::from_secs(10);
                actors.push(Box::new(GrpcActionClient::connect(
                    &addr.to_string(),
                    i as u32,
                    timeout,
                    token,
                )?));
            }
            Box::new(ep)
        }
    };
    Ok((obs_ep, actors))
}

/// Each client on its own thread: warms up, waits for all, then measures its round
/// trips for `seconds`; the nanosecond latencies of all, and the measuring window.
fn measure_clients(
    actors: Vec<Box<dyn ActionClient>>,
    batch: usize,
    seconds: f64,
) -> anyhow::Result<(Vec<u64>, f64)> {
    let barrier = Arc::new(std::sync::Barrier::new(actors.len()));
    let budget = Duration::from_secs_f64(seconds);
    let threads: Vec<_> = actors
        .into_iter()
        .enumerate()
        .map(|(i, mut client)| {
            let barrier = barrier.clone();
            std::thread::Builder::new().name(format!("bench-actor-{i}")).spawn(
                move || -> anyhow::Result<Vec<u64>> {
                    let obs: Vec<f32> = (0..batch * OBS_DIM).map(|j| ((i + j) % 13) as f32 * 0.1).collect();
                    let mut actions = vec![0.0f32; batch * ACT_DIM];
                    for _ in 0..200 {
                        client.act(&obs, batch, &mut actions)?;
                    }
                    barrier.wait();
                    let mut lat = Vec::with_capacity(1 << 20);
                    let start = Instant::now();
                    while start.elapsed() < budget {
                        let t = Instant::now();
                        client.act(&obs, batch, &mut actions)?;
                        lat.push(t.elapsed().as_nanos() as u64);
                    }
                    Ok(lat)
                },
            )
        })
        .collect::<Result<_, _>>()?;
    let start = Instant::now();
    let mut lat = Vec::new();
    let mut failure = None;
    for t in threads {
        match t.join() {
            Ok(Ok(l)) => lat.extend(l),
            Ok(Err(e)) => failure = Some(e),
            Err(_) => failure = Some(anyhow::anyhow!("bench actor thread panicked")),
        }
    }
    // The clients started measuring at the barrier, ~when these threads were spawned.
    let elapsed = start.elapsed().as_secs_f64().max(seconds);
    failure.map_or(Ok((lat, elapsed)), Err)
}

fn round_trip(
    kind: TransportKind,
    batch: usize,
    clients: usize,
    policy: &str,
    hidden: &[usize],
    seconds: f64,
    token: Option<&Token>,
) -> anyhow::Result<RoundTrip> {
    let counters = Arc::new(RejectCounters::default());
    let stats = Arc::new(InferenceStats::new(counters.clone()));
    let stop = CancellationToken::new();
    let mut tcfg = TransportConfig { kind, ..Default::default() };
    tcfg.shm = shm_config(&format!("rt{batch}c{clients}"));
    let (obs_ep, actors) = links(kind, &tcfg, clients, &counters, &stop, token)?;
    let policies =
        Policies { active: make_policy(policy, hidden)?, spare: make_policy(policy, hidden)?, version: 1 };
    let server = {
        let (stats, stop) = (stats.clone(), stop.clone());
        std::thread::Builder::new().name("bench-inference".into()).spawn(move || {
            let transport = InferenceTransport { obs: obs_ep, weights: None };
            roam_inference::run(&InferenceConfig::default(), policies, transport, stats, stop)
        })?
    };
    let measured = measure_clients(actors, batch, seconds);
    stop.cancel();
    server.join().map_err(|_| anyhow::anyhow!("inference thread panicked"))??;
    if kind == TransportKind::Shm {
        roam_proto::shm::release_domain(&tcfg.shm)?;
    }
    let (mut lat, elapsed) = measured?;
    lat.sort_unstable();
    let n = lat.len();
    Ok(RoundTrip {
        transport: kind.to_string(),
        batch,
        clients,
        n,
        p50_us: pct_us(&lat, 0.5),
        p99_us: pct_us(&lat, 0.99),
        mean_us: lat.iter().sum::<u64>() as f64 / n.max(1) as f64 / 1e3,
        requests_per_s: n as f64 / elapsed,
        rows_per_s: (n * batch) as f64 / elapsed,
    })
}

/// Rows per second of the bare network at `batch` rows, no transport.
fn raw_forward(policy: &str, hidden: &[usize], batch: usize, seconds: f64) -> anyhow::Result<f64> {
    let mut p = make_policy(policy, hidden)?;
    let obs: Vec<f32> = (0..batch * OBS_DIM).map(|i| (i % 13) as f32 * 0.1).collect();
    let mut out = vec![0.0; batch * ACT_DIM];
    for _ in 0..100 {
        p.act(&obs, batch, &mut out);
    }
    let start = Instant::now();
    let mut n = 0usize;
    while start.elapsed().as_secs_f64() < seconds {
        p.act(&obs, batch, &mut out);
        n += 1;
    }
    std::hint::black_box(&out);
    Ok((n * batch) as f64 / start.elapsed().as_secs_f64())
}

/// The two ends of a weights link, plus whatever must stay alive with them.
type WeightsEnds = (Box<dyn WeightsPublisher>, Box<dyn WeightsSource>, Option<Box<dyn Send>>);

/// A weights link of `kind` for `floats`-float weight sets, both ends in this process.
fn weights_link(
    kind: TransportKind,
    floats: usize,
    shm: &ShmConfig,
    stop: &CancellationToken,
    token: Option<&Token>,
) -> anyhow::Result<WeightsEnds> {
    let counters = Arc::new(RejectCounters::default());
    let mut l = limits();
    l.weight_floats = floats;
    Ok(match kind {
        TransportKind::Inproc => {
            let (p, s) = inproc::weights_link(l, counters.clone());
            (Box::new(p), Box::new(s), None)
        }
        TransportKind::Shm => {
            let links = roam_proto::transport::shm::ShmLinks::new(shm.clone(), l);
            (Box::new(links.weights_publisher()?), Box::new(links.weights_source(counters.clone())?), None)
        }
        TransportKind::Grpc => {
            let (src, p, addr) = grpc::serve_learner(
                "127.0.0.1:0",
                l.clone(),
                counters.clone(),
                4,
                stop.clone(),
                token.cloned(),
            )?;
            let s = GrpcWeightsSource::connect(&addr.to_string(), l, counters.clone(), stop.clone(), token)?;
            (Box::new(p), Box::new(s), Some(Box::new(src)))
        }
    })
}

/// Publish → received-and-validated latency of one full weight set, `reps` times.
fn broadcast(
    kind: TransportKind,
    floats: usize,
    reps: usize,
    token: Option<&Token>,
) -> anyhow::Result<Broadcast> {
    let stop = CancellationToken::new();
    let shm = shm_config("w");
    let (mut publisher, mut source, _keep) = weights_link(kind, floats, &shm, &stop, token)?;
    let flat: Vec<f32> = (0..floats).map(|i| (i % 101) as f32 * 1e-3).collect();
    // Version 1 opens the stream (connection set-up is not broadcast latency).
    publisher.publish(1, &flat)?;
    source.recv_timeout(Duration::from_secs(10))?.context("first weights never arrived")?;
    let mut lat = Vec::with_capacity(reps);
    for v in 2..(reps as u64 + 2) {
        let t = Instant::now();
        publisher.publish(v, &flat)?;
        let w = source.recv_timeout(Duration::from_secs(10))?.context("weights never arrived")?;
        lat.push(t.elapsed().as_nanos() as u64);
        anyhow::ensure!(
            w.version == v && w.flat.len() == floats,
            "got version {} of {} floats",
            w.version,
            w.flat.len()
        );
    }
    drop((publisher, source));
    stop.cancel();
    if kind == TransportKind::Shm {
        roam_proto::shm::release_domain(&shm)?;
    }
    lat.sort_unstable();
    Ok(Broadcast {
        transport: kind.to_string(),
        floats,
        n: lat.len(),
        p50_us: pct_us(&lat, 0.5),
        p99_us: pct_us(&lat, 0.99),
    })
}

/// The flags' ranges, checked before anything is measured.
fn validate(args: &BenchTransportArgs) -> anyhow::Result<()> {
    if !(args.seconds > 0.0 && args.seconds <= 600.0) {
        bail!("--seconds {} is not in (0, 600]", args.seconds);
    }
    if let Some(b) = args.batch
        && !(1..=256).contains(&b)
    {
        bail!("--batch {b} is not in 1..=256");
    }
    if !(1..=64).contains(&args.clients) {
        bail!("--clients {} is not in 1..=64", args.clients);
    }
    if args.hidden.is_empty() || args.hidden.contains(&0) {
        bail!("--hidden {:?}: every width must be >= 1", args.hidden);
    }
    Ok(())
}

pub fn run(args: BenchTransportArgs) -> anyhow::Result<()> {
    validate(&args)?;
    let hidden = args.hidden.clone();
    make_policy(&args.policy, &hidden)?;
    let token =
        args.token.then(|| Token::parse("bench-token_0123456789abcdef", "--token").expect("a valid token"));
    let floats = actor_params(&hidden);
    let kinds = match args.transport {
        Some(k) => vec![k],
        None => vec![TransportKind::Inproc, TransportKind::Shm, TransportKind::Grpc],
    };
    let batches = args.batch.map(|b| vec![b]).unwrap_or_else(|| vec![1, 16, 64]);
    let mut report = Report {
        policy: args.policy.clone(),
        round_trip: Vec::new(),
        raw_forward_rows_per_s_batch64: raw_forward(&args.policy, &hidden, 64, args.seconds)?,
        weights: Vec::new(),
    };
    println!(
        "inference round trip, {} actor thread(s), policy {} ({OBS_DIM} -> {ACT_DIM}){}",
        args.clients,
        args.policy,
        if token.is_some() { ", gRPC with a bearer token" } else { "" }
    );
    println!(
        "{:<8} {:>6} {:>10} {:>10} {:>10} {:>12} {:>12}",
        "transport", "batch", "p50 us", "p99 us", "mean us", "req/s", "rows/s"
    );
    for &k in &kinds {
        for &b in &batches {
            let r = round_trip(k, b, args.clients, &args.policy, &hidden, args.seconds, token.as_ref())
                .with_context(|| format!("round trip over {k} at batch {b}"))?;
            println!(
                "{:<8} {:>6} {:>10.1} {:>10.1} {:>10.1} {:>12.0} {:>12.0}",
                r.transport, r.batch, r.p50_us, r.p99_us, r.mean_us, r.requests_per_s, r.rows_per_s
            );
            report.round_trip.push(r);
        }
    }
    println!("raw forward at batch 64: {:.0} rows/s", report.raw_forward_rows_per_s_batch64);
    println!("weight broadcast, {floats} floats (actor network {:?})", actor_dims(&hidden));
    for &k in &kinds {
        let w =
            broadcast(k, floats, 30, token.as_ref()).with_context(|| format!("weight broadcast over {k}"))?;
        println!("{:<8} p50 {:>9.1} us  p99 {:>9.1} us  (n = {})", w.transport, w.p50_us, w.p99_us, w.n);
        report.weights.push(w);
    }
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    }
    Ok(())
}
