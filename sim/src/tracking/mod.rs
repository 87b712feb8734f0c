//! The trajectory-tracking simulator and controllers of the paper's §4 and §6
//! (docs/paper.md §9): a planar under-actuated robot (surge, sway, yaw) driven by a
//! longitudinal force and a yaw torque under external disturbance, chasing a
//! reference trajectory with LOS guidance.
//!
//! - [`dynamics`]: the 3-DOF model and its RK4 integrator.
//! - [`disturbance`]: constant + sinusoidal + Gauss–Markov disturbance.
//! - [`trajectory`]: circle, line, figure-eight references.
//! - [`los`]: line-of-sight guidance (the errors of eq. 36).
//! - [`reward`]: eqs. 38–40.
//! - [`tracking_env`]: [`TrackingEnv`], the [`crate::Env`] TD3 trains on.
//! - [`wheels`]: wheel speeds for Figs. 16–17.
//! - [`controller`], [`pd`], [`cascade`], [`kanayama`]: the controller interface,
//!   the PD on the LOS errors, the paper's kinematic + dynamic PD cascade (Kanayama's
//!   kinematic law feeding a wheel-speed PD) and Kanayama's law with a model-based
//!   inner loop.
//! - [`mod@evaluate`]: runs a controller and measures its tracking errors;
//!   [`mod@vibration`]: its wheel-speed vibration.

pub mod cascade;
pub mod config;
pub mod controller;
pub mod disturbance;
pub mod dynamics;
pub mod error;
pub mod evaluate;
pub mod kanayama;
pub mod los;
pub mod pd;
pub mod reward;
pub mod tracking_env;
pub mod trajectory;
pub mod vibration;
pub mod wheels;

pub use cascade::{CascadeController, CascadeGains};
pub use config::{StartConfig, TrackingConfig};
pub use controller::{Reference, TrackingController};
pub use disturbance::{Disturbance, DisturbanceFrame};
pub use dynamics::{RobotParams, RobotState};
pub use error::TrackingError;
pub use evaluate::{
    EvalOptions, Evaluation, TrackingErrors, TrackingSample, evaluate, summarize, summarize_whole_run, to_csv,
};
pub use kanayama::{KanayamaController, KanayamaGains};
pub use los::{Guidance, LosConfig};
pub use pd::{PdController, PdGains};
pub use reward::RewardConfig;
pub use tracking_env::TrackingEnv;
pub use trajectory::{Trajectory, TrajectoryPoint};
pub use vibration::{Vibration, vibration};
pub use wheels::WheelGeometry;
