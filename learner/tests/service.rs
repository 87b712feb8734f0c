//! The learner in the service, once for each algorithm (TD3, DDPG, Double DQN): the
//! three roles in one test process over the in-process transport. Actors step
//! NavEnv (Scene 1, laser pooled to 20 bins in the actor) with the algorithm's
//! exploration (Gaussian, or ε-greedy over the 3 × 3 action grid), the inference
//! server serves the learner's published network (the actor, or the Q-network's
//! greedy action), the learner ingests, updates, publishes and checkpoints; then a
//! second learner resumes from the checkpoint with its replay. For Double DQN a
//! rogue batch with an off-grid action is queued first and must be rejected and
//! counted. The hand-fed tests check that malformed and off-grid batches never
//! reach the replay, and that a learner resumed from an earlier checkpoint (as
//! after kill -9) gets exactly that checkpoint's replay and CSV rows.

mod common;

use common::batch;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use roam_actor::{ActorConfig, ActorParams, Exploration};
use roam_inference::{GreedyQPolicy, InferenceConfig, InferenceStats, InferenceTransport, Policies};
use roam_learner::{LearnerConfig, LearnerParams, LearnerReport, LearnerTransport};
use roam_proto::pb;
use roam_proto::transport::{CancellationToken, InprocHub, TransitionSink};
use roam_proto::validate::{Limits, RejectCounters, RejectReason};
use roam_rl::agent::Agent;
use roam_rl::checkpoint::Checkpoint;
use roam_rl::ddpg::{Ddpg, DdpgConfig};
use roam_rl::ddqn::{ActionGrid, Ddqn, DdqnConfig, EpsilonSchedule};
use roam_rl::rate_limiter::RateLimiterConfig;
use roam_rl::reducer::Reducer;
use roam_rl::reduction::{MinPool, StateReducer};
use roam_rl::td3::{Td3, Td3Config};
use roam_run::{ActionMapping, CheckpointMeta, RunDir};
use roam_sim::{Env, NavConfig, NavEnv};
use roam_telemetry::{ActorMetrics, InferenceMetrics, LearnerMetrics, Registry};
use roam_tests::scratch;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Algo {
    Td3,
    Ddpg,
    Ddqn,
}

fn ddqn_cfg() -> DdqnConfig {
    DdqnConfig {
        batch_size: 32,
        hidden: vec![32, 32],
        bins: 3,
        target_update_every: 50,
        ..Default::default()
    }
}

impl Algo {
    fn name(self) -> &'static str {
        match self {
            Algo::Td3 => "td3",
            Algo::Ddpg => "ddpg",
            Algo::Ddqn => "ddqn",
        }
    }

    fn agent(self, od: usize, ad: usize) -> Box<dyn Agent> {
        match self {
            Algo::Td3 => {
                let cfg = Td3Config { batch_size: 32, hidden: vec![32, 32], ..Td3Config::default() };
                Box::new(Td3::new(od, ad, cfg, 5))
            }
            Algo::Ddpg => {
                let cfg = DdpgConfig { batch_size: 32, hidden: vec![32, 32], ..DdpgConfig::default() };
                Box::new(Ddpg::new(od, ad, cfg, 5))
            }
            Algo::Ddqn => Box::new(Ddqn::new(od, ad, ddqn_cfg(), 5)),
        }
    }

    fn exploration(self, grid: Option<ActionGrid>) -> Exploration {
        match grid {
            Some(grid) => Exploration::EpsilonGreedy { grid, schedule: EpsilonSchedule::new(&ddqn_cfg()) },
            None => Exploration::default(),
        }
    }
}

fn params(dir: &Path, steps: u64, resume: Option<PathBuf>) -> LearnerParams {
    let mut p = common::params(dir, steps);
    p.learner.publish_every = 20;
    p.learner.checkpoint_every = 200;
    p.learner.log_every = 50;
    p.replay_capacity = 100_000;
    p.rate = RateLimiterConfig { min_size: 200, samples_per_insert: 0.25, error_buffer: 100.0 };
    p.resume_from = resume;
    p
}

