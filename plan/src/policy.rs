//! The two interfaces the global planner needs from the learning core, and
//! hand-written stand-ins for them.
//!
//! * [`LocalPolicy`] — the local planner `π(s)` (a TD3/DDPG actor once `roam-rl`
//!   lands): used for every hop of [`crate::navigator`] and for `a_qi = π(s_qi)` in
//!   eq. 27.
//! * [`ActionValue`] — the critic `Q(s, a)` (eq. 26), averaged by eq. 27.
//! * [`ObsTransform`] — an optional map from NavEnv's raw observation to the
//!   network input (the rl crate's laser min-pool reducer, or [`crate::nmf`]).
//!
//! Batched variants take `m` observations row-major (`m · obs_dim` floats); the
//! defaults loop over the rows, a network implementation overrides them to run
//! one batched forward pass (eq. 27 evaluates `m` headings at once).
//!
//! The stand-ins read NavEnv's observation layout `[L₀ … L_{N−1}, ρ, θ, v_l, v_a]`
//! (ranges normalised by the lidar's max range): [`GoToGoal`] turns towards the
//! goal and drives; [`ClearanceCritic`] is an analytic "Q" — high when the goal is
//! near and the straight corridor to it is free in the scan, low when an obstacle
//! blocks the corridor, decreasing with distance and with obstacle proximity.
//! Their trigonometry goes through `libm` (as the simulator's does), so results —
//! and the committed roadmap picture — are the same on every platform.

use roam_sim::nav::geometry::wrap_angle;

/// A local planner `a = π(s)`.
pub trait LocalPolicy {
    /// Writes the action for `obs` into `action`.
    fn act(&mut self, obs: &[f32], action: &mut [f32]);

    /// `m` observations row-major (`obs.len() = m · obs_dim`) → `m` actions
    /// row-major (`actions.len() = m · act_dim`).
    fn act_batch(&mut self, obs: &[f32], obs_dim: usize, actions: &mut [f32]) {
        let m = obs.len() / obs_dim.max(1);
        if m == 0 {
            return;
        }
        let act_dim = actions.len() / m;
        for (o, a) in obs.chunks_exact(obs_dim).zip(actions.chunks_exact_mut(act_dim)) {
            self.act(o, a);
        }
    }
}

/// A critic `Q(s, a)`.
pub trait ActionValue {
    fn q(&mut self, obs: &[f32], action: &[f32]) -> f32;

    /// `out[i] = Q(obs_i, action_i)` for `m = out.len()` row-major pairs.
    fn q_batch(&mut self, obs: &[f32], obs_dim: usize, actions: &[f32], act_dim: usize, out: &mut [f32]) {
        for (i, q) in out.iter_mut().enumerate() {
            *q = self.q(&obs[i * obs_dim..(i + 1) * obs_dim], &actions[i * act_dim..(i + 1) * act_dim]);
        }
    }
}

impl<T: LocalPolicy + ?Sized> LocalPolicy for &mut T {
    fn act(&mut self, obs: &[f32], action: &mut [f32]) {
        (**self).act(obs, action)
    }
    fn act_batch(&mut self, obs: &[f32], obs_dim: usize, actions: &mut [f32]) {
        (**self).act_batch(obs, obs_dim, actions)
    }
}

impl<T: ActionValue + ?Sized> ActionValue for &mut T {
    fn q(&mut self, obs: &[f32], action: &[f32]) -> f32 {
        (**self).q(obs, action)
    }
    fn q_batch(&mut self, obs: &[f32], obs_dim: usize, actions: &[f32], act_dim: usize, out: &mut [f32]) {
        (**self).q_batch(obs, obs_dim, actions, act_dim, out)
    }
}

/// Maps a raw NavEnv observation to the network input (e.g. the laser
/// reduction). `out_dim` is the length of the output slice it writes.
pub struct ObsTransform {
    out_dim: usize,
    f: TransformFn,
}

type TransformFn = Box<dyn FnMut(&[f32], &mut [f32]) + Send>;

impl ObsTransform {
    pub fn new(out_dim: usize, f: impl FnMut(&[f32], &mut [f32]) + Send + 'static) -> Self {
        Self { out_dim, f: Box::new(f) }
    }
    pub fn out_dim(&self) -> usize {
        self.out_dim
    }
    pub fn apply(&mut self, raw: &[f32], out: &mut [f32]) {
        (self.f)(raw, out)
    }
}

impl std::fmt::Debug for ObsTransform {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "ObsTransform {{ out_dim: {} }}", self.out_dim)
    }
}

