//! `orchestrator learner | inference | actor`: each service role as its own process
//! (what `up` spawns, and what an operator runs by hand against remote addresses).
//! Thin: load the config, build the transport from `[transport]`, serve `/metrics`,
//! `/healthz` (200 once the transport is bound / connected) and `/status`, turn
//! SIGTERM/SIGINT into a cancellation, call the role's `run`.
//!
//! The transports own their tokio runtimes and block on them, so the role itself runs
//! on the main thread outside any runtime; the metrics server and the signal handler
//! run on a small runtime of their own.

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result, bail};
use roam_proto::transport::{self, CancellationToken};
use roam_proto::validate::{Limits, RejectCounters, ValueBounds};
use roam_rl::build::action_grid;
use roam_rl::ddqn::EpsilonSchedule;
use roam_rl::epsilon::ExplorationKind;
use roam_rl::reducer::Reducer;
use roam_rl::reduction::StateReducer;
use roam_sim::Env;
use roam_telemetry::{Endpoints, MetricsServer, Registry, ServerConfig};

use crate::cli::{RoleActorArgs, RoleArgs, RoleLearnerArgs};
use roam_config::{AlgoKind, Config, EnvKind};

/// Observation/action dims as they travel (after the actor's laser reduction).
pub struct Dims {
    pub raw_obs: usize,
    pub obs: usize,
    pub act: usize,
    pub pool: Option<Reducer>,
}

/// [`dims`] without the reducer (NMF's basis is not fitted): the sizes alone, for
/// the resource checks of `up` and `train`.
pub fn sizes(cfg: &Config) -> Result<Dims> {
    let mut no_reduction = cfg.clone();
    no_reduction.env.laser_bins = 0;
    let d = dims(&no_reduction)?;
    let obs = match cfg.env.reduction_spec() {
        Some(spec) if spec.beams <= d.raw_obs => d.raw_obs - spec.beams + spec.bins,
        // Too many beams: the reducer's own error.
        Some(_) => return dims(cfg),
        None => d.raw_obs,
    };
    Ok(Dims { obs, ..d })
}

pub fn dims(cfg: &Config) -> Result<Dims> {
    let (raw, act) = match cfg.env.kind {
        EnvKind::Nav => {
            let e =
                roam_sim::NavEnv::new(cfg.env.nav.clone()).map_err(|e| anyhow::anyhow!("[env.nav] {e}"))?;
            (e.observation_space().dim(), e.action_space().dim())
        }
        EnvKind::Pendulum => {
            let e = roam_sim::Pendulum::new(Default::default());
            (e.observation_space().dim(), e.action_space().dim())
        }
        EnvKind::Tracking => bail!("env.kind = tracking: the service roles run nav | pendulum"),
    };
    // NMF: every role fits the same basis from the configuration (`roam_rl::nmf::fit`).
    let pool = cfg.env.reducer(raw).map_err(anyhow::Error::msg)?;
    let obs = pool.as_ref().map_or(raw, |p| p.out_dim());
    Ok(Dims { raw_obs: raw, obs, act, pool })
}

/// The message limits every role checks against (actor ids < `up.actors`, values
/// within [`value_bounds`]).
pub fn limits(cfg: &Config, d: &Dims) -> Limits {
    let mut l = Limits::new(d.obs, d.act);
    l.max_actors = cfg.up.actors as u32;
    l.max_obs_rows = l.max_obs_rows.max(cfg.actor.envs);
    // A step of K envs adds up to K·n transitions with n-step returns (every window
    // of an ended episode at once); the actor ships once a step could pass push_batch.
    l.max_transitions = l.max_transitions.max(cfg.actor.push_batch + cfg.actor.envs * cfg.replay.n_step);
    l.max_steps = cfg.replay.n_step as u32;
    // An actor ships its batch once one more step could overflow the 16 episode
    // slots, so a batch holds at most max(16, K) reports (a step of K envs can end
    // K episodes). Over shm the frame has 16 slots: the config refuses more envs there.
    l.max_episodes = l.max_episodes.max(cfg.actor.envs);
    l.bounds = Some(value_bounds(cfg, d));
    l
}