/// The served network with its buffers sized for the largest batch (no allocation while serving).
fn reserved(mut net: roam_rl::nn::Mlp, rows: usize) -> roam_rl::nn::Mlp {
    net.reserve(rows);
    net
}

/// The inference server's policies: the actor network itself, or the greedy action
/// of the Q-network over `grid`.
fn policies(net: roam_rl::nn::Mlp, grid: Option<ActionGrid>) -> Policies {
    let serve = |q: roam_rl::nn::Mlp| -> Box<dyn roam_inference::Policy> {
        match grid {
            Some(g) => Box::new(GreedyQPolicy::new(reserved(q, 64), g).unwrap()),
            None => Box::new(reserved(q, 64)),
        }
    };
    Policies { active: serve(net.clone()), spare: serve(net), version: 0 }
}

struct Run {
    report: LearnerReport,
    actors: Vec<roam_actor::ActorReport>,
    counters: Arc<RejectCounters>,
    metrics_text: String,
    lm: LearnerMetrics,
}

/// One short service run of `algo`; for Double DQN a rogue sink first queues one
/// off-grid batch.
fn service_run(algo: Algo, dir: &Path, steps: u64, resume: Option<PathBuf>) -> Run {
    let nav = NavConfig { scene: 1, ..NavConfig::default() };
    let probe = NavEnv::new(nav.clone()).unwrap();
    let (raw, ad) = (probe.observation_space().dim(), probe.action_space().dim());
    let pool = MinPool::new(raw, nav.beams, 20).unwrap();
    let od = pool.out_dim();
    let limits = Limits { max_actors: 2, ..Limits::new(od, ad) };
    let counters = Arc::new(RejectCounters::default());
    let mut hub = InprocHub::new(limits, counters.clone(), 8);
    let shutdown = CancellationToken::new();
    let agent = algo.agent(od, ad);
    let grid = agent.action_grid();
    assert_eq!(grid.is_some(), algo == Algo::Ddqn);
    let net = agent.policy().clone();
    let mut rogue = hub.transitions.sink();
    if let Some(g) = grid {
        assert_eq!(g, ActionGrid::new(3, ad));
        assert_eq!(net.out_dim(), g.n_actions(), "the published network is the Q-network");
        // Off the grid in dimension 1 (3 bins: -1, 0, 1); transport-valid otherwise.
        rogue.push(&with_action(batch(od, ad, 8, 0), &[0.0, 0.3])).unwrap();
    }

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
        let (s, pol) = (shutdown.clone(), policies(net, grid));
        let stats = Arc::new(InferenceStats::with_metrics(counters.clone(), im));
        std::thread::spawn(move || roam_inference::run(&InferenceConfig::default(), pol, it, stats, s))
    };
    let mut actors = Vec::new();
    for id in 0..2u32 {
        let (client, sink) = hub.actor_ends(id);
        let (s, nav, pool) = (shutdown.clone(), nav.clone(), pool.clone());
        let exploration = algo.exploration(grid);
        actors.push(std::thread::spawn(move || {
            let p = ActorParams {
                actor: ActorConfig { envs: 2, push_batch: 16, ..Default::default() },
                id,
                actors: 2,
                random_steps: 300,
                seed: 11,
                max_steps: 0,
                exploration,
                start_episodes: 0,
                learner_may_restart: false,
                n_step: 1,
                gamma: 0.99,
            };
            let envs = (0..2).map(|_| NavEnv::new(nav.clone()).unwrap()).collect();
            let m = ActorMetrics::register(&mut Registry::default());
            roam_actor::run(&p, envs, Some(Reducer::MinPool(pool)), client, sink, m, s)
        }));
    }
    drop(hub);
    let mut p = params(dir, steps, resume);
    if algo == Algo::Ddpg {
        // DDPG's runs sample by priority, so the roles' prioritized path (weighted
        // draws, the TD errors handed back, a restored replay's priorities) runs end
        // to end with checkpoint and resume; TD3 and Double DQN sample uniformly.
        p.replay_priority = roam_rl::priority::PriorityConfig { alpha: 0.6, ..Default::default() };
    }
    let report = roam_learner::run(&p, agent, lt, lm.clone(), shutdown.clone()).unwrap();
    shutdown.cancel();
    let actors = actors.into_iter().map(|a| a.join().unwrap().unwrap()).collect();
    inf.join().unwrap().unwrap();
    drop(rogue);
    assert_eq!(lm.replay_size.get() as usize, report.replay_size);
    // The run-wide gauges `up`'s progress line shows (a resumed run's earlier part included).
    assert_eq!((lm.env_steps.get() as u64, lm.episodes.get() as u64), (report.env_steps, report.episodes));
    let metrics_text = roam_telemetry::metrics::encode_registry(&reg);
    Run { report, actors, counters, metrics_text, lm }
}

