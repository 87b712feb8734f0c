//! The actor role (the paper's executor, DESIGN.md "actor"): steps a `VecEnv` of K
//! simulators, sends the batched observations to the inference server through an
//! [`ActionClient`], adds its own exploration — Gaussian noise σ_i for TD3/DDPG
//! (Ape-X: each actor explores at its own scale, [`ActorConfig::sigma_for`]), ε-greedy
//! over the discrete action grid for Double DQN ([`exploration`]) — ships transitions to the
//! learner in batches of `push_batch` through a [`TransitionSink`] (whose `push`
//! blocks while the learner is behind: back-pressure) and reports finished episodes
//! (return, length, outcome, policy version) inside those batches. It holds no network.
//!
//! State reduction happens HERE, once: the laser part of every observation is
//! min-pooled (`roam_rl::reduction::MinPool`, the paper's 20 bins) before it leaves
//! the actor, so the inference server, the learner and the replay all see the
//! reduced state and nobody else reduces.
//!
//! One thread: the loop is act → explore → step → collect → push. Actions cross the
//! wire normalised to `[-1, 1]` (the actor network's tanh range) and are scaled to
//! the robot's limits only for `Env::step`; the replay stores normalised actions.

pub mod config;
pub mod exploration;
pub use config::ActorConfig;
pub use exploration::{EpsilonGreedy, Exploration};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use roam_proto::pb;
use roam_proto::transport::{ActionClient, CancellationToken, TransitionSink, TransportError};
use roam_rl::agent::scale_action;
use roam_rl::reduction::{MinPool, StateReducer};
use roam_sim::{Env, Outcome, VecEnv};
use roam_telemetry::ActorMetrics;

#[derive(Debug, thiserror::Error)]
pub enum ActorError {
    #[error("actor configuration: {0}")]
    Config(String),
    #[error("simulator: {0}")]
    Sim(#[from] roam_sim::SimError),
    #[error("transport: {0}")]
    Transport(#[from] TransportError),
    /// The learner vanished without ending the run (`ActorParams::learner_may_restart`).
    #[error(
        "the learner went away without ending the run ({0}); exiting so that the supervisor restarts this actor once it is back"
    )]
    LearnerLost(TransportError),
}

/// Everything the actor needs besides its envs and transport.
#[derive(Debug, Clone)]
pub struct ActorParams {
    pub actor: ActorConfig,
    /// This actor's id (0..actors).
    pub id: u32,
    /// Actors in the run (for σ_i and for splitting `random_steps`).
    pub actors: usize,
    /// `run.random_steps`: uniformly random actions for this many first env steps
    /// over all actors, so each actor takes `random_steps / actors` of them.
    pub random_steps: u64,
    pub seed: u64,
    /// Stop after this many env steps of this actor (0 = until shutdown / learner gone).
    pub max_steps: u64,
    /// Gaussian noise (TD3/DDPG) or ε-greedy (Double DQN), from `algo.kind`.
    pub exploration: Exploration,
    /// Episodes this actor id already finished in the run (a restarted actor, a
    /// resumed run): its ε continues from there instead of `epsilon_start`, and it
    /// skips the warm-up of random actions, which the run is past.
    pub start_episodes: u64,
    /// A supervisor restarts a learner that crashed (`up` over gRPC): when the learner
    /// vanishes without ending the run, fail (so the actor is restarted too, and
    /// reconnects to the new learner) instead of stopping as if the run were over.
    pub learner_may_restart: bool,
}

/// What the actor did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActorReport {
    pub env_steps: u64,
    pub episodes: u64,
    pub batches: u64,
    pub last_policy_version: u64,
    /// ε at the end (Double DQN), `None` with Gaussian noise.
    pub epsilon: Option<f32>,
}

fn outcome_pb(o: Outcome) -> (pb::EpisodeOutcome, &'static str) {
    match o {
        Outcome::Success => (pb::EpisodeOutcome::Success, "success"),
        Outcome::Collision => (pb::EpisodeOutcome::Collision, "collision"),
        Outcome::Timeout => (pb::EpisodeOutcome::Timeout, "timeout"),
        Outcome::Running => (pb::EpisodeOutcome::Unspecified, "none"),
    }
}

/// The peer went away (the learner finished the run, or the inference server
/// stopped): a stream closed, or gRPC reporting the connection lost.
fn peer_gone(e: &TransportError) -> bool {
    use roam_proto::tonic::Code;
    match e {
        TransportError::Disconnected(_) | TransportError::Finished(_) => true,
        TransportError::Status(s) => {
            matches!(s.code(), Code::Unavailable | Code::Cancelled | Code::Aborted)
                || (s.code() == Code::Unknown && s.message().contains("transport error"))
        }
        _ => false,
    }
}