/// What a legitimate message carries, as it travels: observations in the env's
/// range after the actor's laser reduction, actions normalised to `[-1, 1]` (the
/// actor clamps them there), rewards in the env's range — or, with n-step returns,
/// the range of a discounted sum of up to `replay.n_step` of them.
pub fn value_bounds(cfg: &Config, d: &Dims) -> ValueBounds {
    let env = cfg.env_bounds();
    let obs = match &d.pool {
        Some(p) => p.reduce_space(&env.obs),
        None => env.obs,
    };
    let (reward_low, reward_high) =
        roam_rl::nstep::return_range(env.reward.low, env.reward.high, cfg.replay.n_step, cfg.algo.gamma());
    ValueBounds {
        obs_low: obs.low,
        obs_high: obs.high,
        act_low: vec![-1.0; d.act],
        act_high: vec![1.0; d.act],
        reward_low,
        reward_high,
    }
}

/// The served policy, chosen by `algo.kind`: the actor network itself (TD3/DDPG: its
/// output is the action) or the Q-network answered greedily over its grid (Double DQN).
fn serving_policy(cfg: &Config, d: &Dims, net: roam_rl::nn::Mlp) -> Result<Box<dyn roam_inference::Policy>> {
    let net = reserved(net, cfg.inference.max_batch_rows);
    Ok(match cfg.algo.kind {
        AlgoKind::Td3 | AlgoKind::Ddpg => Box::new(net),
        AlgoKind::Ddqn => Box::new(roam_inference::GreedyQPolicy::new(net, action_grid(&cfg.algo, d.act))?),
    })
}

/// The actors' exploration, chosen by `algo.kind`.
fn exploration(cfg: &Config, d: &Dims) -> roam_actor::Exploration {
    match cfg.algo.kind {
        AlgoKind::Td3 | AlgoKind::Ddpg => match cfg.algo.exploration {
            ExplorationKind::Noise => roam_actor::Exploration::Gaussian { anneal: cfg.algo.noise_anneal },
            ExplorationKind::Epsilon => roam_actor::Exploration::GaussianEpsilon {
                schedule: cfg.algo.epsilon,
                anneal: cfg.algo.noise_anneal,
            },
        },
        AlgoKind::Ddqn => roam_actor::Exploration::EpsilonGreedy {
            grid: action_grid(&cfg.algo, d.act),
            schedule: EpsilonSchedule::new(&cfg.algo.ddqn),
        },
    }
}

/// What `--insecure` sets.
pub const INSECURE_SET: &str = "tls.allow_insecure_remote=true";

/// The role's config with the run's token (`[auth]`) and TLS context (`[tls]`, its
/// files read once) in `transport`, where the gRPC links and the metrics side take them.
fn load(args: &RoleArgs) -> Result<Config> {
    let mut sets = args.set.clone();
    if args.insecure {
        sets.push(INSECURE_SET.into());
    }
    let mut cfg = Config::load(args.config.as_deref(), &sets)?;
    cfg.transport.token = cfg.auth.token()?;
    let failures = roam_telemetry::TlsFailures::default();
    cfg.transport.tls = cfg.tls.context(failures)?.map(|c| transport::tls::TlsHandle(Arc::new(c)));
    cfg.transport.allow_insecure_remote = cfg.tls.allow_insecure_remote;
    Ok(cfg)
}

/// The metrics server's TLS (`tls.metrics_tls`), with the role's handshake counter
/// registered whenever TLS is on.
fn metrics_tls(cfg: &Config, registry: &mut Registry) -> Option<roam_telemetry::TlsContext> {
    let ctx = cfg.transport.tls.as_ref()?;
    ctx.0.failures().register(registry);
    cfg.tls.metrics_tls.then(|| (*ctx.0).clone())
}