/// ε after `episodes` episodes by the paper's rule, computed as the actor does.
fn epsilon_after(episodes: u64) -> f32 {
    let mut s = EpsilonSchedule::new(&ddqn_cfg());
    (0..episodes).for_each(|_| s.end_episode());
    s.epsilon()
}

/// The checks of Double DQN's first run: exactly the rogue batch was off the grid,
/// and each actor's ε followed the schedule over its own episodes.
fn check_off_grid_and_epsilon(run: &Run) {
    // Every actor batch (warm-up, ε-random and the server's greedy actions) was on it.
    assert_eq!(run.counters.get(RejectReason::OffGrid), 1);
    assert_eq!(run.counters.total(), 1);
    assert_eq!(run.lm.rejected.get("off_grid"), 1);
    let line = "roam_rejected_messages_total{reason=\"off_grid\"} 1";
    assert!(run.metrics_text.contains(line), "{}", run.metrics_text);
    for a in &run.actors {
        assert!(a.episodes > 0, "{a:?}");
        assert_eq!(a.epsilon, Some(epsilon_after(a.episodes)), "{a:?}");
        assert!(a.epsilon.unwrap() < 1.0);
        assert!(a.last_policy_version > 1, "the actors were served published weights: {a:?}");
    }
}

/// Trains, checks the run directory, resumes, checks the continuation.
fn train_checkpoint_and_resume(algo: Algo) {
    let dir = scratch(&format!("learner-svc-{}", algo.name()));
    let run = service_run(algo, &dir, 1500, None);
    let r = &run.report;
    assert!(r.finished, "{r:?}");
    // A rogue batch (Double DQN, 8 transitions) never counted; the rest came from actors.
    let actor_steps: u64 = run.actors.iter().map(|a| a.env_steps).sum();
    assert!(r.env_steps >= 1500 && actor_steps >= r.env_steps, "{r:?} actors {actor_steps}");
    assert_eq!(r.replay_size as u64, r.env_steps);
    // samples_per_insert 0.25 after min_size 200: about (1500 - 200) / 4 updates.
    assert!(r.updates >= 250, "{r:?}");
    // Initial publish + one every 20 updates.
    assert!(r.version > r.updates / 20, "{r:?}");
    assert!(r.episodes > 0, "{r:?}");
    if algo == Algo::Ddqn {
        check_off_grid_and_epsilon(&run);
    } else {
        assert_eq!(run.counters.total(), 0);
        assert!(run.actors.iter().all(|a| a.epsilon.is_none()));
    }
    let ck_path = check_run_dir(algo, &dir, r);

    // Resume: counters and version continue from the checkpoint, and so do the
    // replay (every transition of both runs is in it: capacity 100,000) and the
    // update-to-data ratio (no second `min_size` warm-up: 0.25 updates per
    // transition over the whole run, less the first run's 200-transition warm-up,
    // give or take the limiter's error buffer of 100).
    let run2 = service_run(algo, &dir, 2500, Some(ck_path));
    let r2 = &run2.report;
    assert!(r2.finished && r2.env_steps >= 2500, "{r2:?}");
    assert!(r2.updates > r.updates && r2.version > r.version, "{r:?} then {r2:?}");
    assert!(r2.episodes > r.episodes);
    assert_eq!(r2.replay_size as u64, r2.env_steps, "{r:?} then {r2:?}");
    let expected = (r2.env_steps - 200) as f64 * 0.25;
    let off = (r2.updates as f64 - expected).abs();
    assert!(off <= 110.0, "{} updates, expected ~{expected}: {r2:?}", r2.updates);
    let rogue = if algo == Algo::Ddqn { 1 } else { 0 };
    assert_eq!(run2.counters.get(RejectReason::OffGrid), rogue);
}

