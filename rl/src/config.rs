//! The `[algo]`, `[network]` and `[replay]` sections: which algorithm learns, its
//! hyperparameters (the algorithms' own structs: [`Td3Config`], [`DdpgConfig`],
//! [`DdqnConfig`]), the network shape every algorithm shares and the replay with its
//! samples-per-insert ratio; each with its range checks ([`Validate`]).
//!
//! `[network]` and `algo.threads` are one value for every algorithm: their copies in
//! the algorithm structs are filled by [`AlgoConfig::propagate`] and may not be set
//! per algorithm ([`SET_ELSEWHERE`]). `crate::build` makes the agent from these
//! sections.

use crate::ddpg::DdpgConfig;
use crate::ddqn::DdqnConfig;
use crate::epsilon::{EpsilonConfig, ExplorationKind};
use crate::nn::Activation;
use crate::noise_anneal::NoiseAnneal;
use crate::priority::PriorityConfig;
use crate::rate_limiter::{RateLimiter, RateLimiterConfig, RateLimiterError};
use crate::td3::Td3Config;
use roam_config_core::check::{at_least, ensure, in_range, non_negative, positive, unit};
use roam_config_core::{ConfigError, KeyPath, Validate};
use serde::{Deserialize, Serialize};

/// Keys of the algorithm structs that another key sets for every algorithm.
pub const SET_ELSEWHERE: [(&str, &str); 3] =
    [("hidden", "network.hidden"), ("activation", "network.activation"), ("threads", "algo.threads")];

/// `algo.kind`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum AlgoKind {
    Td3,
    Ddpg,
    Ddqn,
}

impl AlgoKind {
    pub fn as_str(self) -> &'static str {
        match self {
            AlgoKind::Td3 => "td3",
            AlgoKind::Ddpg => "ddpg",
            AlgoKind::Ddqn => "ddqn",
        }
    }
}

/// `[algo]`: which algorithm, the threads of one update, and each algorithm's
/// hyperparameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlgoConfig {
    pub kind: AlgoKind,
    /// Threads one update may use (1..=64).
    pub threads: usize,
    /// TD3 / DDPG: their own noise only, or the paper's ε-greedy on top (`crate::epsilon`).
    pub exploration: ExplorationKind,
    /// The ε schedule of `exploration = "epsilon"`.
    pub epsilon: EpsilonConfig,
    /// TD3 / DDPG: the per-episode scale of their exploration noise.
    pub noise_anneal: NoiseAnneal,
    pub td3: Td3Config,
    pub ddpg: DdpgConfig,
    pub ddqn: DdqnConfig,
}

/// `[network]`: hidden widths and activation of every network (actor, critics, Q).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkConfig {
    pub hidden: Vec<usize>,
    pub activation: Activation,
}

/// `[replay]`: capacity, warm-up and the update-to-data ratio.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplayConfig {
    pub capacity: usize,
    /// Transitions stored before the first update.
    pub min_size: usize,
    /// Updates per inserted transition.
    pub samples_per_insert: f64,
    /// How far (in updates) the ratio may drift; >= max(1, samples_per_insert).
    pub error_buffer: f64,
    /// Env steps per stored transition: n-step returns (`crate::nstep`), 1 to 32;
    /// 1 stores one-step transitions.
    pub n_step: usize,
    /// `[replay.priority]`: prioritized sampling (`crate::priority`); `alpha = 0`
    /// samples uniformly.
    pub priority: PriorityConfig,
}

impl AlgoConfig {
    /// The discount `γ` of the algorithm `kind` selects.
    pub fn gamma(&self) -> f32 {
        match self.kind {
            AlgoKind::Td3 => self.td3.gamma,
            AlgoKind::Ddpg => self.ddpg.gamma,
            AlgoKind::Ddqn => self.ddqn.gamma,
        }
    }

    /// Copies `[network]` and `threads` into every algorithm's struct.
    pub fn propagate(&mut self, net: &NetworkConfig) {
        let (h, a, t) = (&net.hidden, net.activation, self.threads);
        (self.td3.hidden, self.td3.activation, self.td3.threads) = (h.clone(), a, t);
        (self.ddpg.hidden, self.ddpg.activation, self.ddpg.threads) = (h.clone(), a, t);
        (self.ddqn.hidden, self.ddqn.activation, self.ddqn.threads) = (h.clone(), a, t);
    }
}

