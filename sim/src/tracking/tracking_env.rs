//! The trajectory-tracking environment of the paper's §4 (docs/paper.md §9): the
//! [`dynamics`](super::dynamics) robot under [`disturbance`](super::disturbance)
//! chases a [`Trajectory`](super::Trajectory) with LOS guidance, as an [`Env`] for TD3.
//!
//! - Action (eq. 37): `[F_u, F_r]` normalised to `[−1, 1]²`, scaled by the
//!   saturation limits `max_force`, `max_torque` (NaN counts as 0).
//! - Observation (eq. 36), 10 × f32, each clipped to the observation space:
//!
//! | i | quantity | normalisation | bound |
//! |---|---|---|---|
//! | 0 | `x_e` along-track error (path frame, reference − robot) | `/ position_scale` | ±10 |
//! | 1 | `y_e` cross-track error | `/ position_scale` | ±10 |
//! | 2 | `ψ` heading, wrapped to (−π, π] | `/ π` | ±1 |
//! | 3 | `ψ_e` LOS heading error | `/ π` | ±1 |
//! | 4 | `u` surge speed | `/ (max_force / d_u)` (top speed) | ±3 |
//! | 5 | `v` sway speed | same | ±3 |
//! | 6 | `r` yaw rate | `/ (max_torque / d_r)` (top yaw rate) | ±3 |
//! | 7 | `u_e` speed error | `/ (max_force / d_u)` | ±3 |
//! | 8 | `τ_u(t−1)` previous normalised `F_u` | — | ±1 |
//! | 9 | `τ_r(t−1)` previous normalised `F_r` | — | ±1 |
//!
//! - Reward: eqs. 38–40 ([`super::reward`]), from the errors after the step.
//! - Episode: truncated after `episode_time`; terminated (a failure, reported as
//!   `Outcome::Collision`, the tracking analogue of hitting something) when the
//!   position error exceeds `max_position_error`.
//! - Determinism: the start noise and the random disturbance come from one
//!   ChaCha8 stream; the same seed gives a bit-identical episode.

use super::config::TrackingConfig;
use super::controller::Reference;
use super::disturbance::{DisturbanceFrame, RandomDisturbance};
use super::dynamics::{RobotState, integrate};
use super::error::TrackingError;
use super::los::guidance;
use super::reward::ControlWindow;
use super::trajectory::wrap_angle;
use crate::env::{BoxSpace, Env, Outcome, Step, reseed, unit_action};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

/// Observation dimension (eq. 36).
pub const OBS_DIM: usize = 10;
/// Action dimension (eq. 37).
pub const ACT_DIM: usize = 2;
pub(crate) const OBS_BOUND: [f32; OBS_DIM] = [10.0, 10.0, 1.0, 1.0, 3.0, 3.0, 3.0, 3.0, 1.0, 1.0];

/// Writes the eq. 36 observation for `state`, `reference` and the previous
/// normalised action into `obs` (a TD3 tracking controller builds its input with
/// this, so it sees exactly what it was trained on).
pub fn write_observation(
    cfg: &TrackingConfig,
    state: &RobotState,
    reference: &Reference,
    prev_action: [f64; 2],
    obs: &mut [f32],
) {
    let g = &reference.guidance;
    let speed_scale = cfg.robot.top_speed();
    let raw = [
        g.along_track / cfg.position_scale,
        g.cross_track / cfg.position_scale,
        wrap_angle(state.psi) / PI,
        g.heading_error / PI,
        state.u / speed_scale,
        state.v / speed_scale,
        state.r / cfg.robot.top_yaw_rate(),
        g.speed_error / speed_scale,
        prev_action[0],
        prev_action[1],
    ];
    for i in 0..OBS_DIM {
        obs[i] = (raw[i] as f32).clamp(-OBS_BOUND[i], OBS_BOUND[i]);
    }
}

/// The trajectory-tracking environment.
pub struct TrackingEnv {
    cfg: TrackingConfig,
    state: RobotState,
    reference: Reference,
    t: f64,
    steps: u64,
    max_steps: u64,
    prev_action: [f64; 2],
    window: ControlWindow,
    random: RandomDisturbance,
    rng: ChaCha8Rng,
    obs_space: BoxSpace,
    act_space: BoxSpace,
}

