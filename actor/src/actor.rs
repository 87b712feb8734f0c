//! The actor role as named stages: [`Actor::new`] checks the configuration and resets
//! the envs; each turn of [`Actor::run`] chooses actions ([`Actor::act`]), steps the
//! envs and collects the transitions ([`Actor::step`]), and ships a full batch
//! ([`Actor::send`]); [`Actor::finish`] ends the Push stream when the actor stopped by
//! itself. What a transport error means for the actor is decided in one place,
//! [`Actor::on_link_error`], on the error's variant.

use std::ops::Range;

use roam_proto::pb;
use roam_proto::transport::{
    ActReply, ActionClient, CancellationToken, Link, TransitionSink, TransportError,
};
use roam_rl::agent::scale_action;
use roam_rl::nstep::NStep;
use roam_rl::reducer::Reducer;
use roam_rl::reduction::StateReducer;
use roam_rl::replay::Transition;
use roam_sim::{Env, Outcome, VecEnv};
use roam_telemetry::ActorMetrics;

use crate::config::ActorConfig;
use crate::exploration::{Exploration, Explorer};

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
    /// Stop after this many env steps of this actor (0 = until shutdown / the run ends).
    pub max_steps: u64,
    /// Gaussian noise (TD3/DDPG) or ε-greedy (Double DQN), from `algo.kind`.
    pub exploration: Exploration,
    /// Episodes this actor id already finished in the run (a restarted actor, a
    /// resumed run): its ε continues from there instead of `epsilon_start`, and it
    /// skips the warm-up of random actions, which the run is past.
    pub start_episodes: u64,
    /// A supervisor restarts a learner that crashed (`up` over gRPC): when the learner
    /// vanishes without ending the run ([`TransportError::Unavailable`]), fail (so the
    /// actor is restarted too, and reconnects to the new learner) instead of stopping
    /// as if the run were over.
    pub learner_may_restart: bool,
    /// `replay.n_step`: env steps per transition (1: one-step transitions), and the
    /// discount `γ` of their returns (`roam_rl::nstep`).
    pub n_step: usize,
    pub gamma: f32,
}

/// What the actor did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActorReport {
    pub env_steps: u64,
    pub episodes: u64,
    pub batches: u64,
    /// Transitions in those batches (what the learner's link accepted).
    pub transitions: u64,
    pub last_policy_version: u64,
    /// ε at the end (Double DQN), `None` with Gaussian noise.
    pub epsilon: Option<f32>,
}

/// Whether the loop goes on after a stage.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Flow {
    Go,
    Stop,
}

/// One actor: K envs of one kind, its exploration, its two transport ends.
pub struct Actor<E: Env> {
    params: ActorParams,
    envs: VecEnv<E>,
    reducer: Option<Reducer>,
    client: Box<dyn ActionClient>,
    sink: Box<dyn TransitionSink>,
    metrics: ActorMetrics,
    shutdown: CancellationToken,
    explorer: Explorer,
    /// The robot's action limits (actions cross the wire normalised to `[-1, 1]`).
    limits: (Vec<f32>, Vec<f32>),
    /// Observation floats per env as the env gives them, as they leave the actor, actions.
    dims: (usize, usize, usize),
    obs: Vec<f32>,
    next: Vec<f32>,
    act: Vec<f32>,
    scaled: Vec<f32>,
    /// The transitions collected since the last push.
    out: pb::TransitionBatch,
    /// Each env's pending steps with n-step returns (`None`: one-step transitions,
    /// which go straight into `out`).
    nstep: Option<NStep>,
    report: ActorReport,
    /// Whether the unacknowledged transitions were counted as dropped (once).
    dropped_counted: bool,
    /// The env groups of pipelined inference (`actor.inflight_groups`, contiguous),
    /// and the seq of each group's request in flight.
    groups: Vec<Range<usize>>,
    pending: Vec<Option<u64>>,
}

/// `k` envs split into `g` contiguous groups whose sizes differ by at most one.
pub fn env_groups(k: usize, g: usize) -> Vec<Range<usize>> {
    let g = g.clamp(1, k.max(1));
    (0..g).map(|i| (i * k / g)..((i + 1) * k / g)).collect()
}

/// Appends one n-step transition to an outgoing batch (`truncated`: its episode
/// ended by its time limit at `next_obs`).
pub fn add_transition(out: &mut pb::TransitionBatch, t: Transition<'_>, truncated: bool) {
    out.obs.extend_from_slice(t.obs);
    out.actions.extend_from_slice(t.action);
    out.rewards.push(t.reward);
    out.next_obs.extend_from_slice(t.next_obs);
    out.terminated.push(t.terminated);
    out.truncated.push(truncated);
    out.steps.push(t.steps);
    out.count += 1;
}