/// A go-to-goal controller on NavEnv's observation: turn in place while the goal
/// bearing exceeds `turn_in_place` rad, otherwise drive at `speed·cos θ` while
/// steering `gain·θ` (actions in `[−1, 1]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoToGoal {
    pub gain: f32,
    pub speed: f32,
    pub turn_in_place: f32,
}

impl Default for GoToGoal {
    fn default() -> Self {
        Self { gain: 1.5, speed: 0.8, turn_in_place: 0.35 }
    }
}

impl LocalPolicy for GoToGoal {
    fn act(&mut self, obs: &[f32], action: &mut [f32]) {
        let n = obs.len() - 4;
        let theta = obs[n + 1];
        action[1] = (self.gain * theta).clamp(-1.0, 1.0);
        action[0] = if theta.abs() > self.turn_in_place { 0.0 } else { self.speed * libm::cosf(theta) };
    }
}

/// An analytic stand-in for a trained critic on NavEnv's observation.
///
/// The corridor of half-width `robot_radius + margin` from the robot to the goal
/// is checked against the scan's points (beam `i` at `beam_angles[i]` in the robot
/// frame, range `L_i·max_range`). Blocked → `failure`. Free →
/// `success·γ^n − proximity_weight·max(0, 1 − c/safe_distance)`, where `n` is the
/// steps needed to turn (`|θ|/ω_max/dt`) and drive (`ρ/v_max/dt`) and `c` is the
/// smallest clearance of a scan point beside the corridor. The action enters
/// through a small penalty `action_weight·(a₁ − clamp(1.5θ))²` for steering away
/// from the goal, so `Q(s, ·)` depends on `a` as a critic does.
#[derive(Debug, Clone, PartialEq)]
pub struct ClearanceCritic {
    pub beam_angles: Vec<f64>,
    pub max_range: f64,
    pub robot_radius: f64,
    pub margin: f64,
    pub safe_distance: f64,
    pub gamma: f64,
    pub v_max: f64,
    pub w_max: f64,
    pub dt: f64,
    pub success: f64,
    pub failure: f64,
    pub proximity_weight: f64,
    pub action_weight: f64,
}

impl ClearanceCritic {
    /// Reads beam geometry, speeds and rewards from a NavEnv. Stand-in constants:
    /// `margin` 0.1 m (with 0.05 m, 2 of 116 hops on the Scene 2 experiment
    /// grazed an obstacle: the go-to-goal controller strays a few cm from the
    /// segment), `safe_distance` 0.3 m, γ 0.99, proximity weight 20, action weight 5.
    pub fn for_env(env: &roam_sim::NavEnv) -> Self {
        let cfg = env.config();
        let lidar = env.lidar();
        Self {
            beam_angles: (0..lidar.beams()).map(|i| lidar.beam_angle(i)).collect(),
            max_range: cfg.max_range,
            robot_radius: cfg.robot_radius,
            margin: 0.1,
            safe_distance: 0.3,
            gamma: 0.99,
            v_max: cfg.max_linear_velocity,
            w_max: cfg.max_angular_velocity,
            dt: cfg.dt,
            success: cfg.reward_success,
            failure: cfg.reward_failure,
            proximity_weight: 20.0,
            action_weight: 5.0,
        }
    }
}

impl ActionValue for ClearanceCritic {
    fn q(&mut self, obs: &[f32], action: &[f32]) -> f32 {
        let n = self.beam_angles.len();
        let rho = obs[n] as f64;
        let theta = obs[n + 1] as f64;
        let half = self.robot_radius + self.margin;
        let mut clearance = f64::INFINITY;
        for (l, phi) in obs[..n].iter().zip(&self.beam_angles) {
            let r = *l as f64 * self.max_range;
            if r >= self.max_range * 0.999 {
                continue; // no return: nothing seen along this beam
            }
            let d = wrap_angle(phi - theta);
            let (along, lateral) = (r * libm::cos(d), (r * libm::sin(d)).abs());
            // Points past the goal (plus the robot's own radius) do not block it.
            if along <= 0.0 || along >= rho + self.robot_radius {
                continue;
            }
            if lateral < half {
                return self.failure as f32;
            }
            clearance = clearance.min(lateral - half);
        }
        let steps = theta.abs() / self.w_max / self.dt + rho / self.v_max / self.dt;
        let prox = (1.0 - clearance / self.safe_distance).max(0.0);
        let steer = (action[1] as f64 - (1.5 * theta).clamp(-1.0, 1.0)).powi(2);
        (self.success * libm::pow(self.gamma, steps)
            - self.proximity_weight * prox
            - self.action_weight * steer) as f32
    }
}
