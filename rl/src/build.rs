//! An agent from its configuration: the one place that turns `[algo]`, `[network]`,
//! the (reduced) observation and action sizes and a seed into the `Box<dyn Agent>`
//! of TD3, DDPG or Double DQN. `orchestrator train`, the learner and inference roles
//! and the experiments all build through here, so they agree on the network shape.

use crate::agent::Agent;
use crate::config::{AlgoConfig, AlgoKind, NetworkConfig};
use crate::ddpg::{Ddpg, DdpgConfig};
use crate::ddqn::{ActionGrid, Ddqn, DdqnConfig};
use crate::td3::{Td3, Td3Config};

/// The chosen algorithm with every hyperparameter resolved (network shape and
/// threads filled in from `[network]` and `algo.threads`).
#[derive(Debug, Clone, PartialEq)]
pub enum AgentConfig {
    Td3(Td3Config),
    Ddpg(DdpgConfig),
    Ddqn(DdqnConfig),
}

/// Everything an agent is built from.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentSpec {
    pub algo: AgentConfig,
    pub obs_dim: usize,
    pub act_dim: usize,
    pub seed: u64,
}

impl AgentConfig {
    /// The `algo.kind` algorithm's struct with `[network]` and `algo.threads` in it.
    pub fn from_sections(algo: &AlgoConfig, net: &NetworkConfig) -> Self {
        let mut a = algo.clone();
        a.propagate(net);
        match a.kind {
            AlgoKind::Td3 => AgentConfig::Td3(a.td3),
            AlgoKind::Ddpg => AgentConfig::Ddpg(a.ddpg),
            AlgoKind::Ddqn => AgentConfig::Ddqn(a.ddqn),
        }
    }
}

impl AgentSpec {
    pub fn new(algo: &AlgoConfig, net: &NetworkConfig, obs_dim: usize, act_dim: usize, seed: u64) -> Self {
        AgentSpec { algo: AgentConfig::from_sections(algo, net), obs_dim, act_dim, seed }
    }

    /// A fresh agent (networks initialised from `seed`).
    pub fn build(&self) -> Box<dyn Agent> {
        let (o, a, s) = (self.obs_dim, self.act_dim, self.seed);
        match &self.algo {
            AgentConfig::Td3(c) => Box::new(Td3::new(o, a, c.clone(), s)),
            AgentConfig::Ddpg(c) => Box::new(Ddpg::new(o, a, c.clone(), s)),
            AgentConfig::Ddqn(c) => Box::new(Ddqn::new(o, a, c.clone(), s)),
        }
    }
}

/// What an agent holds, estimated from its network shapes before anything is
/// allocated (the resource check at start compares it with the memory and disk
/// there are). Bytes saturate at `u64::MAX`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Footprint {
    /// Trained parameters of every network (actor, critics or Q-network).
    pub params: u64,
    /// Memory: per trained network its parameters, gradients, two Adam moments and
    /// its target copy (with the copy's gradient buffer), i.e. 6 floats per
    /// parameter, plus forward/backward activations of one batch for it and its target.
    pub memory_bytes: u64,
    /// One checkpoint: parameters, targets and both Adam moments (4 floats per parameter).
    pub checkpoint_bytes: u64,
}

/// Parameters of a dense MLP over `dims` (weights and biases).
fn mlp_params(dims: &[usize]) -> u128 {
    sum_saturating(dims.windows(2).map(|w| (w[0] as u128 * w[1] as u128).saturating_add(w[1] as u128)))
}

/// A sum that stops at `u128::MAX` (absurd layer sizes must not overflow in debug builds).
fn sum_saturating(xs: impl Iterator<Item = u128>) -> u128 {
    xs.fold(0, u128::saturating_add)
}

fn saturate(x: u128) -> u64 {
    x.min(u64::MAX as u128) as u64
}

