//! The inference role end to end: batching across actors, hot swap mid-stream that
//! never returns a mixed or dropped batch, rejections counted, and `run` over the
//! gRPC and shared-memory transports built from configuration.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use roam_inference::batcher::Batcher;
use roam_inference::hot_swap::ActiveSlot;
use roam_inference::{
    InferenceConfig, InferenceError, InferenceStats, InferenceTransport, LinearPolicy, Policies, Policy, run,
};
use roam_proto::transport::grpc::{self, GrpcActionClient};
use roam_proto::transport::{
    ActionClient, CancellationToken, ObsEndpoint, Ticket, TransportConfig, TransportError, TransportKind,
    WeightsPublisher, inproc,
};
use roam_proto::validate::{Limits, RejectCounters, RejectReason};

const OD: usize = 3;
const AD: usize = 2;

/// `a_j = sum(o) * (j + 1) + version`: actions identify both the rows and the version.
fn params(version: u64) -> Vec<f32> {
    let mut p = vec![0.0; AD * OD + AD];
    for j in 0..AD {
        p[j * OD..(j + 1) * OD].fill((j + 1) as f32);
        p[AD * OD + j] = version as f32 * 1000.0;
    }
    p
}

fn expected(obs: &[f32], batch: usize, version: u64) -> Vec<f32> {
    (0..batch)
        .flat_map(|r| {
            let s: f32 = obs[r * OD..(r + 1) * OD].iter().sum();
            (0..AD).map(move |j| s * (j + 1) as f32 + version as f32 * 1000.0)
        })
        .collect()
}

fn policies() -> Policies {
    let mut a = LinearPolicy::new(OD, AD);
    a.load_params(0, &params(0)).unwrap();
    Policies { active: Box::new(a), spare: Box::new(LinearPolicy::new(OD, AD)), version: 0 }
}

fn limits() -> Limits {
    let mut l = Limits::new(OD, AD);
    l.weight_floats = AD * OD + AD;
    l
}

/// `run` on a thread of its own until `stop` is cancelled; join it for `run`'s result.
fn serve(
    cfg: &InferenceConfig,
    policies: Policies,
    transport: InferenceTransport,
    stats: &Arc<InferenceStats>,
    stop: &CancellationToken,
) -> std::thread::JoinHandle<Result<(), InferenceError>> {
    let (cfg, stats, stop) = (cfg.clone(), stats.clone(), stop.clone());
    std::thread::spawn(move || run(&cfg, policies, transport, stats, stop))
}

/// A scripted endpoint: every request is queued before the batcher looks.
struct Scripted {
    queue: Vec<(Ticket, Vec<f32>)>,
    answers: Vec<(Ticket, Vec<f32>, u64)>,
}

impl ObsEndpoint for Scripted {
    fn try_next(&mut self, obs: &mut Vec<f32>) -> Result<Option<Ticket>, TransportError> {
        if self.queue.is_empty() {
            return Ok(None);
        }
        let (t, o) = self.queue.remove(0);
        obs.extend_from_slice(&o);
        Ok(Some(t))
    }
    fn wait(&mut self, _timeout: Duration) -> Result<(), TransportError> {
        Ok(())
    }
    fn respond(&mut self, t: Ticket, actions: &[f32], v: u64) -> Result<(), TransportError> {
        self.answers.push((t, actions.to_vec(), v));
        Ok(())
    }
}

/// Counts forward passes to check that waiting requests share one.
struct Counting(LinearPolicy, Arc<std::sync::atomic::AtomicUsize>);
impl Policy for Counting {
    fn obs_dim(&self) -> usize {
        self.0.obs_dim()
    }
    fn act_dim(&self) -> usize {
        self.0.act_dim()
    }
    fn act(&mut self, obs: &[f32], batch: usize, out: &mut [f32]) {
        self.1.fetch_add(1, Ordering::Relaxed);
        self.0.act(obs, batch, out)
    }
    fn params_len(&self) -> usize {
        self.0.params_len()
    }
    fn load_params(&mut self, v: u64, flat: &[f32]) -> Result<(), roam_inference::PolicyError> {
        self.0.load_params(v, flat)
    }
}