/// The longest n-step return `replay.n_step` allows: past a few tens of steps the
/// return is close to Monte Carlo, and the actor holds `n` steps per env.
pub const MAX_N_STEP: usize = 32;

impl ReplayConfig {
    /// The samples-per-insert limiter's settings.
    pub fn rate_limiter(&self) -> RateLimiterConfig {
        RateLimiterConfig {
            min_size: self.min_size,
            samples_per_insert: self.samples_per_insert,
            error_buffer: self.error_buffer,
        }
    }
}

impl Validate for AlgoConfig {
    fn validate(&self, at: &KeyPath) -> Result<(), ConfigError> {
        in_range(at, "threads", self.threads, 1, 64)?;
        let eps = at.join("epsilon");
        unit(&eps, "start", self.epsilon.start, false)?;
        unit(&eps, "decay", self.epsilon.decay, false)?;
        unit(&eps, "min", self.epsilon.min, false)?;
        let anneal = at.join("noise_anneal");
        let na = self.noise_anneal;
        ensure(
            na.final_scale > 0.0 && na.final_scale <= 1.0,
            &anneal,
            "final_scale",
            na.final_scale,
            "in (0, 1]",
        )?;
        let from = format!(">= from_episode ({})", na.from_episode);
        ensure(na.to_episode >= na.from_episode, &anneal, "to_episode", na.to_episode, &from)?;
        if !na.is_constant() && self.kind == AlgoKind::Ddqn {
            return Err(ConfigError::invalid(
                anneal.join("final_scale"),
                na.final_scale,
                "1 with algo.kind = ddqn (Double DQN explores ε-greedily by [algo.ddqn] epsilon_*)",
            ));
        }
        if self.exploration == ExplorationKind::Epsilon && self.kind == AlgoKind::Ddqn {
            return Err(ConfigError::invalid(
                at.join("exploration"),
                "epsilon",
                "\"noise\" with algo.kind = ddqn (Double DQN explores ε-greedily by [algo.ddqn] epsilon_*)",
            ));
        }
        td3(&self.td3, &at.join("td3"))?;
        ddpg(&self.ddpg, &at.join("ddpg"))?;
        ddqn(&self.ddqn, &at.join("ddqn"))
    }
}

fn td3(t: &Td3Config, at: &KeyPath) -> Result<(), ConfigError> {
    positive(at, "actor_lr", t.actor_lr)?;
    positive(at, "critic_lr", t.critic_lr)?;
    at_least(at, "batch_size", t.batch_size, 1)?;
    unit(at, "gamma", t.gamma, false)?;
    unit(at, "tau", t.tau, true)?;
    non_negative(at, "policy_noise", t.policy_noise)?;
    non_negative(at, "noise_clip", t.noise_clip)?;
    non_negative(at, "exploration_noise", t.exploration_noise)?;
    at_least(at, "policy_delay", t.policy_delay, 1)
}

fn ddpg(d: &DdpgConfig, at: &KeyPath) -> Result<(), ConfigError> {
    positive(at, "actor_lr", d.actor_lr)?;
    positive(at, "critic_lr", d.critic_lr)?;
    at_least(at, "batch_size", d.batch_size, 1)?;
    unit(at, "gamma", d.gamma, false)?;
    unit(at, "tau", d.tau, true)?;
    let ou = at.join("ou");
    positive(&ou, "dt", d.ou.dt)?;
    non_negative(&ou, "theta", d.ou.theta)?;
    non_negative(&ou, "sigma", d.ou.sigma)?;
    ensure(d.ou.mu.is_finite(), &ou, "mu", d.ou.mu, "a finite number")
}

fn ddqn(q: &DdqnConfig, at: &KeyPath) -> Result<(), ConfigError> {
    positive(at, "lr", q.lr)?;
    at_least(at, "batch_size", q.batch_size, 1)?;
    unit(at, "gamma", q.gamma, false)?;
    unit(at, "tau", q.tau, true)?;
    at_least(at, "target_update_every", q.target_update_every, 1)?;
    in_range(at, "bins", q.bins, 2, 64)?;
    unit(at, "epsilon_start", q.epsilon_start, false)?;
    unit(at, "epsilon_decay", q.epsilon_decay, false)?;
    unit(at, "epsilon_min", q.epsilon_min, false)?;
    positive(at, "huber_delta", q.huber_delta)
}