impl AgentSpec {
    /// The estimate of [`Footprint`] for this spec.
    pub fn footprint(&self) -> Footprint {
        let (o, a) = (self.obs_dim, self.act_dim);
        let with = |input: usize, hidden: &[usize], out: usize| {
            let mut d = vec![input];
            d.extend_from_slice(hidden);
            d.push(out);
            d
        };
        let (nets, batch): (Vec<Vec<usize>>, usize) = match &self.algo {
            AgentConfig::Td3(c) => (
                vec![with(o, &c.hidden, a), with(o + a, &c.hidden, 1), with(o + a, &c.hidden, 1)],
                c.batch_size,
            ),
            AgentConfig::Ddpg(c) => (vec![with(o, &c.hidden, a), with(o + a, &c.hidden, 1)], c.batch_size),
            AgentConfig::Ddqn(c) => {
                let out = (c.bins as u128).saturating_pow(a as u32).min(usize::MAX as u128) as usize;
                (vec![with(o, &c.hidden, out)], c.batch_size)
            }
        };
        let params = sum_saturating(nets.iter().map(|d| mlp_params(d)));
        let widths = sum_saturating(nets.iter().map(|d| sum_saturating(d.iter().map(|&w| w as u128))));
        let activations = widths.saturating_mul(batch as u128 * 2 * 2);
        Footprint {
            params: saturate(params),
            memory_bytes: saturate(params.saturating_mul(6).saturating_add(activations).saturating_mul(4)),
            checkpoint_bytes: saturate(params.saturating_mul(4 * 4)),
        }
    }
}

/// The agent of `algo.kind` for these sizes and seed.
pub fn agent(
    algo: &AlgoConfig,
    net: &NetworkConfig,
    obs_dim: usize,
    act_dim: usize,
    seed: u64,
) -> Box<dyn Agent> {
    AgentSpec::new(algo, net, obs_dim, act_dim, seed).build()
}

/// Double DQN's discrete action set: `algo.ddqn.bins` values per action dimension.
pub fn action_grid(algo: &AlgoConfig, act_dim: usize) -> ActionGrid {
    ActionGrid::new(algo.ddqn.bins, act_dim)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::Activation;

    #[test]
    fn the_footprint_counts_every_network_and_saturates() {
        let algo = AlgoConfig {
            kind: AlgoKind::Td3,
            threads: 1,
            exploration: crate::epsilon::ExplorationKind::Noise,
            epsilon: crate::epsilon::EpsilonConfig::default(),
            noise_anneal: crate::noise_anneal::NoiseAnneal::default(),
            td3: Td3Config { batch_size: 2, ..Td3Config::default() },
            ddpg: DdpgConfig::default(),
            ddqn: DdqnConfig::default(),
        };
        let net = NetworkConfig { hidden: vec![4], activation: Activation::Relu };
        let f = AgentSpec::new(&algo, &net, 3, 2, 0).footprint();
        // actor 3-4-2: 16 + 10; two critics 5-4-1: 24 + 5 each.
        assert_eq!(f.params, 26 + 2 * 29);
        assert_eq!(f.checkpoint_bytes, 84 * 16);
        // 6 floats per parameter, activations 2 rows × (9 + 10 + 10) widths × 4.
        assert_eq!(f.memory_bytes, (84 * 6 + 2 * 29 * 4) * 4);
        let huge = NetworkConfig { hidden: vec![100_000, 100_000], activation: Activation::Relu };
        assert!(AgentSpec::new(&algo, &huge, 3, 2, 0).footprint().memory_bytes > 100 << 30);
        let absurd = NetworkConfig { hidden: vec![usize::MAX; 8], activation: Activation::Relu };
        assert_eq!(AgentSpec::new(&algo, &absurd, 3, 2, 0).footprint().memory_bytes, u64::MAX);
    }

    #[test]
    fn each_kind_builds_its_agent_with_the_shared_network() {
        let net = NetworkConfig { hidden: vec![8, 8], activation: Activation::Tanh };
        for kind in [AlgoKind::Td3, AlgoKind::Ddpg, AlgoKind::Ddqn] {
            let algo = AlgoConfig {
                kind,
                threads: 1,
                exploration: crate::epsilon::ExplorationKind::Noise,
                epsilon: crate::epsilon::EpsilonConfig::default(),
                noise_anneal: crate::noise_anneal::NoiseAnneal::default(),
                td3: Td3Config::default(),
                ddpg: DdpgConfig::default(),
                ddqn: DdqnConfig { bins: 3, ..DdqnConfig::default() },
            };
            let spec = AgentSpec::new(&algo, &net, 6, 2, 0);
            let hidden = match &spec.algo {
                AgentConfig::Td3(c) => &c.hidden,
                AgentConfig::Ddpg(c) => &c.hidden,
                AgentConfig::Ddqn(c) => &c.hidden,
            };
            assert_eq!(hidden, &vec![8, 8], "{kind:?}");
            let agent = spec.build();
            // TD3 / DDPG serve the actor (2 actions); Double DQN its Q-network (3^2 values).
            let outputs = if kind == AlgoKind::Ddqn { 9 } else { 2 };
            assert_eq!(agent.policy().out_dim(), outputs, "{kind:?}");
            assert_eq!(action_grid(&algo, 2).n_actions(), 9);
        }
    }
}