impl TrackingEnv {
    pub fn new(cfg: TrackingConfig) -> Result<Self, TrackingError> {
        cfg.validate()?;
        let obs_space = BoxSpace { low: OBS_BOUND.iter().map(|b| -b).collect(), high: OBS_BOUND.to_vec() };
        let mut env = Self {
            window: ControlWindow::new(cfg.reward.window),
            max_steps: cfg.max_steps(),
            state: RobotState::default(),
            reference: Reference::default(),
            t: 0.0,
            steps: 0,
            prev_action: [0.0; 2],
            random: RandomDisturbance::default(),
            rng: ChaCha8Rng::seed_from_u64(0),
            obs_space,
            act_space: BoxSpace::uniform(ACT_DIM, -1.0, 1.0),
            cfg,
        };
        let mut obs = [0f32; OBS_DIM];
        env.reset(Some(0), &mut obs);
        Ok(env)
    }

    pub fn config(&self) -> &TrackingConfig {
        &self.cfg
    }

    /// The robot's state now.
    pub fn state(&self) -> &RobotState {
        &self.state
    }

    /// The reference and guidance now (what a [`super::TrackingController`] gets).
    pub fn reference(&self) -> &Reference {
        &self.reference
    }

    /// Simulated time since the episode start \[s\].
    pub fn time(&self) -> f64 {
        self.t
    }

    /// The previous normalised action `[τ_u, τ_r]` (zero at the episode start).
    pub fn prev_action(&self) -> [f64; 2] {
        self.prev_action
    }

    /// The current body-frame disturbance `[w_u, w_v, w_r]` (for plots and tests).
    pub fn disturbance_now(&self) -> [f64; 3] {
        self.cfg.disturbance.body_force(self.t, self.state.psi, &self.random.value)
    }

    fn update_reference(&mut self) {
        let point = self.cfg.trajectory.at(self.t);
        self.reference = Reference { point, guidance: guidance(&self.cfg.guidance, &self.state, &point) };
    }
}

impl Env for TrackingEnv {
    fn observation_space(&self) -> &BoxSpace {
        &self.obs_space
    }

    fn action_space(&self) -> &BoxSpace {
        &self.act_space
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) {
        reseed(&mut self.rng, seed);
        let st = &self.cfg.start;
        let noise = |rng: &mut ChaCha8Rng, a: f64| if a > 0.0 { rng.random_range(-a..=a) } else { 0.0 };
        let along = st.along + noise(&mut self.rng, st.position_noise);
        let cross = st.cross + noise(&mut self.rng, st.position_noise);
        let heading = st.heading + noise(&mut self.rng, st.heading_noise);
        let p = self.cfg.trajectory.at(0.0);
        let (s, c) = p.heading.sin_cos();
        self.state = RobotState {
            x: p.x + along * c - cross * s,
            y: p.y + along * s + cross * c,
            psi: p.heading + heading,
            u: st.speed,
            v: 0.0,
            r: 0.0,
        };
        self.random.reset(&self.cfg.disturbance, &mut self.rng);
        self.t = 0.0;
        self.steps = 0;
        self.prev_action = [0.0; 2];
        self.window.clear();
        self.update_reference();
        write_observation(&self.cfg, &self.state, &self.reference, self.prev_action, obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Step {
        let a: [f64; 2] = std::array::from_fn(|i| unit_action(action[i]));
        let cfg = &self.cfg;
        let (dist, random) = (&cfg.disturbance, self.random.value);
        self.state = integrate(
            &cfg.robot,
            &self.state,
            a[0] * cfg.robot.max_force,
            a[1] * cfg.robot.max_torque,
            self.t,
            cfg.control_period,
            cfg.substeps,
            dist.frame == DisturbanceFrame::World,
            |t| dist.force_at(t, &random),
        );
        self.random.advance(&self.cfg.disturbance, self.cfg.control_period, &mut self.rng);
        self.steps += 1;
        self.t = self.steps as f64 * self.cfg.control_period;
        self.update_reference();
        self.window.push(a);
        self.prev_action = a;

        let g = &self.reference.guidance;
        let [sigma_u, sigma_r] = self.window.std();
        let reward = self.cfg.reward.reward(
            g.speed_error,
            g.heading_error,
            g.along_track,
            g.cross_track,
            sigma_u,
            sigma_r,
        );
        let position_error = g.along_track.hypot(g.cross_track);
        // A NaN state (cannot happen with finite inputs, but never trust it) also fails.
        let terminated = position_error.is_nan() || position_error > self.cfg.max_position_error;
        let truncated = !terminated && self.steps >= self.max_steps;
        write_observation(&self.cfg, &self.state, &self.reference, self.prev_action, obs);
        Step {
            reward: reward as f32,
            terminated,
            truncated,
            outcome: if terminated {
                Outcome::Collision
            } else if truncated {
                Outcome::Timeout
            } else {
                Outcome::Running
            },
        }
    }
}
