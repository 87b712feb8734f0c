//! What a command or role receives from the configuration beyond its own section:
//! the single-process trainer's settings (`[run]` + `[replay]`) and the agent
//! (`[algo]` + `[network]` + `run.seed`, built by `roam_rl::build`). `train`, the
//! roles and the experiments take these instead of picking keys themselves, so the
//! every-key test (`tests/every_key.rs`) sees what they see.

use crate::{Config, EnvKind};
use roam_rl::build::AgentSpec;
use roam_rl::trainer::TrainerConfig;
use roam_sim::EnvBounds;

impl Config {
    /// The single-process trainer's settings (`orchestrator train`, experiments).
    pub fn trainer_config(&self) -> TrainerConfig {
        TrainerConfig {
            steps: self.run.steps,
            episodes: self.run.episodes,
            random_steps: self.run.random_steps,
            eval_every: self.run.eval_every,
            eval_episodes: self.run.eval_episodes,
            seed: self.run.seed,
            eval_seed: 1_000_000 + self.run.seed * 1000,
            replay_capacity: self.replay.capacity,
            rate: self.replay.rate_limiter(),
            learner_log_every: self.run.learner_log_every,
            epsilon: match self.algo.exploration {
                roam_rl::epsilon::ExplorationKind::Epsilon => Some(self.algo.epsilon),
                roam_rl::epsilon::ExplorationKind::Noise => None,
            },
            noise_anneal: self.algo.noise_anneal,
            n_step: self.replay.n_step,
            priority: self.replay.priority,
            gamma: self.algo.gamma(),
        }
    }

    /// The agent of `algo.kind` for these (reduced) sizes, seeded by `run.seed`;
    /// `.build()` makes it.
    pub fn agent_spec(&self, obs_dim: usize, act_dim: usize) -> AgentSpec {
        AgentSpec::new(&self.algo, &self.network, obs_dim, act_dim, self.run.seed)
    }

    /// What the run's environment can produce (`roam_sim::bounds`), from `[env]`
    /// alone: the range every arriving observation, action and reward is checked
    /// against, and the reward range the learner's divergence bound derives from.
    pub fn env_bounds(&self) -> EnvBounds {
        match self.env.kind {
            EnvKind::Nav => self.env.nav.bounds(),
            EnvKind::Pendulum => roam_sim::PendulumConfig::default().bounds(),
            EnvKind::Tracking => self.env.tracking.bounds(),
        }
    }
}
