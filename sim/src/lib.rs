//! roam's simulators.
//!
//! Everything here is pure computation: no async, no sockets, and no file access
//! except the explicit scene/map loaders. Every environment implements [`Env`]
//! (Gymnasium semantics), so the learning core (`roam-rl`) and the actor role
//! treat Pendulum, the lidar navigation world and the trajectory-tracking robot
//! alike.

pub mod bounds;
pub mod config;
pub mod env;
pub mod error;
pub mod nav;
pub mod pendulum;
pub mod tracking;
pub mod vec_env;

pub use bounds::{EnvBounds, RewardRange};
pub use env::{BoxSpace, Env, Outcome, Step};
pub use error::SimError;
pub use nav::{NavConfig, NavEnv, Scene, World};
pub use pendulum::{Pendulum, PendulumConfig};
pub use vec_env::VecEnv;