#[test]
fn waiting_requests_of_all_actors_share_one_forward_pass() {
    let calls = Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let mut lp = LinearPolicy::new(OD, AD);
    lp.load_params(4, &params(4)).unwrap();
    let mut slot = ActiveSlot::fixed(Box::new(Counting(lp, calls.clone())), 4);
    let batches = [1usize, 3, 2, 5];
    let queue: Vec<_> = batches
        .iter()
        .enumerate()
        .map(|(a, &b)| {
            let obs: Vec<f32> = (0..b * OD).map(|i| (a * 10 + i) as f32).collect();
            (Ticket { slot: a, actor_id: a as u32, seq: 1, batch: b }, obs)
        })
        .collect();
    let inputs: Vec<_> = queue.iter().map(|(_, o)| o.clone()).collect();
    let mut ep = Scripted { queue, answers: vec![] };
    let stats = InferenceStats::default();
    let mut b = Batcher::new(InferenceConfig { max_wait_us: 0, ..Default::default() }, OD, AD);
    assert_eq!(b.step(&mut ep, &mut slot, &stats).unwrap(), 4);
    assert_eq!(calls.load(Ordering::Relaxed), 1, "one forward pass for the four waiting requests");
    for (i, (t, a, v)) in ep.answers.iter().enumerate() {
        assert_eq!(t.actor_id, i as u32);
        assert_eq!(*v, 4);
        assert_eq!(a, &expected(&inputs[i], batches[i], 4));
    }
    assert_eq!(stats.batch_size.count(), 1);
    assert_eq!(stats.batch_size.sum(), 11);
    assert_eq!(InferenceStats::get(&stats.rows), 11);
}

#[test]
fn max_batch_rows_splits_a_long_queue() {
    let mut slot = ActiveSlot::fixed(Box::new(LinearPolicy::new(OD, AD)), 0);
    let queue = (0..10)
        .map(|a| (Ticket { slot: a, actor_id: a as u32, seq: 1, batch: 2 }, vec![1.0; 2 * OD]))
        .collect();
    let mut ep = Scripted { queue, answers: vec![] };
    let stats = InferenceStats::default();
    let mut b =
        Batcher::new(InferenceConfig { max_batch_rows: 8, max_wait_us: 0, ..Default::default() }, OD, AD);
    assert_eq!(b.step(&mut ep, &mut slot, &stats).unwrap(), 4);
    assert_eq!(b.step(&mut ep, &mut slot, &stats).unwrap(), 4);
    assert_eq!(b.step(&mut ep, &mut slot, &stats).unwrap(), 2);
    assert_eq!(ep.answers.len(), 10);
}

#[test]
fn hot_swap_mid_stream_never_mixes_or_drops_a_batch() {
    let counters = Arc::new(RejectCounters::default());
    let stats = Arc::new(InferenceStats::new(counters.clone()));
    let (ep, conn) = inproc::inference_link(limits(), counters.clone());
    let (mut wpub, wsrc) = inproc::weights_link(limits(), counters.clone());
    let stop = CancellationToken::new();
    let server = serve(
        &InferenceConfig { max_wait_us: 200, ..Default::default() },
        policies(),
        InferenceTransport { obs: Box::new(ep), weights: Some(Box::new(wsrc)) },
        &stats,
        &stop,
    );
    const LAST: u64 = 40;
    let publisher = std::thread::spawn(move || {
        for v in 1..=LAST {
            wpub.publish(v, &params(v)).unwrap();
            std::thread::sleep(Duration::from_millis(2));
        }
        wpub
    });
    let actors: Vec<_> = (0..3u32)
        .map(|id| {
            let mut c = conn.client(id);
            std::thread::spawn(move || {
                let mut last_v = 0;
                let mut n = 0u32;
                let deadline = Instant::now() + Duration::from_secs(30);
                // Keep going until the final version has been seen, with a floor of 300 requests.
                while n < 300 || last_v < LAST {
                    assert!(Instant::now() < deadline, "actor {id} never saw version {LAST} (at {last_v})");
                    let batch = 1 + (n as usize % 4);
                    let obs: Vec<f32> =
                        (0..batch * OD).map(|i| (id * 7 + n + i as u32) as f32 * 0.01).collect();
                    let mut a = vec![f32::NAN; batch * AD];
                    let r = c.act(&obs, batch, &mut a).unwrap();
                    assert_eq!(r.seq, n as u64 + 1, "answers arrive in order, none dropped");
                    // Every row of the batch was computed by the version it reports.
                    assert_eq!(
                        a,
                        expected(&obs, batch, r.policy_version),
                        "batch of version {}",
                        r.policy_version
                    );
                    assert!(
                        r.policy_version >= last_v,
                        "version went back from {last_v} to {}",
                        r.policy_version
                    );
                    last_v = r.policy_version;
                    n += 1;
                }
                n
            })
        })
        .collect();
    let total: u32 = actors.into_iter().map(|a| a.join().unwrap()).sum();
    let _wpub = publisher.join().unwrap();
    stop.cancel();
    server.join().unwrap().unwrap();
    assert_eq!(InferenceStats::get(&stats.requests), total as u64);
    assert_eq!(InferenceStats::get(&stats.policy_version), LAST);
    assert!(InferenceStats::get(&stats.weight_swaps) >= 1);
    assert_eq!(counters.total(), 0);
}