/// The first run's files: `latest`, the checkpoint and its metadata, the replay
/// beside it, one CSV row per episode and per logging interval. Returns the
/// checkpoint.
fn check_run_dir(algo: Algo, dir: &Path, r: &LearnerReport) -> PathBuf {
    let latest = std::fs::read_to_string(dir.join("checkpoints/latest")).unwrap();
    assert_eq!(latest.trim(), format!("{}.safetensors", r.version));
    let ck_path = dir.join("checkpoints").join(latest.trim());
    assert_eq!(r.last_checkpoint.as_ref(), Some(&ck_path));
    let ck = Checkpoint::load(&ck_path).unwrap();
    assert_eq!(ck.meta_str("algo").unwrap(), algo.name());
    assert_eq!(ck.meta_u64("updates").unwrap(), r.updates);
    let meta: CheckpointMeta = serde_json::from_str(ck.meta_str(CheckpointMeta::KEY).unwrap()).unwrap();
    assert_eq!((meta.format_version, meta.algorithm.as_str()), (1, algo.name()));
    let c = meta.learner.unwrap();
    assert_eq!((c.version, c.env_steps, c.episodes), (r.version, r.env_steps, r.episodes));
    assert_eq!(matches!(meta.action, ActionMapping::Grid { bins: 3, .. }), algo == Algo::Ddqn, "{meta:?}");
    assert_eq!(meta.env.scene, Some(1));
    // Checkpoints every 200 updates, keep_checkpoints of them kept.
    let kept = std::fs::read_dir(dir.join("checkpoints"))
        .unwrap()
        .filter(|e| e.as_ref().unwrap().file_name().to_str().unwrap().ends_with(".safetensors"))
        .count();
    assert!(kept <= LearnerConfig::default().keep_checkpoints + 1, "{kept} files");
    // The final checkpoint's replay manifest: every transition of the run.
    let m =
        RunDir::open(dir).unwrap().replay_manifest(r.version).unwrap().expect("the final replay manifest");
    assert_eq!((m.checkpoint_version, m.len()), (r.version, r.env_steps));
    let episodes = std::fs::read_to_string(dir.join("episodes.csv")).unwrap();
    assert_eq!(episodes.lines().count() as u64, r.episodes + 1);
    let learner_csv = std::fs::read_to_string(dir.join("learner.csv")).unwrap();
    assert!(learner_csv.lines().count() > (r.updates / 50) as usize, "{learner_csv}");
    let rows: Vec<roam_run::LearnerRow> = roam_run::read_rows(&dir.join("learner.csv")).unwrap();
    assert!(
        rows.windows(2).all(|w| w[0].updates < w[1].updates && w[0].policy_version <= w[1].policy_version)
    );
    ck_path
}

#[test]
fn td3_roles_train_checkpoint_and_resume() {
    train_checkpoint_and_resume(Algo::Td3);
}

/// With prioritized replay (`service_run`).
#[test]
fn ddpg_roles_train_checkpoint_and_resume() {
    train_checkpoint_and_resume(Algo::Ddpg);
}

#[test]
fn ddqn_roles_train_reject_off_grid_and_resume() {
    train_checkpoint_and_resume(Algo::Ddqn);
}

/// `b` with every row's action set to `action`.
fn with_action(mut b: pb::TransitionBatch, action: &[f32]) -> pb::TransitionBatch {
    b.actions = action.iter().copied().cycle().take(b.count as usize * action.len()).collect();
    b
}

