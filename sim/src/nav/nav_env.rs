//! The local-planning MDP of docs/paper.md §2 as an [`Env`]: a differential-drive robot
//! with a lidar drives to a goal in a scene.
//!
//! * **Episode.** `reset` samples a start pose (uniform heading) and a goal, both
//!   in free space with clearance (`start_clearance`, `goal_clearance` beyond the
//!   robot radius) and at a start–goal distance in
//!   `[min_goal_distance, max_goal_distance]`. The episode ends with *success*
//!   when the robot centre is within `goal_radius` of the goal, with *failure*
//!   when the robot disc touches an obstacle (checked first: touching an obstacle
//!   on the goal is a failure), and ends with a *timeout* after `max_steps` steps:
//!   truncated (bootstraps) or, with `timeout = "fail"`, a terminal failure (`R_f`).
//! * **Action** `[a₀, a₁] ∈ [−1, 1]²` (clipped; NaN counts as 0): the targets
//!   `v_l' = a₀·max_linear_velocity` (negative = backwards) and
//!   `v_a' = a₁·max_angular_velocity` (positive = counter-clockwise), reached
//!   under the acceleration limits (see `diff_drive`).
//! * **Observation** (`beams + 4` values, 64 for 60 beams):
//!   `[L₀/max_range, …, L_{N−1}/max_range, ρ, θ, v_l, v_a]` — ranges normalised to
//!   `(0, 1]`, goal distance `ρ` in metres, goal bearing `θ ∈ (−π, π]` relative to
//!   the heading (CCW positive), current linear (m/s) and angular (rad/s) velocity.
//! * **Reward** eq. 19 (see `reward`).
//! * **Determinism.** All randomness comes from one ChaCha8 stream seeded by
//!   `reset(Some(seed))`, and every computation is sequential `f64` (no threads,
//!   no hash-map order, no FMA contraction) with trigonometry from the pure-Rust
//!   `libm` crate rather than the platform's C library, so the same seed and
//!   actions give a bit-identical episode on every run and every platform (range
//!   noise, when enabled, draws through `rand_distr`, whose Gaussian uses the
//!   platform's `exp`/`ln`).

use super::diff_drive::{DiffDrive, DiffDriveConfig, RobotState};
use super::geometry::{Vec2, atan2, wrap_angle};
use super::lidar::{Lidar, LidarConfig};
use super::render::{SvgOverlay, render_svg};
use super::reward::{RewardConfig, StepEvent, TimeoutMode, reward};
use super::scene::Scene;
use super::world::World;
use crate::env::{BoxSpace, Env, Outcome, Step, reseed, unit_action};
use crate::error::SimError;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::path::PathBuf;