/// The observation as it leaves the actor: reduced when a reducer is given.
fn reduce_rows(reducer: Option<&MinPool>, raw: &[f32], raw_dim: usize, out: &mut [f32]) {
    match reducer {
        None => out.copy_from_slice(raw),
        Some(r) => {
            let od = r.out_dim();
            for (i, row) in raw.chunks_exact(raw_dim).enumerate() {
                r.reduce(row, &mut out[i * od..(i + 1) * od]);
            }
        }
    }
}

/// Runs the actor until `shutdown`, `max_steps`, or its peers going away
/// (`Disconnected`: the learner ended the run), all of which return `Ok`.
/// `envs` are K environments of one kind; `reducer` pools their laser.
pub fn run<E: Env>(
    params: &ActorParams,
    envs: Vec<E>,
    reducer: Option<MinPool>,
    mut client: Box<dyn ActionClient>,
    mut sink: Box<dyn TransitionSink>,
    metrics: ActorMetrics,
    shutdown: CancellationToken,
) -> Result<ActorReport, ActorError> {
    roam_config_core::Validate::validate(&params.actor, &"actor".into())
        .map_err(|e| ActorError::Config(e.to_string()))?;
    if envs.is_empty() {
        return Err(ActorError::Config("an actor needs at least one env (actor.envs >= 1)".into()));
    }
    let (low, high) = {
        let s = envs[0].action_space();
        (s.low.clone(), s.high.clone())
    };
    let mut vec = VecEnv::new(envs)?;
    let (k, raw_dim, ad) = (vec.num_envs(), vec.obs_dim(), vec.act_dim());
    if let Some(r) = &reducer
        && r.in_dim() != raw_dim
    {
        return Err(ActorError::Config(format!(
            "the laser reduction expects {}-dim observations, the env gives {raw_dim}",
            r.in_dim()
        )));
    }
    let od = reducer.as_ref().map_or(raw_dim, |r| r.out_dim());
    let sigma = params.actor.sigma_for(params.id as usize, params.actors);
    let noise = Normal::new(0.0f32, sigma.max(f32::MIN_POSITIVE)).expect("finite sigma");
    let mut eps_greedy = match params.exploration {
        Exploration::Gaussian => None,
        Exploration::EpsilonGreedy { grid, schedule } => {
            if grid.act_dim() != ad {
                return Err(ActorError::Config(format!(
                    "the Double DQN action grid has {} dimensions, the env's actions {ad}",
                    grid.act_dim()
                )));
            }
            Some(EpsilonGreedy::continuing(grid, schedule, params.start_episodes))
        }
    };
    let mut rng = ChaCha8Rng::seed_from_u64(
        params.seed ^ (0x9E37_79B9_7F4A_7C15u64.wrapping_mul(params.id as u64 + 1)),
    );
    let random_steps =
        if params.start_episodes > 0 { 0 } else { params.random_steps / params.actors.max(1) as u64 };
    match &eps_greedy {
        None => tracing::info!(id = params.id, envs = k, obs_dim = od, sigma, random_steps, "actor starts"),
        Some(e) => tracing::info!(
            id = params.id,
            envs = k,
            obs_dim = od,
            epsilon = e.epsilon(),
            random_steps,
            "actor starts (ε-greedy)"
        ),
    }

    vec.reset(Some(params.seed.wrapping_add(1000 * params.id as u64)));
    let (mut obs, mut next) = (vec![0.0f32; k * od], vec![0.0f32; k * od]);
    let (mut act, mut scaled) = (vec![0.0f32; k * ad], vec![0.0f32; k * ad]);
    reduce_rows(reducer.as_ref(), vec.obs(), raw_dim, &mut obs);
    let cap = params.actor.push_batch;
    let new_batch = |seq: u64| pb::TransitionBatch {
        actor_id: params.id,
        seq,
        obs_dim: od as u32,
        act_dim: ad as u32,
        count: 0,
        policy_version: 0,
        obs: Vec::with_capacity(cap * od),
        actions: Vec::with_capacity(cap * ad),
        rewards: Vec::with_capacity(cap),
        next_obs: Vec::with_capacity(cap * od),
        terminated: Vec::with_capacity(cap),
        truncated: Vec::with_capacity(cap),
        episodes: Vec::new(),
    };
    let mut seq = 0u64;
    let mut out = new_batch(seq);
    let mut rep =
        ActorReport { env_steps: 0, episodes: 0, batches: 0, last_policy_version: 0, epsilon: None };
    let max_episodes = roam_proto::shm::MAX_EPISODES_PER_BATCH;
    while !shutdown.is_cancelled() && (params.max_steps == 0 || rep.env_steps < params.max_steps) {
        // 1. Actions: random warm-up, then the served policy plus this actor's exploration.
        if rep.env_steps < random_steps {
            match &eps_greedy {
                None => act.iter_mut().for_each(|a| *a = rng.random_range(-1.0..=1.0)),
                Some(e) => e.random(&mut rng, &mut act),
            }
        } else {
            let reply = match client.act(&obs, k, &mut act) {
                Ok(r) => r,
                Err(e) if shutdown.is_cancelled() || peer_gone(&e) => {
                    // Shutdown, or the inference server went away (the run ended).
                    tracing::info!("actor {} stops: {e}", params.id);
                    break;
                }
                Err(e) => return Err(e.into()),
            };
            rep.last_policy_version = reply.policy_version;
            metrics.policy_version.set(reply.policy_version as i64);
            match &eps_greedy {
                None => {
                    for a in act.iter_mut() {
                        *a = (*a + noise.sample(&mut rng)).clamp(-1.0, 1.0);
                    }
                }
                Some(e) => e.explore(&mut rng, &mut act).map_err(ActorError::Config)?,
            }
        }
        for i in 0..k {
            scale_action(&act[i * ad..(i + 1) * ad], &low, &high, &mut scaled[i * ad..(i + 1) * ad]);
        }
        // 2. Step; `next_obs` holds s' (the final observation where an episode ended).
        vec.step(&scaled)?;
        reduce_rows(reducer.as_ref(), vec.next_obs(), raw_dim, &mut next);
        rep.env_steps += k as u64;
        metrics.env_steps.inc_by(k as u64);
        // 3. Collect (s, a, r, s', terminated); truncated steps bootstrap at the learner.
        out.obs.extend_from_slice(&obs);
        out.actions.extend_from_slice(&act);
        out.rewards.extend_from_slice(vec.rewards());
        out.next_obs.extend_from_slice(&next);
        out.terminated.extend_from_slice(vec.terminated());
        out.truncated.extend_from_slice(vec.truncated());
        out.count += k as u32;
        out.policy_version = rep.last_policy_version;
        for i in 0..k {
            if let Some((ret, len)) = vec.finished_episode(i) {
                let (o, label) = outcome_pb(vec.outcomes()[i]);
                metrics.record_episode(label, ret);
                rep.episodes += 1;
                if let Some(e) = &mut eps_greedy {
                    e.end_episode();
                }
                out.episodes.push(pb::EpisodeReport {
                    actor_id: params.id,
                    env_index: i as u32,
                    episode_return: ret,
                    length: len,
                    outcome: o as i32,
                    policy_version: rep.last_policy_version,
                });
            }
        }
        // 4. Ship a full batch (blocks while the learner is behind).
        if out.count as usize + k > cap || out.episodes.len() + k > max_episodes {
            let mut pushed = sink.push(&out);
            // A timeout is back-pressure from a busy learner, not a failure: retry.
            while let Err(TransportError::Timeout(t)) = &pushed
                && !shutdown.is_cancelled()
            {
                tracing::warn!(
                    "actor {}: the learner took over {t:?} to accept a batch; retrying",
                    params.id
                );
                pushed = sink.push(&out);
            }
            match pushed {
                Ok(()) => {}
                Err(e @ TransportError::Finished(_)) => {
                    tracing::info!("actor {} stops: {e}", params.id);
                    break;
                }
                Err(e) if peer_gone(&e) && params.learner_may_restart && !shutdown.is_cancelled() => {
                    return Err(ActorError::LearnerLost(e));
                }
                Err(e) if shutdown.is_cancelled() || peer_gone(&e) => {
                    // Shutdown, or the learner went away and takes the run with it.
                    tracing::info!("actor {} stops: {e}", params.id);
                    break;
                }
                Err(e) => return Err(e.into()),
            }
            rep.batches += 1;
            seq += 1;
            out = new_batch(seq);
        }
        // The next step starts from the current observation (already the reset one
        // for envs whose episode ended).
        reduce_rows(reducer.as_ref(), vec.obs(), raw_dim, &mut obs);
    }
    // Ending the stream waits for the learner's summary: only worth it when the
    // actor stopped by itself. On shutdown or a lost peer the sink is dropped instead
    // (which aborts the stream), so SIGTERM never waits on a busy learner.
    if !shutdown.is_cancelled() && params.max_steps > 0 && rep.env_steps >= params.max_steps {
        let s = sink.finish()?;
        tracing::info!(batches = s.batches, transitions = s.transitions, "actor {} finished", params.id);
    }
    rep.epsilon = eps_greedy.as_ref().map(EpsilonGreedy::epsilon);
    Ok(rep)
}
