//! roam's learning core.
//!
//! Pure computation, no I/O except explicit checkpoint load/save: the MLP engine
//! (`nn`), the algorithms of the paper (TD3, DDPG, Double DQN), replay with a
//! samples-per-insert rate limiter, exploration noise, and laser-state reduction;
//! and the on-policy estimators of the paper's background (`advantage`: GAE, PPO's
//! clipped and dual-clip objectives, V-trace).

pub mod action_grid;
pub mod advantage;
pub mod agent;
pub mod build;
pub mod checkpoint;
pub mod config;
pub mod ddpg;
pub mod ddqn;
pub mod divergence;
pub mod epsilon;
pub mod nmf;
pub mod nn;
pub mod noise;
pub mod noise_anneal;
pub mod nstep;
pub mod ou_noise;
pub mod priority;
pub mod rate_limiter;
pub mod reducer;
pub mod reduction;
pub mod replay;
pub mod td3;
pub mod trainer;
pub mod update;