/// Every parameter of the navigation env. Deserialises from a TOML `[env]`
/// section; missing keys take the defaults below, unknown keys are errors.
///
/// Defaults: the paper's where it gives a value (docs/paper.md §2, §11:
/// 6° beams over 360° → 64-D state, reward eq. 19); otherwise roam's choices,
/// sized for the 8 m × 8 m scenes: radius 0.2 m, period 0.1 s, a TurtleBot-class lidar (0.12–3.5 m), 0.5 m/s
/// and 2 rad/s top speeds, 300 steps (30 s, enough for the longest start–goal
/// distance with detours). Reward: `R_s = 100`, `R_f = −100`, `R_m = −0.1`. With
/// `R_m = −0.1` a step costs 0.1 per metre still to go, so a typical 3 m episode
/// of ~80 steps pays ≈ −12 against +100 for arriving, while the discounted cost of
/// loitering until the timeout (γ = 0.99, ρ ≈ 4 m: ≈ −38) stays smaller than a
/// collision (−100), so crashing early is never the cheaper way out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NavConfig {
    /// Built-in scene: 1, 2, 3 or 4 (used when neither `scene_file` nor `map` is set). Default: `2`.
    pub scene: u32,
    /// A scene TOML file to load instead of a built-in scene. Default: `none`.
    pub scene_file: Option<PathBuf>,
    /// A ROS `map.yaml` to use as the world instead of a scene. Default: `none`.
    pub map: Option<PathBuf>,
    /// Robot disc radius (m). Default: `0.2`.
    pub robot_radius: f64,
    /// Control period (s). Default: `0.1`.
    pub dt: f64,
    /// Exact-arc sub-steps per control period (acceleration applied per sub-step). Default: `1`.
    pub substeps: u32,
    /// `V_max_l` (m/s): action 1.0 asks for this linear speed. Default: `0.5`.
    pub max_linear_velocity: f64,
    /// `V_max_a` (rad/s): action 1.0 asks for this angular speed. Default: `2.0`.
    pub max_angular_velocity: f64,
    /// Linear acceleration limit (m/s²). Default: `1.0`.
    pub max_linear_acceleration: f64,
    /// Angular acceleration limit (rad/s²). Default: `4.0`.
    pub max_angular_acceleration: f64,
    /// Lidar beams over the field of view. Default: `60`.
    pub beams: usize,
    /// Lidar field of view (degrees), in (0, 360]. Default: `360.0`.
    pub fov_deg: f64,
    /// Lidar minimum range (m); closer readings are raised to it. Default: `0.12`.
    pub min_range: f64,
    /// Lidar maximum range (m); observations are ranges divided by it. Default: `3.5`.
    pub max_range: f64,
    /// Standard deviation of Gaussian range noise (m); 0 = exact. Default: `0.0`.
    pub range_noise_std: f64,
    /// Success when the robot centre is this close to the goal (m). Default: `0.3`.
    pub goal_radius: f64,
    /// Free space required around the start, beyond the robot radius (m). Default: `0.2`.
    pub start_clearance: f64,
    /// Free space required around the goal, beyond the robot radius (m). Default: `0.2`.
    pub goal_clearance: f64,
    /// Smallest sampled start–goal distance (m). Default: `1.5`.
    pub min_goal_distance: f64,
    /// Largest sampled start–goal distance (m). Default: `6.0`.
    pub max_goal_distance: f64,
    /// Steps before the episode ends with a timeout. Default: `300`.
    pub max_steps: u32,
    /// What a timeout is: `"truncate"` (not terminal, the value bootstraps from the
    /// last state; the step is an ordinary move) or `"fail"` (the paper's finite
    /// horizon, eq. 26: a failed navigation, terminal, rewarded `R_f`). Default: `"truncate"`.
    pub timeout: TimeoutMode,
    /// `R_s` of eq. 19. Default: `100.0`.
    pub reward_success: f64,
    /// `R_m` of eq. 19 (per metre of remaining distance, every move; negative). Default: `-0.1`.
    pub reward_move: f64,
    /// `R_f` of eq. 19. Default: `-100.0`.
    pub reward_failure: f64,
    /// Optional shaping (not in the paper): reward per metre of progress; 0 = off. Default: `0.0`.
    pub progress_weight: f64,
}

impl Default for NavConfig {
    fn default() -> Self {
        Self {
            scene: 2,
            scene_file: None,
            map: None,
            robot_radius: 0.2,
            dt: 0.1,
            substeps: 1,
            max_linear_velocity: 0.5,
            max_angular_velocity: 2.0,
            max_linear_acceleration: 1.0,
            max_angular_acceleration: 4.0,
            beams: 60,
            fov_deg: 360.0,
            min_range: 0.12,
            max_range: 3.5,
            range_noise_std: 0.0,
            goal_radius: 0.3,
            start_clearance: 0.2,
            goal_clearance: 0.2,
            min_goal_distance: 1.5,
            max_goal_distance: 6.0,
            max_steps: 300,
            timeout: TimeoutMode::Truncate,
            reward_success: 100.0,
            reward_move: -0.1,
            reward_failure: -100.0,
            progress_weight: 0.0,
        }
    }
}

