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
    fn each_kind_builds_its_agent_with_the_shared_network() {
        let net = NetworkConfig { hidden: vec![8, 8], activation: Activation::Tanh };
        for kind in [AlgoKind::Td3, AlgoKind::Ddpg, AlgoKind::Ddqn] {
            let algo = AlgoConfig {
                kind,
                threads: 1,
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
