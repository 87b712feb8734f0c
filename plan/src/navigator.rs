//! Following a roadmap path with the local RL planner (docs/paper.md §8, query phase):
//! "the movement between two neighbouring points on the path is considered as one
//! local planning". Each hop is one NavEnv episode started with
//! [`NavEnv::reset_to`] from the robot's current state (pose and velocities kept
//! from the previous hop) towards the next waypoint; it ends on success (within
//! the env's `goal_radius`), collision, or the hop timeout. The walk stops at the
//! first failed hop.

use crate::policy::{LocalPolicy, ObsTransform};
use roam_sim::nav::{NavEnv, RobotState, Vec2};
use roam_sim::{Env, Outcome};

/// Navigator parameters (TOML; defaults for missing keys, unknown keys are errors).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NavigatorConfig {
    /// Steps one hop may take before it counts as a timeout (also capped by the
    /// env's own `max_steps`). Default: `150` (15 s at 0.1 s: a 2.5 m hop with turns).
    pub hop_max_steps: u32,
    /// Keep the trajectory (robot centre after every step) in the report. Default: `true`.
    pub record_trajectory: bool,
}

impl Default for NavigatorConfig {
    fn default() -> Self {
        Self { hop_max_steps: 150, record_trajectory: true }
    }
}

/// What happened on one hop.
#[derive(Debug, Clone, PartialEq)]
pub struct HopReport {
    pub from: Vec2,
    pub to: Vec2,
    /// `Success`, `Collision` or `Timeout`.
    pub outcome: Outcome,
    pub steps: u32,
    /// Sum of eq. 19 rewards over the hop.
    pub reward: f64,
}

/// The whole walk.
#[derive(Debug, Clone, PartialEq)]
pub struct NavReport {
    pub hops: Vec<HopReport>,
    /// Every hop succeeded (the final goal was reached).
    pub reached_goal: bool,
    pub total_steps: u32,
    pub total_reward: f64,
    /// Robot centres, the start first.
    pub trajectory: Vec<Vec2>,
}

impl NavReport {
    /// Successful hops / hops attempted (0 when there were none).
    pub fn hop_success_rate(&self) -> f64 {
        if self.hops.is_empty() {
            return 0.0;
        }
        self.hops.iter().filter(|h| h.outcome == Outcome::Success).count() as f64 / self.hops.len() as f64
    }
}

/// Drives a local policy along waypoints.
pub struct Navigator<P> {
    policy: P,
    cfg: NavigatorConfig,
    transform: Option<ObsTransform>,
    raw: Vec<f32>,
    net: Vec<f32>,
    action: [f32; 2],
}

impl<P: LocalPolicy> Navigator<P> {
    pub fn new(policy: P, cfg: NavigatorConfig) -> Self {
        Self { policy, cfg, transform: None, raw: Vec::new(), net: Vec::new(), action: [0.0; 2] }
    }

    /// Applies `t` to every observation before the policy sees it.
    pub fn with_transform(mut self, t: ObsTransform) -> Self {
        self.net = vec![0.0; t.out_dim()];
        self.transform = Some(t);
        self
    }

    pub fn policy_mut(&mut self) -> &mut P {
        &mut self.policy
    }

    /// Walks from `start` through `waypoints[1..]` (`waypoints[0]` is where the
    /// robot stands; its position is taken from `start`).
    pub fn follow(&mut self, env: &mut NavEnv, start: RobotState, waypoints: &[Vec2]) -> NavReport {
        self.raw.resize(env.config().obs_dim(), 0.0);
        let mut state = start;
        let mut report = NavReport {
            hops: Vec::with_capacity(waypoints.len().saturating_sub(1)),
            reached_goal: true,
            total_steps: 0,
            total_reward: 0.0,
            trajectory: vec![Vec2::new(start.x, start.y)],
        };
        for &to in waypoints.iter().skip(1) {
            let hop = self.hop(env, state, to, &mut report.trajectory);
            state = env.robot_state();
            report.total_steps += hop.steps;
            report.total_reward += hop.reward;
            let ok = hop.outcome == Outcome::Success;
            report.hops.push(hop);
            if !ok {
                report.reached_goal = false;
                break;
            }
        }
        if !self.cfg.record_trajectory {
            report.trajectory.clear();
        }
        report
    }