#[test]
fn wrong_length_weights_keep_the_old_version_serving() {
    let counters = Arc::new(RejectCounters::default());
    let stats = Arc::new(InferenceStats::new(counters.clone()));
    let (ep, conn) = inproc::inference_link(limits(), counters.clone());
    let mut l = limits();
    l.weight_floats = 0; // let the bad set through the transport so the policy refuses it
    let (mut wpub, wsrc) = inproc::weights_link(l, counters.clone());
    let stop = CancellationToken::new();
    let server = serve(
        &InferenceConfig::default(),
        policies(),
        InferenceTransport { obs: Box::new(ep), weights: Some(Box::new(wsrc)) },
        &stats,
        &stop,
    );
    wpub.publish(1, &[1.0; 3]).unwrap();
    let mut c = conn.client(0);
    let deadline = Instant::now() + Duration::from_secs(10);
    while InferenceStats::get(&stats.weight_load_errors) == 0 {
        assert!(Instant::now() < deadline, "the bad weights were never tried");
        std::thread::sleep(Duration::from_millis(2));
    }
    let obs = [1.0, 2.0, 3.0];
    let mut a = [0.0; AD];
    let r = c.act(&obs, 1, &mut a).unwrap();
    assert_eq!(r.policy_version, 0);
    assert_eq!(a.to_vec(), expected(&obs, 1, 0));
    stop.cancel();
    server.join().unwrap().unwrap();
}

#[test]
fn rejected_observations_are_counted_in_the_stats() {
    let counters = Arc::new(RejectCounters::default());
    let stats = Arc::new(InferenceStats::new(counters.clone()));
    let (ep, conn) = inproc::inference_link(limits(), counters.clone());
    let stop = CancellationToken::new();
    let server = serve(
        &InferenceConfig::default(),
        policies(),
        InferenceTransport { obs: Box::new(ep), weights: None },
        &stats,
        &stop,
    );
    let mut c = conn.client(0);
    let err = c.act(&[1.0, f32::NAN, 0.0], 1, &mut [0.0; AD]).unwrap_err();
    assert!(matches!(err, TransportError::Rejected(ref r) if r.reason == RejectReason::NonFinite), "{err}");
    assert!(c.act(&[1.0; 4], 1, &mut [0.0; AD]).is_err());
    assert_eq!(stats.rejected.get(RejectReason::NonFinite), 1);
    assert_eq!(stats.rejected.get(RejectReason::Dimension), 1);
    assert_eq!(InferenceStats::get(&stats.requests), 0);
    stop.cancel();
    server.join().unwrap().unwrap();
}

#[test]
fn bad_config_names_the_key_and_range() {
    let cfg = InferenceConfig { max_batch_rows: 0, ..Default::default() };
    let msg = roam_config_core::Validate::validate(&cfg, &"inference".into()).unwrap_err().to_string();
    assert!(msg.contains("`inference.max_batch_rows` = 0") && msg.contains("1..=65536"), "{msg}");
}

