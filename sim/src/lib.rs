//! roam's simulators.
//!
//! Everything here is pure computation: no async, no sockets, and no file access
//! except the explicit scene/map loaders. Every environment implements [`Env`]
//! (Gymnasium semantics), so the learning core (`roam-rl`) and the actor role
//! treat Pendulum, the lidar navigation world and the trajectory-tracking robot
//! alike.

pub mod env;
pub mod pendulum;
pub mod tracking;

pub use env::{BoxSpace, Env, Outcome, Step};
pub use pendulum::{Pendulum, PendulumConfig};