/// The role's metrics side: a runtime with the server and the signal handler.
struct Side {
    rt: tokio::runtime::Runtime,
    stop: CancellationToken,
    server: Option<tokio::task::JoinHandle<Result<(), roam_telemetry::ServerError>>>,
    pub ready: Arc<AtomicBool>,
}

/// `heartbeat`: the role's main loop's, failing `/healthz` once older than
/// `metrics.heartbeat_timeout_ms`.
fn side(
    cfg: &Config,
    addr: &str,
    mut registry: Registry,
    heartbeat: roam_telemetry::Heartbeat,
    shutdown: &CancellationToken,
) -> Result<Side> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name("metrics")
        .enable_all()
        .build()?;
    let addr: SocketAddr =
        addr.parse().with_context(|| format!("metrics address {addr:?}: expected IP:port"))?;
    let token = cfg.transport.token.clone();
    let ready = Arc::new(AtomicBool::new(false));
    let mut sc = ServerConfig::new(addr);
    sc.token = token;
    sc.tls = metrics_tls(cfg, &mut registry);
    let scheme = if sc.tls.is_some() { "https" } else { "http" };
    let limit = std::time::Duration::from_millis(cfg.metrics.heartbeat_timeout_ms);
    let endpoints =
        Endpoints::registry(Arc::new(registry)).with_ready(ready.clone()).with_heartbeat(heartbeat, limit);
    let server = rt
        .block_on(MetricsServer::bind(&sc, endpoints))
        .with_context(|| format!("metrics server on {addr}"))?;
    let addr = server.local_addr();
    let stop = CancellationToken::new();
    let handle = {
        let _g = rt.enter();
        roam_supervise::signals::cancel_on_signals(shutdown.clone()).context("installing signal handlers")?;
        server.spawn(stop.clone())
    };
    tracing::info!("metrics on {scheme}://{addr}/metrics");
    Ok(Side { rt, stop, server: Some(handle), ready })
}

impl Side {
    fn close(mut self) {
        self.stop.cancel();
        if let Some(h) = self.server.take() {
            let _ = self.rt.block_on(h);
        }
        self.rt.shutdown_timeout(std::time::Duration::from_millis(500));
    }
}

/// The checkpoint `--resume` / `--auto-resume` continue from, if any.
fn resume_from(
    args: &RoleLearnerArgs,
    run_dir: &roam_run::RunDir,
    cfg: &Config,
) -> Result<Option<std::path::PathBuf>> {
    if !(args.resume || args.auto_resume) {
        return Ok(None);
    }
    // The newest checkpoint whose replay was saved (`latest`, unless a crash cut its save short).
    Ok(match run_dir.resume_point(cfg.learner.save_replay)? {
        Some((v, p)) => {
            tracing::info!("resuming from checkpoint version {v}: {}", p.display());
            Some(p)
        }
        None if args.auto_resume => {
            tracing::info!(
                "--auto-resume: {} has no checkpoint yet, starting the run",
                args.run_dir.display()
            );
            None
        }
        None => bail!("--resume: {} has no finite checkpoint (checkpoints/latest)", args.run_dir.display()),
    })
}

/// Whether the checkpoint to resume already holds the whole budget (`run.steps`
/// transitions ingested): the run is over, and a learner started again on its run
/// directory (a Kubernetes Job's pod rerun on the same volume) exits 0 at once,
/// writing nothing, instead of publishing and checkpointing another version.
fn run_finished(
    run_dir: &roam_run::RunDir,
    path: &std::path::Path,
    agent: &mut dyn roam_rl::agent::Agent,
    steps: u64,
) -> Result<bool> {
    let meta =
        run_dir.load_checkpoint(path, agent).with_context(|| format!("checkpoint {}", path.display()))?;
    let Some(c) = meta.learner else { return Ok(false) };
    if c.env_steps < steps {
        return Ok(false);
    }
    tracing::info!(
        "learner: the run already finished: checkpoint {} holds {} env steps of run.steps = {steps}; nothing to do",
        path.display(),
        c.env_steps
    );
    Ok(true)
}

