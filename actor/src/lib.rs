//! The actor role (the paper's executor, docs/paper.md): steps a `VecEnv` of K
//! simulators, sends the batched observations to the inference server through an
//! [`ActionClient`], adds its own exploration — Gaussian noise σ_i for TD3/DDPG
//! (Ape-X: each actor explores at its own scale, [`ActorConfig::sigma_for`]), ε-greedy
//! over the discrete action grid for Double DQN ([`exploration`]) — ships transitions to the
//! learner in batches of `push_batch` through a [`TransitionSink`] (whose `push`
//! blocks while the learner is behind: back-pressure) and reports finished episodes
//! (return, length, outcome, policy version) inside those batches. It holds no network.
//!
//! State reduction happens HERE, once: the laser part of every observation is
//! reduced (`roam_rl::reducer::Reducer`: min-pooling into the paper's 20 bins, or NMF features) before it leaves
//! the actor, so the inference server, the learner and the replay all see the
//! reduced state and nobody else reduces.
//!
//! One thread: the loop is act → explore → step → collect → push ([`Actor`]). Actions
//! cross the wire normalised to `[-1, 1]` (the actor network's tanh range) and are
//! scaled to the robot's limits only for `Env::step`; the replay stores normalised
//! actions. How the run ends is decided on the transport error's variant
//! ([`roam_proto::transport::TransportError`]): `Finished` is the run ending (exit 0),
//! an unavailable learner fails the actor under `learner_may_restart`.

pub mod actor;
pub mod config;
pub mod exploration;
pub use actor::{Actor, ActorError, ActorParams, ActorReport};
pub use config::ActorConfig;
pub use exploration::{EpsilonGreedy, Exploration, Explorer};

use roam_proto::transport::{ActionClient, CancellationToken, TransitionSink};
use roam_rl::reducer::Reducer;
use roam_sim::Env;
use roam_telemetry::ActorMetrics;

/// Runs one actor ([`Actor`]) until `shutdown`, `max_steps`, or the run ending, all
/// of which return `Ok`. `envs` are K environments of one kind; `reducer` reduces their laser (min-pooling or NMF).
pub fn run<E: Env>(
    params: &ActorParams,
    envs: Vec<E>,
    reducer: Option<Reducer>,
    client: Box<dyn ActionClient>,
    sink: Box<dyn TransitionSink>,
    metrics: ActorMetrics,
    shutdown: CancellationToken,
) -> Result<ActorReport, ActorError> {
    Actor::new(params.clone(), envs, reducer, client, sink, metrics, shutdown)?.run()
}