impl NavConfig {
    /// Parses a TOML `[env]` table body (unknown keys are errors).
    pub fn from_toml_str(text: &str) -> Result<NavConfig, SimError> {
        let cfg: NavConfig = toml::from_str(text).map_err(|e| SimError::Format {
            path: PathBuf::from("<env config>"),
            key: "env".into(),
            message: e.message().to_string(),
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Checks every value; the error names the key, the value and the allowed range.
    pub fn validate(&self) -> Result<(), SimError> {
        fn check(ok: bool, key: &str, value: impl std::fmt::Display, allowed: &str) -> Result<(), SimError> {
            if ok { Ok(()) } else { Err(SimError::config(key, value, allowed)) }
        }
        let pos = |key: &str, v: f64, max: f64| {
            check(v.is_finite() && v > 0.0 && v <= max, key, v, &format!("(0, {max}]"))
        };
        let nonneg = |key: &str, v: f64, max: f64| {
            check(v.is_finite() && (0.0..=max).contains(&v), key, v, &format!("[0, {max}]"))
        };
        check((1..=4).contains(&self.scene), "scene", self.scene, "1, 2, 3 or 4")?;
        pos("robot_radius", self.robot_radius, 10.0)?;
        pos("dt", self.dt, 10.0)?;
        check((1..=1000).contains(&self.substeps), "substeps", self.substeps, "1 ..= 1000")?;
        pos("max_linear_velocity", self.max_linear_velocity, 100.0)?;
        pos("max_angular_velocity", self.max_angular_velocity, 100.0)?;
        pos("max_linear_acceleration", self.max_linear_acceleration, 1e6)?;
        pos("max_angular_acceleration", self.max_angular_acceleration, 1e6)?;
        check((1..=4096).contains(&self.beams), "beams", self.beams, "1 ..= 4096")?;
        pos("fov_deg", self.fov_deg, 360.0)?;
        pos("max_range", self.max_range, 1000.0)?;
        check(
            self.min_range.is_finite() && self.min_range >= 0.0 && self.min_range < self.max_range,
            "min_range",
            self.min_range,
            &format!("[0, max_range = {})", self.max_range),
        )?;
        nonneg("range_noise_std", self.range_noise_std, 100.0)?;
        pos("goal_radius", self.goal_radius, 100.0)?;
        nonneg("start_clearance", self.start_clearance, 100.0)?;
        nonneg("goal_clearance", self.goal_clearance, 100.0)?;
        nonneg("min_goal_distance", self.min_goal_distance, 1e4)?;
        check(
            self.max_goal_distance.is_finite() && self.max_goal_distance >= self.min_goal_distance,
            "max_goal_distance",
            self.max_goal_distance,
            &format!("[min_goal_distance = {}, ∞)", self.min_goal_distance),
        )?;
        check(
            self.max_goal_distance > self.goal_radius,
            "max_goal_distance",
            self.max_goal_distance,
            "> goal_radius",
        )?;
        check(self.max_steps >= 1, "max_steps", self.max_steps, "≥ 1")?;
        for (key, v) in [
            ("reward_success", self.reward_success),
            ("reward_move", self.reward_move),
            ("reward_failure", self.reward_failure),
            ("progress_weight", self.progress_weight),
        ] {
            check(v.is_finite(), key, v, "a finite number")?;
        }
        Ok(())
    }

    /// Loads the world this configuration names (a map, a scene file, or a
    /// built-in scene, in that order of precedence).
    pub fn load_scene(&self) -> Result<Scene, SimError> {
        if let Some(m) = &self.map {
            Scene::from_ros_map(m)
        } else if let Some(f) = &self.scene_file {
            Scene::load(f)
        } else {
            Scene::builtin(self.scene)
        }
    }

    /// Observation dimension: beams + ρ, θ, v_l, v_a.
    pub fn obs_dim(&self) -> usize {
        self.beams + 4
    }

    fn lidar_config(&self) -> LidarConfig {
        LidarConfig {
            beams: self.beams,
            fov: self.fov_deg.to_radians(),
            min_range: self.min_range,
            max_range: self.max_range,
            noise_std: self.range_noise_std,
        }
    }

    fn drive_config(&self) -> DiffDriveConfig {
        DiffDriveConfig {
            radius: self.robot_radius,
            dt: self.dt,
            substeps: self.substeps,
            max_linear_velocity: self.max_linear_velocity,
            max_angular_velocity: self.max_angular_velocity,
            max_linear_acceleration: self.max_linear_acceleration,
            max_angular_acceleration: self.max_angular_acceleration,
        }
    }

    fn reward_config(&self) -> RewardConfig {
        RewardConfig {
            success: self.reward_success,
            move_penalty: self.reward_move,
            failure: self.reward_failure,
            progress_weight: self.progress_weight,
        }
    }
}

/// Rejection-sampling budget of one reset.
const SAMPLE_ATTEMPTS: u32 = 20_000;
/// Goal draws per accepted start.
const GOAL_ATTEMPTS: u32 = 64;

/// The navigation environment.
#[derive(Debug, Clone)]
pub struct NavEnv {
    cfg: NavConfig,
    reward_cfg: RewardConfig,
    scene_name: String,
    world: World,
    lidar: Lidar,
    robot: DiffDrive,
    goal: Vec2,
    steps: u32,
    prev_dist: f64,
    rng: ChaCha8Rng,
    obs_space: BoxSpace,
    act_space: BoxSpace,
    /// A valid (start, goal) found at construction, used if a reset's sampling
    /// budget ever runs out, so `reset` cannot fail.
    fallback: (RobotState, Vec2),
}

impl NavEnv {
    /// Validates `cfg`, loads the world it names and builds the env.
    pub fn new(cfg: NavConfig) -> Result<NavEnv, SimError> {
        cfg.validate()?;
        let scene = cfg.load_scene()?;
        NavEnv::with_scene(cfg, scene)
    }

    /// Builds the env in an already loaded scene (`cfg.scene*`/`map` are ignored).
    pub fn with_scene(cfg: NavConfig, scene: Scene) -> Result<NavEnv, SimError> {
        cfg.validate()?;
        let n = cfg.beams;
        let diag = {
            let (lo, hi) = scene.world.extent();
            (hi - lo).norm() as f32
        };
        let (vm, wm) = (cfg.max_linear_velocity as f32, cfg.max_angular_velocity as f32);
        let mut low = vec![0.0f32; n];
        let mut high = vec![1.0f32; n];
        low.extend_from_slice(&[0.0, -PI as f32, -vm, -wm]);
        high.extend_from_slice(&[diag.max(cfg.max_goal_distance as f32), PI as f32, vm, wm]);
        let mut env = NavEnv {
            reward_cfg: cfg.reward_config(),
            scene_name: scene.name,
            world: scene.world,
            lidar: Lidar::new(cfg.lidar_config()),
            robot: DiffDrive::new(cfg.drive_config()),
            goal: Vec2::default(),
            steps: 0,
            prev_dist: 0.0,
            rng: ChaCha8Rng::seed_from_u64(0),
            obs_space: BoxSpace { low, high },
            act_space: BoxSpace::uniform(2, -1.0, 1.0),
            fallback: (RobotState::default(), Vec2::default()),
            cfg,
        };
        let mut probe = ChaCha8Rng::seed_from_u64(0x5eed);
        env.fallback = env.sample_episode(&mut probe).ok_or_else(|| {
            SimError::Sampling(format!(
                "no start/goal pair in `{}` with start_clearance = {}, goal_clearance = {}, goal distance in \
                 [{}, {}] after {SAMPLE_ATTEMPTS} attempts; lower the clearances or widen the distance bounds",
                env.scene_name,
                env.cfg.start_clearance,
                env.cfg.goal_clearance,
                env.cfg.min_goal_distance,
                env.cfg.max_goal_distance
            ))
        })?;
        Ok(env)
    }

    pub fn config(&self) -> &NavConfig {
        &self.cfg
    }
    pub fn scene_name(&self) -> &str {
        &self.scene_name
    }
    pub fn world(&self) -> &World {
        &self.world
    }
    pub fn lidar(&self) -> &Lidar {
        &self.lidar
    }
    pub fn robot_state(&self) -> RobotState {
        self.robot.state()
    }
    pub fn goal(&self) -> Vec2 {
        self.goal
    }
    /// Steps taken in the current episode.
    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// Samples a start state (at rest) and goal; `None` when the budget runs out.
    fn sample_episode(&self, rng: &mut ChaCha8Rng) -> Option<(RobotState, Vec2)> {
        let (lo, hi) = self.world.extent();
        let r = self.cfg.robot_radius;
        let (rs, rg) = (r + self.cfg.start_clearance, r + self.cfg.goal_clearance);
        let (dmin, dmax) = (self.cfg.min_goal_distance, self.cfg.max_goal_distance);
        let uniform = |rng: &mut ChaCha8Rng, m: f64| -> Option<Vec2> {
            if hi.x - lo.x <= 2.0 * m || hi.y - lo.y <= 2.0 * m {
                return None;
            }
            Some(Vec2::new(rng.random_range(lo.x + m..hi.x - m), rng.random_range(lo.y + m..hi.y - m)))
        };
        for _ in 0..SAMPLE_ATTEMPTS / GOAL_ATTEMPTS {
            let start = uniform(rng, rs)?;
            if self.world.disc_collides(start, rs) {
                continue;
            }
            for _ in 0..GOAL_ATTEMPTS {
                let goal = uniform(rng, rg)?;
                let d = (goal - start).norm();
                if d >= dmin && d <= dmax && d > self.cfg.goal_radius && !self.world.disc_collides(goal, rg) {
                    let yaw = rng.random_range(-PI..PI);
                    return Some((RobotState { x: start.x, y: start.y, yaw, v: 0.0, w: 0.0 }, goal));
                }
            }
        }
        None
    }

    /// Starts an episode from a given state and goal (the global planner's hops
    /// use it). The random stream is left as it is.
    pub fn reset_to(&mut self, start: RobotState, goal: Vec2, obs: &mut [f32]) {
        self.world.set_time(0.0);
        self.robot.set_state(start);
        self.goal = goal;
        self.steps = 0;
        let s = self.robot.state();
        self.prev_dist = (goal - Vec2::new(s.x, s.y)).norm();
        self.observe(obs);
    }

    /// Writes the observation the robot would have in `state` with goal `goal`,
    /// at the world's current time, without changing the episode (the value
    /// linkage of eq. 27 probes states with it). No noise is added.
    pub fn observation_at(&mut self, state: RobotState, goal: Vec2, obs: &mut [f32]) {
        let mut probe = DiffDrive::new(self.cfg.drive_config());
        probe.set_state(state);
        let (c, s) = probe.heading_cs();
        let st = probe.state();
        self.lidar.scan(&self.world, Vec2::new(st.x, st.y), c, s);
        write_obs(&self.lidar, self.cfg.max_range, st, goal, obs);
    }

    /// The rays of the last scan as world segments (for pictures).
    pub fn lidar_rays(&self) -> Vec<(Vec2, Vec2)> {
        let st = self.robot.state();
        let (c, s) = self.robot.heading_cs();
        let p = Vec2::new(st.x, st.y);
        self.lidar
            .ranges()
            .iter()
            .enumerate()
            .map(|(i, r)| (p, p + self.lidar.beam_dir(i, c, s) * *r))
            .collect()
    }

    /// An SVG picture of the current state: world, robot, goal and lidar rays.
    pub fn render_svg(&self, title: Option<&str>, trajectory: &[Vec2]) -> String {
        let st = self.robot.state();
        let rays = self.lidar_rays();
        render_svg(
            &self.world,
            &SvgOverlay {
                title,
                robot: Some((Vec2::new(st.x, st.y), st.yaw, self.cfg.robot_radius)),
                goal: Some((self.goal, self.cfg.goal_radius)),
                rays: &rays,
                trajectory,
            },
        )
    }

    /// Scans and writes the observation of the current state.
    fn observe(&mut self, obs: &mut [f32]) {
        let st = self.robot.state();
        let (c, s) = self.robot.heading_cs();
        self.lidar.scan(&self.world, Vec2::new(st.x, st.y), c, s);
        self.lidar.apply_noise(&mut self.rng);
        write_obs(&self.lidar, self.cfg.max_range, st, self.goal, obs);
    }
}

/// `[L/max_range, ρ, θ, v_l, v_a]`.
fn write_obs(lidar: &Lidar, max_range: f64, st: RobotState, goal: Vec2, obs: &mut [f32]) {
    let ranges = lidar.ranges();
    let n = ranges.len();
    let inv = 1.0 / max_range;
    for (o, r) in obs[..n].iter_mut().zip(ranges) {
        *o = (r * inv) as f32;
    }
    let to_goal = goal - Vec2::new(st.x, st.y);
    obs[n] = to_goal.norm() as f32;
    obs[n + 1] = wrap_angle(atan2(to_goal.y, to_goal.x) - st.yaw) as f32;
    obs[n + 2] = st.v as f32;
    obs[n + 3] = st.w as f32;
}

impl Env for NavEnv {
    fn observation_space(&self) -> &BoxSpace {
        &self.obs_space
    }

    fn action_space(&self) -> &BoxSpace {
        &self.act_space
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) {
        reseed(&mut self.rng, seed);
        let mut rng = std::mem::replace(&mut self.rng, ChaCha8Rng::seed_from_u64(0));
        let (start, goal) = self.sample_episode(&mut rng).unwrap_or(self.fallback);
        self.rng = rng;
        self.reset_to(start, goal, obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Step {
        let act = |i: usize| unit_action(action.get(i).copied().unwrap_or(0.0));
        self.robot.step(act(0) * self.cfg.max_linear_velocity, act(1) * self.cfg.max_angular_velocity);
        self.steps += 1;
        if self.world.has_moving() {
            self.world.set_time(self.steps as f64 * self.cfg.dt);
        }
        let st = self.robot.state();
        let pos = Vec2::new(st.x, st.y);
        let dist = (self.goal - pos).norm();
        let (event, outcome) = if self.world.disc_collides(pos, self.cfg.robot_radius) {
            (StepEvent::Collision, Outcome::Collision)
        } else if dist <= self.cfg.goal_radius {
            (StepEvent::Success, Outcome::Success)
        } else if self.steps >= self.cfg.max_steps {
            (self.cfg.timeout.event(), Outcome::Timeout)
        } else {
            (StepEvent::Move, Outcome::Running)
        };
        let r = reward(&self.reward_cfg, event, dist, self.prev_dist);
        self.prev_dist = dist;
        self.observe(obs);
        Step {
            reward: r as f32,
            terminated: match outcome {
                Outcome::Success | Outcome::Collision => true,
                Outcome::Timeout => self.cfg.timeout == TimeoutMode::Fail,
                _ => false,
            },
            truncated: outcome == Outcome::Timeout && self.cfg.timeout == TimeoutMode::Truncate,
            outcome,
        }
    }
}