/// `run` over a transport built from configuration: the learner side is played by the test.
fn serve_from_config(kind: TransportKind, tag: &str) {
    let counters = Arc::new(RejectCounters::default());
    let stats = Arc::new(InferenceStats::new(counters.clone()));
    let stop = CancellationToken::new();
    let mut cfg = TransportConfig { kind, inference_addr: "127.0.0.1:0".into(), ..Default::default() };
    cfg.shm.run = format!("inf{tag}{}", std::process::id());
    cfg.shm.prefix = Some(format!("roamti{}{tag}_", std::process::id()));
    // The learner's weights publisher.
    let (mut wpub, _keep): (Box<dyn WeightsPublisher>, Option<Box<dyn std::any::Any>>) = match kind {
        TransportKind::Grpc => {
            let (src, p, addr) =
                grpc::serve_learner("127.0.0.1:0", limits(), counters.clone(), 4, stop.clone(), None)
                    .unwrap();
            cfg.learner_addr = addr.to_string();
            (Box::new(p), Some(Box::new(src)))
        }
        _ => (Box::new(cfg.shm_links(limits()).weights_publisher().unwrap()), None),
    };
    let (transport, addr) = InferenceTransport::connect(&cfg, limits(), counters.clone(), &stop).unwrap();
    let server = serve(&InferenceConfig::default(), policies(), transport, &stats, &stop);
    let mut client: Box<dyn ActionClient> = match kind {
        TransportKind::Grpc => Box::new(
            GrpcActionClient::connect(&addr.unwrap().to_string(), 0, Duration::from_secs(10), None).unwrap(),
        ),
        _ => Box::new(cfg.shm_links(limits()).action_client(0).unwrap()),
    };
    wpub.publish(5, &params(5)).unwrap();
    let obs = [0.5, 1.0, 1.5];
    let mut a = [0.0; AD];
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        wpub.tick().unwrap();
        let r = client.act(&obs, 1, &mut a).unwrap();
        assert_eq!(a.to_vec(), expected(&obs, 1, r.policy_version));
        if r.policy_version == 5 {
            break;
        }
        assert!(Instant::now() < deadline, "version 5 never served");
        std::thread::sleep(Duration::from_millis(5));
    }
    drop(client);
    stop.cancel();
    server.join().unwrap().unwrap();
    drop(wpub);
    if kind == TransportKind::Shm {
        assert!(roam_proto::shm::release_domain(&cfg.shm).unwrap());
        let left: Vec<_> = std::fs::read_dir("/dev/shm")
            .unwrap()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().starts_with(cfg.shm.prefix.as_deref().unwrap()))
            .collect();
        assert!(left.is_empty(), "stale segments: {left:?}");
    }
}

#[test]
fn run_over_grpc_serves_the_published_weights() {
    serve_from_config(TransportKind::Grpc, "g");
}

#[test]
fn run_over_shm_serves_the_published_weights_and_cleans_up() {
    serve_from_config(TransportKind::Shm, "s");
}

#[test]
fn stats_feed_the_roles_prometheus_metrics() {
    let mut registry = prometheus_client::registry::Registry::default();
    let metrics = roam_telemetry::metrics::InferenceMetrics::register(&mut registry);
    let counters = Arc::new(RejectCounters::default());
    let stats = Arc::new(InferenceStats::with_metrics(counters.clone(), metrics.clone()));
    let (ep, conn) = inproc::inference_link(limits(), counters.clone());
    let stop = CancellationToken::new();
    let server = serve(
        &InferenceConfig::default(),
        Policies { version: 3, ..policies() },
        InferenceTransport { obs: Box::new(ep), weights: None },
        &stats,
        &stop,
    );
    let mut c = conn.client(0);
    for _ in 0..5 {
        c.act(&[1.0, 2.0, 3.0], 1, &mut [0.0; AD]).unwrap();
    }
    assert!(c.act(&[f32::NAN, 2.0, 3.0], 1, &mut [0.0; AD]).is_err());
    stop.cancel();
    server.join().unwrap().unwrap();
    stats.sync_rejections();
    assert_eq!(metrics.rejected.get("non_finite"), 1);
    let mut text = String::new();
    prometheus_client::encoding::text::encode(&mut text, &registry).unwrap();
    assert!(text.contains("roam_inference_batch_size_count 5"), "{text}");
    assert!(text.contains("roam_inference_latency_seconds_count 5"), "{text}");
    assert!(text.contains("roam_policy_version 3"), "{text}");
    assert!(text.contains("roam_rejected_messages_total{reason=\"non_finite\"} 1"), "{text}");
}

#[test]
fn mlp_policy_acts_as_its_forward_pass_and_refuses_wrong_weights() {
    use rand::SeedableRng;
    use roam_rl::nn::{Activation, Mlp};
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let mut m = Mlp::new(&[OD, 8, AD], Activation::Relu, Activation::Tanh, &mut rng);
    let obs = [0.1, -0.2, 0.3, 1.0, 0.5, -0.5];
    let want = m.forward(&obs, 2).to_vec();
    let p: &mut dyn Policy = &mut m;
    assert_eq!((p.obs_dim(), p.act_dim()), (OD, AD));
    let mut out = [0.0; 2 * AD];
    p.act(&obs, 2, &mut out);
    assert_eq!(out.to_vec(), want);
    let n = p.params_len();
    assert!(matches!(
        p.load_params(3, &vec![0.0; n - 1]),
        Err(roam_inference::PolicyError::Engine { version: 3, .. })
    ));
    p.load_params(4, &vec![0.0; n]).unwrap();
    p.act(&obs, 2, &mut out);
    assert_eq!(out, [0.0; 2 * AD]);
}
