//! Double DQN in the service: the three roles in one test process over the
//! in-process transport, as `service.rs` does for TD3. Actors step NavEnv (Scene 1,
//! laser pooled to 20 bins) with ε-greedy over the 3 × 3 action grid, the inference
//! server answers the greedy action of the learner's Q-network
//! (`GreedyQPolicy`), the learner ingests, updates, publishes the Q-network and
//! checkpoints; a batch with an off-grid action is rejected and counted; then a
//! second learner resumes from the checkpoint. A second test checks that an off-grid
//! batch never reaches the replay while an on-grid one does.

mod common;

use std::sync::Arc;

use roam_actor::{ActorConfig, ActorParams, Exploration};
use roam_inference::{GreedyQPolicy, InferenceConfig, InferenceStats, InferenceTransport, Policies};
use roam_learner::{LearnerConfig, LearnerParams, LearnerTransport};
use roam_proto::pb;
use roam_proto::transport::{CancellationToken, InprocHub, TransitionSink};
use roam_proto::validate::{Limits, RejectCounters, RejectReason};
use roam_rl::agent::Agent;
use roam_rl::checkpoint::Checkpoint;
use roam_rl::ddqn::{ActionGrid, Ddqn, DdqnConfig, EpsilonSchedule};
use roam_rl::rate_limiter::RateLimiterConfig;
use roam_rl::reduction::{MinPool, StateReducer};
use roam_sim::{Env, NavConfig, NavEnv};
use roam_telemetry::{ActorMetrics, InferenceMetrics, LearnerMetrics, Registry};

fn ddqn_cfg() -> DdqnConfig {
    DdqnConfig {
        batch_size: 32,
        hidden: vec![32, 32],
        bins: 3,
        target_update_every: 50,
        ..Default::default()
    }
}

