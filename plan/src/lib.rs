//! roam's global planner (docs/paper.md §8): a probabilistic roadmap whose edges are
//! judged by the learned critic (eq. 27), followed hop by hop with the local RL
//! policy; and state-space reduction (docs/paper.md §4): NMF of laser scans and POMDP
//! belief-space compression (pruning, eqs. 14–17, the error bound eq. 18, VDC-NMF).
//!
//! The learning core (`roam-rl`) is not a dependency of the algorithms here: the
//! planner is generic over the two small traits of [`policy`] ([`LocalPolicy`],
//! [`ActionValue`]) so a trained TD3 actor/critic, or the hand-written controllers
//! of [`policy`], plug in alike.

pub mod dense;
pub mod error;
pub mod experiment;
pub mod navigator;
pub mod nmf;
pub mod policy;
pub mod pomdp;
pub mod prm;
pub mod render;
pub mod scan_reduction;
pub mod search;

pub use error::PlanError;
pub use navigator::{HopReport, NavReport, Navigator, NavigatorConfig};
pub use policy::{ActionValue, ClearanceCritic, GoToGoal, LocalPolicy, ObsTransform};
pub use prm::{
    EdgeValidity, HeadingSampling, PrmConfig, Roadmap, StraightLineCheck, ValueLinkage, ValueLinkageConfig,
};