impl Validate for NetworkConfig {
    fn validate(&self, at: &KeyPath) -> Result<(), ConfigError> {
        let ok = !self.hidden.is_empty() && !self.hidden.contains(&0);
        ensure(ok, at, "hidden", format!("{:?}", self.hidden), "at least one layer, every width >= 1")
    }
}

impl Validate for ReplayConfig {
    fn validate(&self, at: &KeyPath) -> Result<(), ConfigError> {
        at_least(at, "capacity", self.capacity, 1)?;
        in_range(at, "n_step", self.n_step, 1, MAX_N_STEP)?;
        self.priority.validate(&at.join("priority"))?;
        let allowed = format!(
            "<= replay.capacity = {} (the replay never holds more: no update would run)",
            self.capacity
        );
        ensure(self.min_size <= self.capacity, at, "min_size", self.min_size, &allowed)?;
        match RateLimiter::new(self.rate_limiter()) {
            Ok(_) => Ok(()),
            Err(RateLimiterError::Ratio(v)) => {
                Err(ConfigError::invalid(at.join("samples_per_insert"), v, "a finite number > 0"))
            }
            Err(RateLimiterError::ErrorBuffer { got, min }) => Err(ConfigError::invalid(
                at.join("error_buffer"),
                got,
                format!(">= max(1, samples_per_insert) = {min}, or learner and actors deadlock"),
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn algo() -> AlgoConfig {
        AlgoConfig {
            kind: AlgoKind::Td3,
            threads: 1,
            exploration: ExplorationKind::Noise,
            epsilon: EpsilonConfig::default(),
            noise_anneal: NoiseAnneal::default(),
            td3: Td3Config::default(),
            ddpg: DdpgConfig::default(),
            ddqn: DdqnConfig::default(),
        }
    }

    #[test]
    fn the_algorithms_defaults_pass_and_errors_name_the_key() {
        let at = KeyPath::new("algo");
        algo().validate(&at).unwrap();
        let mut a = algo();
        a.td3.gamma = 1.5;
        assert_eq!(a.validate(&at).unwrap_err().to_string(), "`algo.td3.gamma` = 1.5; allowed: [0, 1]");
        let mut a = algo();
        a.ddpg.ou.dt = 0.0;
        assert!(a.validate(&at).unwrap_err().to_string().contains("`algo.ddpg.ou.dt` = 0"));
        let mut a = algo();
        a.ddqn.bins = 1;
        assert!(a.validate(&at).unwrap_err().to_string().contains("`algo.ddqn.bins` = 1; allowed: 2..=64"));
    }

    #[test]
    fn network_and_replay_are_checked() {
        let net = NetworkConfig { hidden: vec![64, 0], activation: Activation::Relu };
        let e = net.validate(&KeyPath::new("network")).unwrap_err().to_string();
        assert!(e.contains("`network.hidden` = [64, 0]"), "{e}");
        let r = ReplayConfig {
            capacity: 10,
            min_size: 1,
            samples_per_insert: 2.0,
            error_buffer: 0.5,
            n_step: 1,
            priority: PriorityConfig::default(),
        };
        let e = r.validate(&KeyPath::new("replay")).unwrap_err().to_string();
        assert!(
            e.contains("`replay.error_buffer` = 0.5") && e.contains(">= max(1, samples_per_insert) = 2"),
            "{e}"
        );
        for n in [0, MAX_N_STEP + 1] {
            let r = ReplayConfig { error_buffer: 100.0, n_step: n, ..r.clone() };
            let e = r.validate(&KeyPath::new("replay")).unwrap_err().to_string();
            assert!(e.contains(&format!("`replay.n_step` = {n}; allowed: 1..=32")), "{e}");
        }
        let bad = PriorityConfig { alpha: -0.1, ..PriorityConfig::default() };
        let r = ReplayConfig { error_buffer: 100.0, priority: bad, ..r.clone() };
        let e = r.validate(&KeyPath::new("replay")).unwrap_err().to_string();
        assert!(e.contains("`replay.priority.alpha` = -0.1"), "{e}");
    }

    #[test]
    fn propagate_fills_every_algorithm() {
        let mut a = algo();
        a.threads = 3;
        a.propagate(&NetworkConfig { hidden: vec![8], activation: Activation::Tanh });
        assert_eq!(
            (a.td3.hidden.as_slice(), a.ddpg.activation, a.ddqn.threads),
            (&[8][..], Activation::Tanh, 3)
        );
    }
}