fn ddqn(od: usize, ad: usize) -> Ddqn {
    Ddqn::new(od, ad, ddqn_cfg(), 5)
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

/// A transport-valid batch of `n` transitions whose every action is `action`.
fn batch(n: usize, od: usize, action: &[f32], seq: u64) -> pb::TransitionBatch {
    pb::TransitionBatch {
        actor_id: 0,
        seq,
        obs_dim: od as u32,
        act_dim: action.len() as u32,
        count: n as u32,
        policy_version: 1,
        obs: vec![0.5; n * od],
        actions: action.iter().copied().cycle().take(n * action.len()).collect(),
        rewards: vec![1.0; n],
        next_obs: vec![0.5; n * od],
        terminated: vec![false; n],
        truncated: vec![false; n],
        episodes: vec![],
    }
}

struct Run {
    report: roam_learner::LearnerReport,
    actors: Vec<roam_actor::ActorReport>,
    counters: Arc<RejectCounters>,
    metrics_text: String,
    lm: LearnerMetrics,
}

/// One short service run; a rogue sink first queues one off-grid batch.
fn service_run(dir: &std::path::Path, steps: u64, resume: Option<std::path::PathBuf>) -> Run {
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
    let agent = ddqn(od, ad);
    let grid = agent.action_grid().expect("ddqn has an action grid");
    assert_eq!(grid, ActionGrid::new(3, ad));
    let net = agent.policy().clone();
    assert_eq!(net.out_dim(), grid.n_actions(), "the published network is the Q-network");

    // Off the grid in dimension 1 (3 bins: -1, 0, 1); transport-valid otherwise.
    let mut rogue = hub.transitions.sink();
    rogue.push(&batch(8, od, &[0.0, 0.3], 0)).unwrap();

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
        let serve = |mut q: roam_rl::nn::Mlp| {
            q.reserve(64);
            Box::new(GreedyQPolicy::new(q, grid).unwrap())
        };
        let pol = Policies { active: serve(net.clone()), spare: serve(net), version: 0 };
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
                exploration: Exploration::EpsilonGreedy { grid, schedule: EpsilonSchedule::new(&ddqn_cfg()) },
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
    let actors = actors.into_iter().map(|a| a.join().unwrap().unwrap()).collect();
    inf.join().unwrap().unwrap();
    drop(rogue);
    assert_eq!(lm.replay_size.get() as usize, report.replay_size);
    let metrics_text = roam_telemetry::metrics::encode_registry(&reg);
    Run { report, actors, counters, metrics_text, lm }
}

/// ε after `episodes` episodes by the paper's rule, computed as the actor does.
fn epsilon_after(episodes: u64) -> f32 {
    let mut s = EpsilonSchedule::new(&ddqn_cfg());
    (0..episodes).for_each(|_| s.end_episode());
    s.epsilon()
}

#[test]
fn ddqn_roles_train_reject_off_grid_and_resume() {
    let dir = std::env::temp_dir().join(format!("roam-learner-ddqn-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let run = service_run(&dir, 1500, None);
    let r = &run.report;
    assert!(r.finished, "{r:?}");
    // The rogue batch (8 transitions) never counted; everything else came from actors.
    let actor_steps: u64 = run.actors.iter().map(|a| a.env_steps).sum();
    assert!(r.env_steps >= 1500 && actor_steps >= r.env_steps, "{r:?} actors {actor_steps}");
    assert_eq!(r.replay_size as u64, r.env_steps);
    // samples_per_insert 0.25 after min_size 200: about (1500 - 200) / 4 updates.
    assert!(r.updates >= 250, "{r:?}");
    assert!(r.version > r.updates / 20, "{r:?}");
    assert!(r.episodes > 0, "{r:?}");
    // Exactly the rogue batch was off the grid: every actor batch (warm-up, ε-random
    // and the server's greedy actions) was on it.
    assert_eq!(run.counters.get(RejectReason::OffGrid), 1);
    assert_eq!(run.counters.total(), 1);
    assert_eq!(run.lm.rejected.get("off_grid"), 1);
    assert!(
        run.metrics_text.contains("roam_rejected_messages_total{reason=\"off_grid\"} 1"),
        "{}",
        run.metrics_text
    );
    // Each actor's ε followed the schedule over its own episodes.
    for a in &run.actors {
        assert!(a.episodes > 0, "{a:?}");
        assert_eq!(a.epsilon, Some(epsilon_after(a.episodes)), "{a:?}");
        assert!(a.epsilon.unwrap() < 1.0);
        assert!(a.last_policy_version > 1, "the actors were served published weights: {a:?}");
    }
    let latest = std::fs::read_to_string(dir.join("checkpoints/latest")).unwrap();
    assert_eq!(latest.trim(), format!("{}.safetensors", r.version));
    let ck_path = dir.join("checkpoints").join(latest.trim());
    let ck = Checkpoint::load(&ck_path).unwrap();
    assert_eq!(ck.meta_str("algo").unwrap(), "ddqn");
    assert_eq!(ck.meta_u64("updates").unwrap(), r.updates);
    let episodes = std::fs::read_to_string(dir.join("episodes.csv")).unwrap();
    assert_eq!(episodes.lines().count() as u64, r.episodes + 1);

    // Resume: counters and version continue from the checkpoint.
    let run2 = service_run(&dir, 2500, Some(ck_path));
    let r2 = &run2.report;
    assert!(r2.finished && r2.env_steps >= 2500, "{r2:?}");
    assert!(r2.updates > r.updates && r2.version > r.version, "{r:?} then {r2:?}");
    assert!(r2.episodes > r.episodes);
    assert_eq!(run2.counters.get(RejectReason::OffGrid), 1);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn off_grid_batches_never_reach_the_replay() {
    let dir = std::env::temp_dir().join(format!("roam-learner-ddqn-bad-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (od, ad) = (4, 2);
    let (fed, lt) = common::hand_fed(od, ad);
    let (mut sink, counters, lm, reg) = (fed.sink, fed.counters, fed.metrics, fed.registry);
    // bins = 3: values -1, 0, 1. Between two bins, just past the tolerance, and on
    // the grid except for one row.
    let mut one_bad_row = batch(4, od, &[1.0, -1.0], 2);
    one_bad_row.actions[5] = 0.5;
    for b in [batch(3, od, &[0.5, 0.0], 0), batch(3, od, &[1.0, 1e-3], 1), one_bad_row] {
        sink.push(&b).unwrap();
    }
    sink.push(&batch(5, od, &[0.0, -1.0], 3)).unwrap();
    let mut p = params(&dir, 5, None);
    p.rate.min_size = 1000;
    let r = roam_learner::run(&p, Box::new(ddqn(od, ad)), lt, lm.clone(), CancellationToken::new()).unwrap();
    assert!(r.finished);
    assert_eq!((r.env_steps, r.replay_size, r.updates), (5, 5, 0), "{r:?}");
    assert_eq!(counters.get(RejectReason::OffGrid), 3);
    assert_eq!(counters.total(), 3);
    assert_eq!(lm.rejected.get("off_grid"), 3);
    let text = roam_telemetry::metrics::encode_registry(&reg);
    assert!(text.contains("roam_rejected_messages_total{reason=\"off_grid\"} 3"), "{text}");
    std::fs::remove_dir_all(&dir).unwrap();
}
