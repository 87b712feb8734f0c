//! The three roles in one test process over the in-process transport: actors step
//! NavEnv (Scene 1, laser pooled to 20 bins in the actor), the inference server
//! serves the learner's actor network, the learner ingests, updates, publishes and
//! checkpoints; then a second learner resumes from the checkpoint. A second test
//! feeds bad batches and checks that none reaches the replay; a third resumes a
//! "killed" learner from its periodic replay save.

mod common;

use std::sync::Arc;

use roam_actor::{ActorConfig, ActorParams};
use roam_inference::{InferenceConfig, InferenceStats, InferenceTransport, Policies};
use roam_learner::{LearnerConfig, LearnerParams, LearnerTransport};
use roam_proto::pb;
use roam_proto::transport::{CancellationToken, InprocHub, TransitionSink};
use roam_proto::validate::{Limits, RejectCounters};
use roam_rl::agent::Agent;
use roam_rl::rate_limiter::RateLimiterConfig;
use roam_rl::reduction::{MinPool, StateReducer};
use roam_rl::td3::{Td3, Td3Config};
use roam_sim::{Env, NavConfig, NavEnv};
use roam_telemetry::{ActorMetrics, InferenceMetrics, LearnerMetrics, Registry};

fn td3(od: usize, ad: usize) -> Td3 {
    let cfg = Td3Config { batch_size: 32, hidden: vec![32, 32], ..Td3Config::default() };
    Td3::new(od, ad, cfg, 5)
}

fn params(dir: &std::path::Path, steps: u64, resume: Option<std::path::PathBuf>) -> LearnerParams {
    LearnerParams {
        learner: LearnerConfig {
            publish_every: 20,
            checkpoint_every: 200,
            log_every: 50,
            ..Default::default()
        },
        steps,
        replay_capacity: 100_000,
        rate: RateLimiterConfig { min_size: 200, samples_per_insert: 0.25, error_buffer: 100.0 },
        seed: 3,
        run_dir: dir.to_path_buf(),
        resume_from: resume,
    }
}

/// One short service run; returns the learner's report and the actors' env steps.
fn service_run(
    dir: &std::path::Path,
    steps: u64,
    resume: Option<std::path::PathBuf>,
) -> (roam_learner::LearnerReport, u64) {
    let nav = NavConfig { scene: 1, ..NavConfig::default() };
    let probe = NavEnv::new(nav.clone()).unwrap();
    let (raw, ad) = (probe.observation_space().dim(), probe.action_space().dim());
    let pool = MinPool::new(raw, nav.beams, 20).unwrap();
    let od = pool.out_dim();
    let mut limits = Limits::new(od, ad);
    limits.max_actors = 2;
    let counters = Arc::new(RejectCounters::default());
    let mut hub = InprocHub::new(limits, counters.clone(), 8);
    let shutdown = CancellationToken::new();
    let agent = td3(od, ad);
    let net = agent.policy().clone();

    let mut reg = Registry::default();
    let lm = LearnerMetrics::register(&mut reg);
    let im = InferenceMetrics::register(&mut Registry::default());
    let lt = LearnerTransport {
        source: Box::new(hub.transition_source.take().unwrap()),
        publisher: Box::new(hub.weights_publisher.take().unwrap()),
        rejected: counters.clone(),
    };
    let it = InferenceTransport {
        obs: Box::new(hub.obs_endpoint.take().unwrap()),
        weights: Some(Box::new(hub.weights_source.take().unwrap())),
    };
    let inf = {
        let s = shutdown.clone();
        let stats = Arc::new(InferenceStats::with_metrics(counters.clone(), im));
        let pol = Policies {
            active: Box::new(reserved(net.clone(), 64)),
            spare: Box::new(reserved(net, 64)),
            version: 0,
        };
        std::thread::spawn(move || roam_inference::run(&InferenceConfig::default(), pol, it, stats, s))
    };
    let mut actors = Vec::new();
    for id in 0..2u32 {
        let (client, sink) = hub.actor_ends(id);
        let s = shutdown.clone();
        let nav = nav.clone();
        let pool = pool.clone();
        actors.push(std::thread::spawn(move || {
            let p = ActorParams {
                actor: ActorConfig { envs: 2, push_batch: 16, ..Default::default() },
                id,
                actors: 2,
                random_steps: 300,
                seed: 11,
                max_steps: 0,
                exploration: Default::default(),
                start_episodes: 0,
                learner_may_restart: false,
            };
            let envs = (0..2).map(|_| NavEnv::new(nav.clone()).unwrap()).collect();
            let m = ActorMetrics::register(&mut Registry::default());
            roam_actor::run(&p, envs, Some(pool), client, sink, m, s)
        }));
    }
    drop(hub);
    let report =
        roam_learner::run(&params(dir, steps, resume), Box::new(agent), lt, lm.clone(), shutdown.clone())
            .unwrap();
    shutdown.cancel();
    let mut actor_steps = 0;
    for a in actors {
        actor_steps += a.join().unwrap().unwrap().env_steps;
    }
    inf.join().unwrap().unwrap();
    assert_eq!(lm.replay_size.get() as usize, report.replay_size);
    // The run-wide gauges `up`'s progress line shows (a resumed run's earlier part included).
    assert_eq!((lm.env_steps.get() as u64, lm.episodes.get() as u64), (report.env_steps, report.episodes));
    (report, actor_steps)
}