/// Runs a hand-fed learner until it has taken `steps` transitions (it stops by
/// itself; `min_size` out of reach, so no update runs) and returns its report.
fn run_to(
    algo: Algo,
    dir: &Path,
    (od, ad): (usize, usize),
    steps: u64,
    lt: LearnerTransport,
    lm: &LearnerMetrics,
) -> LearnerReport {
    let mut p = params(dir, steps, None);
    p.rate.min_size = 1000;
    let r = roam_learner::run(&p, algo.agent(od, ad), lt, lm.clone(), CancellationToken::new()).unwrap();
    assert!(r.finished, "{algo:?} stops by itself at {steps} steps: {r:?}");
    r
}

/// Malformed batches (the transport's checks) are rejected for every algorithm.
#[test]
fn bad_batches_never_reach_the_replay() {
    for algo in [Algo::Td3, Algo::Ddpg, Algo::Ddqn] {
        let dir = scratch(&format!("learner-bad-{}", algo.name()));
        let (od, ad) = (4, 2);
        let (fed, lt) = common::hand_fed(od, ad);
        let (mut sink, counters, lm, reg) = (fed.sink, fed.counters, fed.metrics, fed.registry);
        let limits = Limits { max_actors: 2, ..Limits::new(od, ad) };
        // On the grid (3 bins) so that Double DQN takes the good batch too.
        let good = |n: usize, seq: u64| with_action(batch(od, ad, n, seq), &[1.0, -1.0]);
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
        let r = run_to(algo, &dir, (od, ad), 5, lt, &lm);
        assert_eq!((r.env_steps, r.replay_size, r.updates), (5, 5, 0), "{algo:?} {r:?}");
        assert_eq!(lm.replay_size.get(), 5);
        assert_eq!(counters.total(), 4);
        let text = roam_telemetry::metrics::encode_registry(&reg);
        for reason in ["dimension", "non_finite", "unknown_actor", "too_large"] {
            assert_eq!(lm.rejected.get(reason), 1, "{reason}: {text}");
            assert!(
                text.contains(&format!("roam_rejected_messages_total{{reason=\"{reason}\"}} 1")),
                "{text}"
            );
        }
    }
}

/// Off-grid batches reach the replay of the continuous algorithms (any action in
/// [-1, 1] is theirs) and never that of Double DQN.
#[test]
fn off_grid_batches_never_reach_the_ddqn_replay() {
    for algo in [Algo::Td3, Algo::Ddpg, Algo::Ddqn] {
        let dir = scratch(&format!("learner-grid-{}", algo.name()));
        let (od, ad) = (4, 2);
        let (fed, lt) = common::hand_fed(od, ad);
        let (mut sink, counters, lm, reg) = (fed.sink, fed.counters, fed.metrics, fed.registry);
        // bins = 3: values -1, 0, 1. Between two bins, just past the tolerance, and on
        // the grid except for one row.
        let mut one_bad_row = with_action(batch(od, ad, 4, 2), &[1.0, -1.0]);
        one_bad_row.actions[5] = 0.5;
        let off = [
            with_action(batch(od, ad, 3, 0), &[0.5, 0.0]),
            with_action(batch(od, ad, 3, 1), &[1.0, 1e-3]),
            one_bad_row,
        ];
        for b in &off {
            sink.push(b).unwrap();
        }
        sink.push(&with_action(batch(od, ad, 5, 3), &[0.0, -1.0])).unwrap();
        let steps = if algo == Algo::Ddqn { 5 } else { 15 };
        let r = run_to(algo, &dir, (od, ad), steps, lt, &lm);
        assert_eq!((r.env_steps, r.replay_size, r.updates), (steps, steps as usize, 0), "{algo:?} {r:?}");
        let rejected = if algo == Algo::Ddqn { 3 } else { 0 };
        assert_eq!(counters.get(RejectReason::OffGrid), rejected);
        assert_eq!(counters.total(), rejected);
        assert_eq!(lm.rejected.get("off_grid"), rejected);
        if algo == Algo::Ddqn {
            let text = roam_telemetry::metrics::encode_registry(&reg);
            assert!(text.contains("roam_rejected_messages_total{reason=\"off_grid\"} 3"), "{text}");
        }
    }
}