/// The learner's parameters from the configuration; `ready` is the health flag a
/// learner that cannot publish finite weights clears.
fn learner_params(
    cfg: &Config,
    run_dir: roam_run::RunDir,
    resume_from: Option<std::path::PathBuf>,
    ready: Arc<AtomicBool>,
) -> Result<roam_learner::LearnerParams> {
    // What every checkpoint records of the env (`docs/checkpoints.md`).
    let (observation, env) = roam_experiments::describe::describe(&cfg.env)?;
    Ok(roam_learner::LearnerParams {
        learner: cfg.learner.clone(),
        steps: cfg.run.steps,
        replay_capacity: cfg.replay.capacity,
        replay_priority: cfg.replay.priority,
        rate: cfg.rate_limiter(),
        seed: cfg.run.seed,
        run_dir,
        resume_from,
        observation,
        env,
        q_bound: roam_rl::divergence::q_bound(cfg.env_bounds().reward.abs_max(), cfg.algo.gamma()),
        health: Some(ready),
    })
}

/// NMF: the run directory keeps the basis (saved when the run starts, carried by
/// every checkpoint). The actors and the inference server fit theirs from the
/// configuration, so a saved basis (a resumed run) must be that one, bit for bit.
fn settle_nmf_basis(run_dir: &mut roam_run::RunDir, d: &Dims) -> Result<()> {
    let Some(fitted) = d.pool.as_ref().and_then(|p| p.nmf_basis()) else { return Ok(()) };
    let saved = run_dir.settle_nmf_basis((**fitted).clone())?;
    if saved != *fitted {
        bail!(
            "{}: the saved NMF basis differs from the one fitted from this configuration ([env.nmf], \
             env.scene, [env.nav]); the actors fit theirs from the configuration and would encode \
             differently: resume with the configuration the run started with, or use a new run directory",
            run_dir.nmf_basis_path().display()
        );
    }
    Ok(())
}

pub fn learner(args: RoleLearnerArgs) -> Result<()> {
    let cfg = load(&args.role)?;
    let d = dims(&cfg)?;
    let mut run_dir = roam_run::RunDir::create_or_open(&args.run_dir)
        .with_context(|| format!("run directory {}", args.run_dir.display()))?;
    // Held (or, under `up`, checked) for the whole run: one run per run directory.
    let _lock = run_dir.lock_or_join()?;
    settle_nmf_basis(&mut run_dir, &d)?;
    // Before the networks and the replay are allocated.
    crate::resources::check(&cfg, d.obs, d.act, Some(run_dir.path()))?;
    let mut agent = cfg.agent_spec(d.obs, d.act).build();
    let resume_from = resume_from(&args, &run_dir, &cfg)?;
    if let Some(path) = &resume_from
        && run_finished(&run_dir, path, agent.as_mut(), cfg.run.steps)?
    {
        return Ok(());
    }
    let shutdown = CancellationToken::new();
    let mut registry = Registry::default();
    let metrics = roam_telemetry::LearnerMetrics::register(&mut registry);
    let addr = args.role.metrics_addr.clone().unwrap_or(cfg.metrics.learner_addr.clone());
    let side = side(&cfg, &addr, registry, metrics.heartbeat.clone(), &shutdown)?;
    let counters = Arc::new(RejectCounters::default());
    // The weights it publishes size the learner server's message cap.
    let lim = roam_proto::validate::Limits { weight_floats: agent.policy().params_len(), ..limits(&cfg, &d) };
    let (source, publisher, bound) =
        transport::learner_ends(&cfg.transport, lim, counters.clone(), &shutdown)
            .context("learner transport ([transport])")?;
    if let Some(a) = bound {
        tracing::info!("learner gRPC on {a}");
    }
    side.ready.store(true, Ordering::SeqCst);
    let params = learner_params(&cfg, run_dir, resume_from, side.ready.clone())?;
    let t = roam_learner::LearnerTransport { source, publisher, rejected: counters };
    let r = roam_learner::run(&params, agent, t, metrics, shutdown.clone());
    shutdown.cancel();
    side.close();
    let r = r.context("learner")?;
    tracing::info!(
        "learner done: {} env steps, {} updates, version {}, {} episodes, finished = {}",
        r.env_steps,
        r.updates,
        r.version,
        r.episodes,
        r.finished
    );
    Ok(())
}