#[test]
fn roles_train_checkpoint_and_resume() {
    let dir = std::env::temp_dir().join(format!("roam-learner-svc-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (r, actor_steps) = service_run(&dir, 1500, None);
    assert!(r.finished, "{r:?}");
    assert!(r.env_steps >= 1500 && actor_steps >= r.env_steps, "{r:?} actors {actor_steps}");
    // samples_per_insert 0.25 after min_size 200: about (1500 - 200) / 4 updates.
    assert!(r.updates >= 250, "{r:?}");
    // Initial publish + one every 20 updates.
    assert!(r.version > r.updates / 20, "{r:?}");
    assert!(r.episodes > 0, "{r:?}");
    let latest = std::fs::read_to_string(dir.join("checkpoints/latest")).unwrap();
    assert_eq!(latest.trim(), format!("{}.safetensors", r.version));
    let ck = dir.join("checkpoints").join(latest.trim());
    assert!(ck.is_file());
    let episodes = std::fs::read_to_string(dir.join("episodes.csv")).unwrap();
    assert_eq!(episodes.lines().count() as u64, r.episodes + 1);
    let learner_csv = std::fs::read_to_string(dir.join("learner.csv")).unwrap();
    assert!(learner_csv.lines().count() > (r.updates / 50) as usize, "{learner_csv}");

    // The final checkpoint's replay lies beside it.
    assert!(dir.join("checkpoints/replay.safetensors").is_file());

    // Resume: counters and version continue from the checkpoint, and so do the
    // replay (every transition of both runs is in it: capacity 100,000) and the
    // update-to-data ratio (no second `min_size` warm-up: 0.25 updates per
    // transition over the whole run, less the first run's 200-transition warm-up,
    // give or take the limiter's error buffer of 100).
    let (r2, _) = service_run(&dir, 2500, Some(ck));
    assert!(r2.finished && r2.env_steps >= 2500, "{r2:?}");
    assert!(r2.updates > r.updates && r2.version > r.version, "{r:?} then {r2:?}");
    assert!(r2.episodes > r.episodes);
    assert_eq!(r2.replay_size as u64, r2.env_steps, "{r:?} then {r2:?}");
    let expected = (r2.env_steps - 200) as f64 * 0.25;
    assert!(
        (r2.updates as f64 - expected).abs() <= 110.0,
        "{} updates, expected ~{expected}: {r2:?}",
        r2.updates
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_batches_never_reach_the_replay() {
    let dir = std::env::temp_dir().join(format!("roam-learner-bad-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (od, ad) = (4, 2);
    let (fed, lt) = common::hand_fed(od, ad);
    let (mut sink, counters, lm, reg) = (fed.sink, fed.counters, fed.metrics, fed.registry);
    let limits = Limits { max_actors: 2, ..Limits::new(od, ad) };
    let good = |n: usize, seq: u64| batch(od, ad, n, seq);
    let mut wrong_dim = good(3, 0);
    wrong_dim.obs.pop();
    let mut nan = good(3, 1);
    nan.rewards[1] = f32::NAN;
    let mut stranger = good(3, 2);
    stranger.actor_id = 7;
    let too_many = good(limits.max_transitions + 1, 3);
    for b in [&wrong_dim, &nan, &stranger, &too_many] {
        sink.push(b).unwrap();
    }
    sink.push(&good(5, 4)).unwrap();
    // Steps = 5: the learner stops by itself after the one good batch.
    let mut p = params(&dir, 5, None);
    p.rate.min_size = 1000;
    let agent = td3(od, ad);
    let r = roam_learner::run(&p, Box::new(agent), lt, lm.clone(), CancellationToken::new()).unwrap();
    assert!(r.finished);
    assert_eq!((r.env_steps, r.replay_size, r.updates), (5, 5, 0), "{r:?}");
    assert_eq!(lm.replay_size.get(), 5);
    assert_eq!(counters.total(), 4);
    let text = roam_telemetry::metrics::encode_registry(&reg);
    for reason in ["dimension", "non_finite", "unknown_actor", "too_large"] {
        assert_eq!(lm.rejected.get(reason), 1, "{reason}: {text}");
        assert!(text.contains(&format!("roam_rejected_messages_total{{reason=\"{reason}\"}} 1")), "{text}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The actor network with its buffers sized for the largest batch (no allocation while serving).
fn reserved(mut net: roam_rl::nn::Mlp, rows: usize) -> roam_rl::nn::Mlp {
    net.reserve(rows);
    net
}

/// `n` plausible transitions (finite, varied), numbered from `seq`.
fn batch(od: usize, ad: usize, n: usize, seq: u64) -> pb::TransitionBatch {
    let x = |i: usize| ((seq as usize * 31 + i * 7) % 97) as f32 / 97.0;
    pb::TransitionBatch {
        actor_id: 0,
        seq,
        obs_dim: od as u32,
        act_dim: ad as u32,
        count: n as u32,
        policy_version: 1,
        obs: (0..n * od).map(x).collect(),
        actions: (0..n * ad).map(|i| 2.0 * x(i + 3) - 1.0).collect(),
        rewards: (0..n).map(|i| x(i + 5) - 0.5).collect(),
        next_obs: (0..n * od).map(|i| x(i + 1)).collect(),
        terminated: vec![false; n],
        truncated: vec![false; n],
        episodes: vec![],
    }
}

/// A learner fed by hand from the test thread, running on its own thread.
struct FedRun {
    sink: roam_proto::transport::inproc::InprocTransitionSink,
    learner: std::thread::JoinHandle<Result<roam_learner::LearnerReport, roam_learner::LearnerError>>,
    seq: u64,
}

impl FedRun {
    fn start(p: LearnerParams, od: usize, ad: usize) -> Self {
        let (fed, lt) = common::hand_fed(od, ad);
        let (sink, metrics, hub) = (fed.sink, fed.metrics, fed.hub);
        let learner = std::thread::spawn(move || {
            let _hub = hub; // the other ends stay open while the learner runs
            roam_learner::run(&p, Box::new(td3(od, ad)), lt, metrics, CancellationToken::new())
        });
        FedRun { sink, learner, seq: 0 }
    }
    fn feed(&mut self, od: usize, ad: usize, transitions: usize) {
        for _ in 0..transitions / 50 {
            self.sink.push(&batch(od, ad, 50, self.seq)).unwrap();
            self.seq += 1;
        }
    }
}

#[test]
fn a_killed_learner_resumes_with_its_periodic_replay() {
    let dir = std::env::temp_dir().join(format!("roam-learner-periodic-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (od, ad) = (4, 2);
    let replay_file = dir.join("checkpoints/replay.safetensors");
    let mut p = params(&dir, 3000, None);
    p.learner.checkpoint_every = 20;
    p.learner.replay_save_every_ms = 1;
    p.rate.min_size = 100;

    // Run 1: a periodic save appears while the run goes on; keep a copy of it.
    let mut run = FedRun::start(p.clone(), od, ad);
    run.feed(od, ad, 1000);
    let t0 = std::time::Instant::now();
    while !replay_file.is_file() {
        assert!(t0.elapsed() < std::time::Duration::from_secs(60), "no periodic replay save appeared");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let periodic = std::fs::read(&replay_file).unwrap();
    run.feed(od, ad, 2000);
    let r1 = run.learner.join().unwrap().unwrap();
    assert!(r1.finished && r1.env_steps == 3000 && r1.replay_saves >= 1, "{r1:?}");

    // "kill -9" after that save: the final replay never got written.
    std::fs::write(&replay_file, &periodic).unwrap();
    let saved = roam_rl::checkpoint::Checkpoint::load(&replay_file).unwrap();
    let (saved_len, saved_version) =
        (saved.meta_u64("replay.len").unwrap(), saved.meta_u64("learner.version").unwrap());
    assert!(
        (100..3000).contains(&saved_len) && saved_version < r1.version,
        "{saved_len} {saved_version} {r1:?}"
    );

    // Run 2 resumes from the last checkpoint with the older replay: its transitions
    // plus the new ones, and no second warm-up (updates continue at once).
    let ck = r1.last_checkpoint.clone().unwrap();
    let mut p2 = params(&dir, 3500, Some(ck));
    p2.learner.checkpoint_every = 20;
    p2.rate.min_size = 100;
    let mut run = FedRun::start(p2, od, ad);
    run.feed(od, ad, 500);
    let r2 = run.learner.join().unwrap().unwrap();
    assert!(r2.finished && r2.env_steps == 3500, "{r2:?}");
    assert_eq!(r2.replay_size as u64, saved_len + 500, "{r2:?}");
    assert!(r2.updates > r1.updates, "{r1:?} then {r2:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}