    /// One local-planning episode `state → to`.
    fn hop(&mut self, env: &mut NavEnv, state: RobotState, to: Vec2, traj: &mut Vec<Vec2>) -> HopReport {
        let from = Vec2::new(state.x, state.y);
        env.reset_to(state, to, &mut self.raw);
        let mut reward = 0.0;
        let mut steps = 0;
        let outcome = loop {
            let obs: &[f32] = match &mut self.transform {
                Some(t) => {
                    t.apply(&self.raw, &mut self.net);
                    &self.net
                }
                None => &self.raw,
            };
            self.policy.act(obs, &mut self.action);
            let step = env.step(&self.action, &mut self.raw);
            steps += 1;
            reward += step.reward as f64;
            if self.cfg.record_trajectory {
                let s = env.robot_state();
                traj.push(Vec2::new(s.x, s.y));
            }
            if step.done() {
                break step.outcome;
            }
            if steps >= self.cfg.hop_max_steps {
                break Outcome::Timeout;
            }
        };
        HopReport { from, to, outcome, steps, reward }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::GoToGoal;
    use roam_sim::nav::{NavConfig, Scene};

    fn env() -> NavEnv {
        NavEnv::with_scene(NavConfig::default(), Scene::builtin(2).unwrap()).unwrap()
    }

    fn at(x: f64, y: f64, yaw: f64) -> RobotState {
        RobotState { x, y, yaw, v: 0.0, w: 0.0 }
    }

    #[test]
    fn go_to_goal_follows_open_waypoints() {
        let mut env = env();
        let mut nav = Navigator::new(GoToGoal::default(), NavigatorConfig::default());
        // An L through open space south and east of the obstacles.
        let wps = [Vec2::new(0.6, 0.6), Vec2::new(3.2, 0.6), Vec2::new(5.2, 0.8), Vec2::new(7.3, 1.0)];
        let r = nav.follow(&mut env, at(0.6, 0.6, 1.0), &wps);
        assert!(r.reached_goal, "{:?}", r.hops);
        assert_eq!(r.hops.len(), 3);
        assert_eq!(r.hop_success_rate(), 1.0);
        let end = *r.trajectory.last().unwrap();
        assert!((end - wps[3]).norm() <= env.config().goal_radius);
        assert_eq!(r.trajectory.len() as u32, r.total_steps + 1);
        assert_eq!(r.total_steps, r.hops.iter().map(|h| h.steps).sum::<u32>());
        // Hops begin where the last ended (the pose is kept).
        for w in r.hops.windows(2) {
            assert!((w[1].from - w[0].to).norm() <= env.config().goal_radius);
        }
    }

    #[test]
    fn a_hop_through_an_obstacle_fails_and_stops_the_walk() {
        let mut env = env();
        let mut nav = Navigator::new(GoToGoal::default(), NavigatorConfig::default());
        // Straight through the disc at (4, 4): the blind controller collides.
        let wps = [Vec2::new(2.8, 4.0), Vec2::new(5.2, 4.0), Vec2::new(6.0, 3.0)];
        let r = nav.follow(&mut env, at(2.8, 4.0, 0.0), &wps);
        assert!(!r.reached_goal);
        assert_eq!(r.hops.len(), 1);
        assert_eq!(r.hops[0].outcome, Outcome::Collision);
        assert_eq!(r.hop_success_rate(), 0.0);
    }

    #[test]
    fn a_hop_that_cannot_finish_times_out() {
        struct Still;
        impl LocalPolicy for Still {
            fn act(&mut self, _o: &[f32], a: &mut [f32]) {
                a.fill(0.0);
            }
        }
        let mut env = env();
        let mut nav = Navigator::new(Still, NavigatorConfig { hop_max_steps: 20, record_trajectory: false });
        let r = nav.follow(&mut env, at(1.0, 1.0, 0.0), &[Vec2::new(1.0, 1.0), Vec2::new(1.0, 0.5)]);
        assert_eq!(r.hops[0].outcome, Outcome::Timeout);
        assert_eq!(r.hops[0].steps, 20);
        assert!(r.trajectory.is_empty());
    }
}
