//! The actor role (the paper's executor): steps a `VecEnv` of K simulators, sends
//! observations to the inference server, ships transitions to the learner and
//! reports finished episodes. It holds no network.

pub mod config;
pub use config::ActorConfig;