/// Floats per observation as it leaves the actor; the reducer must take the env's.
fn reduced_dim(reducer: Option<&Reducer>, raw_dim: usize) -> Result<usize, ActorError> {
    match reducer {
        None => Ok(raw_dim),
        Some(r) if r.in_dim() == raw_dim => Ok(r.out_dim()),
        Some(r) => Err(ActorError::Config(format!(
            "the laser reduction expects {}-dim observations, the env gives {raw_dim}",
            r.in_dim()
        ))),
    }
}

/// The observation as it leaves the actor: reduced when a reducer is given.
fn reduce_rows(reducer: Option<&Reducer>, raw: &[f32], raw_dim: usize, out: &mut [f32]) {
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

fn outcome_pb(o: Outcome) -> (pb::EpisodeOutcome, &'static str) {
    match o {
        Outcome::Success => (pb::EpisodeOutcome::Success, "success"),
        Outcome::Collision => (pb::EpisodeOutcome::Collision, "collision"),
        Outcome::Timeout => (pb::EpisodeOutcome::Timeout, "timeout"),
        Outcome::Running => (pb::EpisodeOutcome::Unspecified, "none"),
    }
}

/// The exploration of actor `p.id`: its σ_i, its seeded RNG and its share of the warm-up
/// (none for an actor that joins a run under way).
fn explorer_for(p: &ActorParams, envs: usize, act_dim: usize) -> Result<Explorer, String> {
    let sigma = p.actor.sigma_for(p.id as usize, p.actors);
    let seed = p.seed ^ (0x9E37_79B9_7F4A_7C15u64.wrapping_mul(p.id as u64 + 1));
    let random_steps = if p.start_episodes > 0 { 0 } else { p.random_steps / p.actors.max(1) as u64 };
    Explorer::new(p.exploration, sigma, seed, random_steps, p.start_episodes, envs, act_dim)
}

impl<E: Env> Actor<E> {
    /// Checks the configuration against the envs and the reducer, and resets the envs.
    pub fn new(
        params: ActorParams,
        envs: Vec<E>,
        reducer: Option<Reducer>,
        client: Box<dyn ActionClient>,
        sink: Box<dyn TransitionSink>,
        metrics: ActorMetrics,
        shutdown: CancellationToken,
    ) -> Result<Self, ActorError> {
        roam_config_core::Validate::validate(&params.actor, &"actor".into())
            .map_err(|e| ActorError::Config(e.to_string()))?;
        let Some(first) = envs.first() else {
            return Err(ActorError::Config("an actor needs at least one env (actor.envs >= 1)".into()));
        };
        let limits = {
            let s = first.action_space();
            (s.low.clone(), s.high.clone())
        };
        let mut envs = VecEnv::new(envs)?;
        let (k, raw_dim, ad) = (envs.num_envs(), envs.obs_dim(), envs.act_dim());
        let od = reduced_dim(reducer.as_ref(), raw_dim)?;
        let explorer = explorer_for(&params, k, ad).map_err(ActorError::Config)?;
        envs.reset(Some(params.seed.wrapping_add(1000 * params.id as u64)));
        let mut obs = vec![0.0f32; k * od];
        reduce_rows(reducer.as_ref(), envs.obs(), raw_dim, &mut obs);
        let groups = env_groups(k, params.actor.inflight_groups);
        let nstep = (params.n_step > 1).then(|| NStep::new(params.n_step, params.gamma, k, od, ad));
        let mut actor = Actor {
            nstep,
            pending: vec![None; groups.len()],
            groups,
            out: pb::TransitionBatch::default(),
            next: vec![0.0; k * od],
            act: vec![0.0; k * ad],
            scaled: vec![0.0; k * ad],
            obs,
            dims: (raw_dim, od, ad),
            limits,
            explorer,
            params,
            envs,
            reducer,
            client,
            sink,
            metrics,
            shutdown,
            report: ActorReport::default(),
            dropped_counted: false,
        };
        actor.out = actor.empty_batch(0);
        Ok(actor)
    }

    /// Runs until `shutdown`, `max_steps`, or the run ending (all of which return
    /// `Ok`); a failed or vanished peer is an error (see [`Actor::on_link_error`]).
    pub fn run(mut self) -> Result<ActorReport, ActorError> {
        self.log_start();
        if self.groups.len() > 1 && self.client.pipelined().is_some() {
            self.run_groups()?;
            return self.finish();
        }
        let all = 0..self.envs.num_envs();
        while !self.shutdown.is_cancelled() && !self.reached_max_steps() {
            self.metrics.heartbeat.beat();
            if self.act()? == Flow::Stop {
                break;
            }
            self.step(all.clone())?;
            if self.batch_full() && self.send()? == Flow::Stop {
                break;
            }
            // The next step starts from the current observation (already the reset one
            // for envs whose episode ended).
            reduce_rows(self.reducer.as_ref(), self.envs.obs(), self.dims.0, &mut self.obs);
        }
        self.finish()
    }

    /// The loop with pipelined inference: the groups take turns; a group takes its
    /// answered actions, steps, and sends its next request, which is on its way while
    /// the other groups step. Each env's transitions still go out in its step order.
    fn run_groups(&mut self) -> Result<(), ActorError> {
        loop {
            for g in 0..self.groups.len() {
                if self.shutdown.is_cancelled() || self.reached_max_steps() {
                    return Ok(());
                }
                self.metrics.heartbeat.beat();
                if self.act_group(g)? == Flow::Stop {
                    return Ok(());
                }
                self.step(self.groups[g].clone())?;
                if self.batch_full() && self.send()? == Flow::Stop {
                    return Ok(());
                }
                let rows = self.groups[g].clone();
                let (raw, od) = (self.dims.0, self.dims.1);
                let raw_rows = &self.envs.obs()[rows.start * raw..rows.end * raw];
                reduce_rows(
                    self.reducer.as_ref(),
                    raw_rows,
                    raw,
                    &mut self.obs[rows.start * od..rows.end * od],
                );
                if !self.explorer.warming_up(self.report.env_steps) && self.submit_group(g)? == Flow::Stop {
                    return Ok(());
                }
            }
        }
    }

    /// Sends group `g`'s observations without waiting for the answer.
    fn submit_group(&mut self, g: usize) -> Result<Flow, ActorError> {
        let rows = self.groups[g].clone();
        let od = self.dims.1;
        let Some(p) = self.client.pipelined() else {
            return Err(ActorError::Config("pipelined inference on a transport without it".into()));
        };
        match p.submit(&self.obs[rows.start * od..rows.end * od], rows.len()) {
            Ok(seq) => self.pending[g] = Some(seq),
            Err(e) => return self.on_link_error(Link::Act, e),
        }
        Ok(Flow::Go)
    }

    /// Group `g`'s actions: random during the warm-up, else the answer to its request
    /// (sent now if none is in flight), checked and with this actor's exploration.
    fn act_group(&mut self, g: usize) -> Result<Flow, ActorError> {
        let rows = self.groups[g].clone();
        let ad = self.dims.2;
        let act = rows.start * ad..rows.end * ad;
        if self.pending[g].is_none() {
            if self.explorer.warming_up(self.report.env_steps) {
                self.explorer.random(&mut self.act[act]);
                return Ok(Flow::Go);
            }
            if self.submit_group(g)? == Flow::Stop {
                return Ok(Flow::Stop);
            }
        }
        let seq = self.pending[g].take().unwrap_or_default();
        let Some(p) = self.client.pipelined() else {
            return Err(ActorError::Config("pipelined inference on a transport without it".into()));
        };
        let reply = match p.receive(seq, &mut self.act[act.clone()]) {
            Ok(r) => r,
            Err(e) => return self.on_link_error(Link::Act, e),
        };
        self.served(reply, act)
    }

    /// Checks served actions (the rows `act`), takes the reply's policy version and
    /// adds this actor's exploration.
    fn served(&mut self, reply: ActReply, act: Range<usize>) -> Result<Flow, ActorError> {
        if let Err(r) = roam_proto::validate::check_served_actions(&self.act[act.clone()]) {
            return self.on_link_error(Link::Act, TransportError::Rejected(r));
        }
        self.report.last_policy_version = reply.policy_version;
        self.metrics.policy_version.set(reply.policy_version as i64);
        let first_env = act.start / self.dims.2.max(1);
        self.explorer.explore(first_env, &mut self.act[act]).map_err(ActorError::Config)?;
        Ok(Flow::Go)
    }

    fn log_start(&self) {
        let (id, envs, obs_dim) = (self.params.id, self.envs.num_envs(), self.dims.1);
        let random_steps = self.explorer.random_steps();
        match self.explorer.epsilon() {
            None => {
                let (sigma, noise_scale) = (self.explorer.sigma(), self.explorer.noise_scale());
                tracing::info!(id, envs, obs_dim, sigma, noise_scale, random_steps, "actor starts")
            }
            Some(epsilon) => {
                tracing::info!(id, envs, obs_dim, epsilon, random_steps, "actor starts (ε-greedy)")
            }
        }
    }

    fn reached_max_steps(&self) -> bool {
        self.params.max_steps > 0 && self.report.env_steps >= self.params.max_steps
    }

    /// Chooses this step's actions: random during the warm-up, then the served policy's
    /// (one round trip to the inference server) plus this actor's exploration.
    fn act(&mut self) -> Result<Flow, ActorError> {
        if self.explorer.warming_up(self.report.env_steps) {
            self.explorer.random(&mut self.act);
            return Ok(Flow::Go);
        }
        let reply = match self.client.act(&self.obs, self.envs.num_envs(), &mut self.act) {
            Ok(r) => r,
            Err(e) => return self.on_link_error(Link::Act, e),
        };
        self.served(reply, 0..self.act.len())
    }

    /// Steps the envs `envs` (all of them, or one group) with the chosen actions
    /// (scaled to the robot's limits) and adds the transitions `(s, a, r, s',
    /// terminated, truncated)` and finished episodes to the outgoing batch; truncated
    /// steps bootstrap at the learner.
    fn step(&mut self, envs: Range<usize>) -> Result<(), ActorError> {
        let (raw_dim, od, ad) = self.dims;
        let (a, o) = (envs.start * ad..envs.end * ad, envs.start * od..envs.end * od);
        for i in envs.clone() {
            let rows = i * ad..(i + 1) * ad;
            scale_action(&self.act[rows.clone()], &self.limits.0, &self.limits.1, &mut self.scaled[rows]);
        }
        // `next_obs` holds s' (the final observation where an episode ended).
        self.envs.step_range(envs.clone(), &self.scaled[a.clone()])?;
        let raw_next = &self.envs.next_obs()[envs.start * raw_dim..envs.end * raw_dim];
        reduce_rows(self.reducer.as_ref(), raw_next, raw_dim, &mut self.next[o.clone()]);
        let n = envs.len();
        self.report.env_steps += n as u64;
        self.metrics.env_steps.inc_by(n as u64);
        if self.nstep.is_some() {
            self.collect_n_step(envs.clone());
        } else {
            let out = &mut self.out;
            out.obs.extend_from_slice(&self.obs[o.clone()]);
            out.actions.extend_from_slice(&self.act[a]);
            out.rewards.extend_from_slice(&self.envs.rewards()[envs.clone()]);
            out.next_obs.extend_from_slice(&self.next[o]);
            out.terminated.extend_from_slice(&self.envs.terminated()[envs.clone()]);
            out.truncated.extend_from_slice(&self.envs.truncated()[envs.clone()]);
            out.count += n as u32;
        }
        self.out.policy_version = self.report.last_policy_version;
        self.record_episodes(envs);
        Ok(())
    }

    /// Feeds this step of `envs` to their n-step windows; what completes goes into
    /// the outgoing batch (up to `n` transitions for an env whose episode ended).
    fn collect_n_step(&mut self, envs: Range<usize>) {
        let (_, od, ad) = self.dims;
        let Some(acc) = self.nstep.as_mut() else { return };
        let (rewards, terminated, truncated) =
            (self.envs.rewards(), self.envs.terminated(), self.envs.truncated());
        for i in envs {
            let (o, a) = (i * od..(i + 1) * od, i * ad..(i + 1) * ad);
            let out = &mut self.out;
            acc.push(
                i,
                &self.obs[o.clone()],
                &self.act[a],
                rewards[i],
                &self.next[o],
                terminated[i],
                truncated[i],
                |t, truncated| add_transition(out, t, truncated),
            );
        }
    }

    /// Reports every episode of `envs` that ended in this step (metrics, ε, the outgoing batch).
    fn record_episodes(&mut self, envs: Range<usize>) {
        for i in envs {
            let Some((ret, len)) = self.envs.finished_episode(i) else { continue };
            let (o, label) = outcome_pb(self.envs.outcomes()[i]);
            self.metrics.record_episode(label, ret);
            self.report.episodes += 1;
            self.explorer.end_episode(i);
            self.out.episodes.push(pb::EpisodeReport {
                actor_id: self.params.id,
                env_index: i as u32,
                episode_return: ret,
                length: len,
                outcome: o as i32,
                policy_version: self.report.last_policy_version,
            });
        }
    }

    /// Whether another step could overflow the batch (`push_batch` transitions, or the
    /// episode reports one batch carries). A step adds K transitions; with n-step
    /// returns up to K·n where episodes end, which the learner's limits allow for
    /// (`max_transitions >= push_batch + K·n`).
    fn batch_full(&self) -> bool {
        let k = self.envs.num_envs();
        self.out.count as usize + k > self.params.actor.push_batch
            || self.out.episodes.len() + k > roam_proto::shm::MAX_EPISODES_PER_BATCH
    }

    /// Ships the batch to the learner. `push` blocks while the learner is behind; a
    /// timeout is that back-pressure from a busy learner, not a failure: retried.
    fn send(&mut self) -> Result<Flow, ActorError> {
        let mut pushed = self.sink.push(&self.out);
        while let Err(TransportError::Timeout { after, .. }) = &pushed
            && !self.shutdown.is_cancelled()
        {
            let id = self.params.id;
            tracing::warn!("actor {id}: the learner took over {after:?} to accept a batch; retrying");
            pushed = self.sink.push(&self.out);
        }
        if let Err(e) = pushed {
            return self.on_link_error(Link::Transitions, e);
        }
        self.report.batches += 1;
        self.report.transitions += self.out.count as u64;
        self.metrics.transitions_pushed.inc_by(self.out.count as u64);
        self.out = self.empty_batch(self.out.seq + 1);
        Ok(Flow::Go)
    }

    /// What a failed call on `link` means for this actor, decided on the variant:
    /// during shutdown anything is the end; `Finished` is the run ending (stop, exit
    /// 0); a learner that is `Unavailable` fails the actor when a supervisor restarts
    /// learners (`learner_may_restart`, so this actor is restarted and reconnects) and
    /// otherwise takes the run with it (stop); everything else, an inference server
    /// still unavailable after the client's reconnect attempts included, is an error.
    fn on_link_error(&mut self, link: Link, e: TransportError) -> Result<Flow, ActorError> {
        let id = self.params.id;
        if link == Link::Transitions {
            self.count_unacknowledged(true);
        }
        match e {
            _ if self.shutdown.is_cancelled() => {}
            TransportError::Finished { .. } => {}
            TransportError::Unavailable { .. } if link == Link::Transitions => {
                if self.params.learner_may_restart {
                    return Err(ActorError::LearnerLost(e));
                }
            }
            e => return Err(e.into()),
        }
        tracing::info!("actor {id} stops: {e}");
        Ok(Flow::Stop)
    }

    /// Ends the run: ending the stream waits for the learner's summary, which is only
    /// worth it when the actor stopped by itself (`max_steps`). On shutdown or when the
    /// run ended the sink is dropped instead (which aborts the stream), so SIGTERM
    /// never waits on a busy learner.
    fn finish(mut self) -> Result<ActorReport, ActorError> {
        if !self.shutdown.is_cancelled() && self.reached_max_steps() && self.send_last()? == Flow::Go {
            let s = self.sink.finish()?;
            let id = self.params.id;
            tracing::info!(batches = s.batches, transitions = s.transitions, "actor {id} finished");
        }
        self.count_unacknowledged(false);
        self.report.epsilon = self.explorer.epsilon();
        Ok(self.report)
    }

    /// Ships the last steps of an actor that stopped by itself: the n-step windows'
    /// tails (each bootstrapping from where its env stands) and the batch not yet full.
    fn send_last(&mut self) -> Result<Flow, ActorError> {
        if let Some(acc) = self.nstep.as_mut() {
            let out = &mut self.out;
            acc.flush_all(|t, truncated| add_transition(out, t, truncated));
        }
        if self.out.count == 0 {
            return Ok(Flow::Go);
        }
        self.send()
    }

    /// Counts what the sink holds unacknowledged as lost (`link_lost`, else `stopped`): the actor
    /// ends with it (an error or a stop follows). Once per actor: a link error that
    /// stops the actor is not counted again by [`Actor::finish`].
    fn count_unacknowledged(&mut self, link_lost: bool) {
        let n = self.sink.unacknowledged();
        if !std::mem::replace(&mut self.dropped_counted, true) && n > 0 {
            tracing::warn!(
                actor = self.params.id,
                transitions = n,
                "pushed transitions the learner never acknowledged"
            );
            let dropped = &self.metrics.transitions_dropped;
            if link_lost {
                dropped.link_lost.inc_by(n)
            } else {
                dropped.stopped.inc_by(n)
            };
        }
    }

    /// An empty outgoing batch numbered `seq`, with room for `push_batch` transitions.
    fn empty_batch(&self, seq: u64) -> pb::TransitionBatch {
        let (_, od, ad) = self.dims;
        let cap = self.params.actor.push_batch;
        pb::TransitionBatch {
            actor_id: self.params.id,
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
            incarnation: 0, // the sink stamps its own
            steps: Vec::new(),
        }
    }
}