pub fn inference(args: RoleArgs) -> Result<()> {
    let cfg = load(&args)?;
    let d = dims(&cfg)?;
    let agent = cfg.agent_spec(d.obs, d.act).build();
    let net = agent.policy().clone();
    let shutdown = CancellationToken::new();
    let mut registry = Registry::default();
    let metrics = roam_telemetry::InferenceMetrics::register(&mut registry);
    let addr = args.metrics_addr.clone().unwrap_or(cfg.metrics.inference_addr.clone());
    let side = side(&cfg, &addr, registry, metrics.heartbeat.clone(), &shutdown)?;
    let counters = Arc::new(RejectCounters::default());
    let mut lim = limits(&cfg, &d);
    lim.weight_floats = net.params_len();
    let (t, bound) =
        roam_inference::InferenceTransport::connect(&cfg.transport, lim, counters.clone(), &shutdown)
            .context("inference transport ([transport])")?;
    if let Some(a) = bound {
        tracing::info!("inference gRPC on {a}");
    }
    side.ready.store(true, Ordering::SeqCst);
    let policies = roam_inference::Policies {
        active: serving_policy(&cfg, &d, net.clone())?,
        spare: serving_policy(&cfg, &d, net)?,
        version: 0,
    };
    let stats = Arc::new(roam_inference::InferenceStats::with_metrics(counters, metrics));
    let r = roam_inference::run(&cfg.inference, policies, t, stats, shutdown.clone());
    shutdown.cancel();
    side.close();
    r.context("inference")
}

pub fn actor(args: RoleActorArgs) -> Result<()> {
    let cfg = load(&args.role)?;
    if args.id as usize >= cfg.up.actors {
        bail!("--id {}: must be < up.actors = {}", args.id, cfg.up.actors);
    }
    let d = dims(&cfg)?;
    let shutdown = CancellationToken::new();
    let mut registry = Registry::default();
    let metrics = roam_telemetry::ActorMetrics::register(&mut registry);
    let addr = match &args.role.metrics_addr {
        Some(a) => a.clone(),
        None => format!("127.0.0.1:{}", cfg.metrics.actor_base_port as u32 + args.id),
    };
    let side = side(&cfg, &addr, registry, metrics.heartbeat.clone(), &shutdown)?;
    let pipelined = cfg.actor.inflight_groups > 1;
    let (client, sink) = transport::actor_ends(&cfg.transport, args.id, limits(&cfg, &d), pipelined)
        .context("actor transport ([transport])")?;
    side.ready.store(true, Ordering::SeqCst);
    let params = roam_actor::ActorParams {
        actor: cfg.actor.clone(),
        id: args.id,
        actors: cfg.up.actors,
        random_steps: cfg.run.random_steps,
        seed: cfg.run.seed.wrapping_add(7919 * args.id as u64),
        max_steps: 0,
        exploration: exploration(&cfg, &d),
        start_episodes: args.start_episodes,
        learner_may_restart: args.learner_may_restart,
        n_step: cfg.replay.n_step,
        gamma: cfg.algo.gamma(),
    };
    let ends = ActorLinks { client, sink, metrics, shutdown: shutdown.clone() };
    let done_rx = spawn_actor(&cfg, params, d.pool.clone(), ends)?;
    let r = wait_for_actor(&done_rx, &shutdown, args.id)?;
    shutdown.cancel();
    side.close();
    if let Some(r) = r {
        let r = r.context("actor")?;
        let (steps, episodes, pushed) = (r.env_steps, r.episodes, r.transitions);
        tracing::info!(
            "actor {} done: {steps} env steps, {episodes} episodes, {pushed} transitions pushed",
            args.id
        );
    }
    let _ = d.raw_obs;
    Ok(())
}

