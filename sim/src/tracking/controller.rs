//! The one interface every tracking controller implements — the classical ones
//! here (PD, the PD cascade, Kanayama) and the TD3 policy (frozen or learning online) — so that all are measured on the
//! same robot, reference and disturbance by [`super::evaluate()`].

use super::dynamics::RobotState;
use super::los::Guidance;
use super::trajectory::TrajectoryPoint;

/// What a controller sees of the task at one instant: the reference point of the
/// trajectory and the LOS guidance computed from it and the robot's state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reference {
    pub point: TrajectoryPoint,
    pub guidance: Guidance,
}

/// A tracking controller.
pub trait TrackingController {
    /// Clears internal memory (integrators, previous errors) before an episode.
    fn reset(&mut self) {}

    /// The control for the next period `dt` \[s\]: the normalised action
    /// `[F_u / max_force, F_r / max_torque] ∈ [−1, 1]²`, the same space as
    /// [`super::TrackingEnv`]'s action.
    fn control(&mut self, state: &RobotState, reference: &Reference, dt: f64) -> [f32; 2];

    /// What the step that applied the last `control` output earned: its eq. 40
    /// reward and whether it ended the episode in failure. [`super::evaluate()`]
    /// calls it after every step; a controller that learns online (TD3 with updates
    /// continuing) completes its transition with it, the others ignore it.
    fn feedback(&mut self, _reward: f32, _terminated: bool) {}
}