/// A learner fed by hand from the test thread, running on its own thread.
struct FedRun {
    sink: roam_proto::transport::inproc::InprocTransitionSink,
    learner: std::thread::JoinHandle<Result<LearnerReport, roam_learner::LearnerError>>,
    seq: u64,
}

impl FedRun {
    fn start(p: LearnerParams, od: usize, ad: usize) -> Self {
        let (fed, lt) = common::hand_fed(od, ad);
        let (sink, metrics, hub) = (fed.sink, fed.metrics, fed.hub);
        let learner = std::thread::spawn(move || {
            let _hub = hub; // the other ends stay open while the learner runs
            roam_learner::run(&p, Algo::Td3.agent(od, ad), lt, metrics, CancellationToken::new())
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
fn a_learner_resumed_from_an_earlier_checkpoint_gets_exactly_its_replay_and_csv_rows() {
    let dir = scratch("learner-incremental");
    let (od, ad) = (4, 2);
    let mut p = params(&dir, 3000, None);
    p.learner.checkpoint_every = 20;
    p.learner.log_every = 5;
    p.rate.min_size = 100;

    // Run 1 to its end: a replay save with every checkpoint, each only the new rows.
    let mut run = FedRun::start(p.clone(), od, ad);
    run.feed(od, ad, 3000);
    let r1 = run.learner.join().unwrap().unwrap();
    assert!(r1.finished && r1.env_steps == 3000, "{r1:?}");
    assert!(r1.replay_saves as u64 >= r1.updates / 20, "one save per checkpoint: {r1:?}");

    // As after kill -9 right after an earlier checkpoint: resume the oldest one kept.
    let run_dir = RunDir::open(&dir).unwrap();
    let mut kept: Vec<u64> = std::fs::read_dir(dir.join("checkpoints"))
        .unwrap()
        .filter_map(|e| e.unwrap().file_name().to_str()?.strip_suffix(".safetensors")?.parse().ok())
        .collect();
    kept.sort_unstable();
    let v = kept[0];
    assert!(v < r1.version, "{kept:?}");
    let m = run_dir.replay_manifest(v).unwrap().expect("every kept checkpoint has its manifest");
    let ck = Checkpoint::load(&run_dir.checkpoint_path(v)).unwrap();
    let meta: CheckpointMeta = serde_json::from_str(ck.meta_str(CheckpointMeta::KEY).unwrap()).unwrap();
    let c = meta.learner.unwrap();
    assert_eq!(m.len(), c.env_steps, "the manifest holds the checkpoint's transitions");
    let updates_at_v = ck.meta_u64("updates").unwrap();

    let mut p2 = params(&dir, c.env_steps + 500, Some(run_dir.checkpoint_path(v)));
    p2.learner.checkpoint_every = 20;
    p2.learner.log_every = 5;
    p2.rate.min_size = 100;
    let mut run = FedRun::start(p2, od, ad);
    run.feed(od, ad, 500);
    let r2 = run.learner.join().unwrap().unwrap();
    assert!(r2.finished && r2.env_steps == c.env_steps + 500, "{r2:?}");
    assert_eq!(r2.replay_size as u64, m.len() + 500, "exactly the checkpoint's replay, then the new rows");
    // The rows run 1 wrote after checkpoint v are gone: no duplicates, monotonic.
    let rows: Vec<roam_run::LearnerRow> = roam_run::read_rows(&dir.join("learner.csv")).unwrap();
    assert!(rows.windows(2).all(|w| w[0].updates < w[1].updates && w[0].env_step <= w[1].env_step));
    assert!(rows.iter().any(|r| r.updates > updates_at_v), "the resumed run logged");
    let episodes: Vec<roam_run::EpisodeRow> = roam_run::read_rows(&dir.join("episodes.csv")).unwrap();
    assert!(episodes.windows(2).all(|w| w[0].episode < w[1].episode && w[0].env_step <= w[1].env_step));
}