/// What the actor thread takes besides its params and envs.
struct ActorLinks {
    client: Box<dyn roam_proto::transport::ActionClient>,
    sink: Box<dyn roam_proto::transport::TransitionSink>,
    metrics: roam_telemetry::ActorMetrics,
    shutdown: CancellationToken,
}

/// Makes the `actor.envs` envs of `env.kind` and runs the actor on a thread of its
/// own; its result arrives on the returned channel.
fn spawn_actor(
    cfg: &Config,
    params: roam_actor::ActorParams,
    pool: Option<Reducer>,
    ends: ActorLinks,
) -> Result<std::sync::mpsc::Receiver<Result<roam_actor::ActorReport>>> {
    let (k, env) = (cfg.actor.envs, cfg.env.clone());
    let (done_tx, done_rx) = std::sync::mpsc::channel();
    let work = move || {
        let ActorLinks { client, sink, metrics, shutdown } = ends;
        match env.kind {
            EnvKind::Nav => {
                let envs = (0..k)
                    .map(|_| roam_sim::NavEnv::new(env.nav.clone()))
                    .collect::<Result<Vec<_>, _>>()
                    .map_err(|e| anyhow::anyhow!("[env.nav] {e}"))?;
                Ok(roam_actor::run(&params, envs, pool, client, sink, metrics, shutdown)?)
            }
            EnvKind::Pendulum => {
                let envs = (0..k).map(|_| roam_sim::Pendulum::new(Default::default())).collect();
                Ok(roam_actor::run(&params, envs, pool, client, sink, metrics, shutdown)?)
            }
            EnvKind::Tracking => bail!("env.kind = tracking: the service roles run nav | pendulum"),
        }
    };
    std::thread::Builder::new().name("actor".into()).spawn(move || {
        let r: Result<roam_actor::ActorReport> = work();
        let _ = done_tx.send(r);
    })?;
    Ok(done_rx)
}

/// Waits for the actor thread's result. An actor holds no state worth saving: after
/// SIGTERM it gets 1.2 s to leave its loop (it may sit in a back-pressured `push`),
/// then `None` and the process exits anyway.
fn wait_for_actor(
    done_rx: &std::sync::mpsc::Receiver<Result<roam_actor::ActorReport>>,
    shutdown: &CancellationToken,
    id: u32,
) -> Result<Option<Result<roam_actor::ActorReport>>> {
    let mut cancelled_at: Option<std::time::Instant> = None;
    loop {
        match done_rx.recv_timeout(std::time::Duration::from_millis(50)) {
            Ok(r) => return Ok(Some(r)),
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => bail!("the actor thread panicked"),
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
        }
        if shutdown.is_cancelled() {
            let t = *cancelled_at.get_or_insert_with(std::time::Instant::now);
            if t.elapsed() > std::time::Duration::from_millis(1200) {
                tracing::warn!("actor {id}: still blocked in the transport 1.2 s after shutdown; exiting");
                return Ok(None);
            }
        }
    }
}

/// The actor network with its buffers sized for the largest batch (no allocation while serving).
fn reserved(mut net: roam_rl::nn::Mlp, rows: usize) -> roam_rl::nn::Mlp {
    net.reserve(rows);
    net
}
