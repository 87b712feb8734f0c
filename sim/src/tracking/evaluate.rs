//! Runs one tracking controller on one tracking configuration (robot,
//! trajectory, disturbance, start) for a fixed time and measures its errors —
//! how PD, Kanayama and TD3 are compared and how the paper's Figs. 12–17 are drawn.
//!
//! A pure function: no files, no clock. The configuration's time limit is
//! replaced by `duration` and its failure bound is switched off, so every
//! controller is measured for the same `duration`, even one that wanders off.
//!
//! Sign convention: every error is reference − actual (`error_x = x_ref − x`,
//! wheel errors = reference wheel speed − actual). The path error is the signed
//! distance to the closest path point, positive to the left of the path (inside a
//! counter-clockwise circle), so on the circle it is the radius error `R − |p − c|`.

use super::config::TrackingConfig;
use super::controller::TrackingController;
use super::error::{TrackingError, non_negative, positive};
use super::tracking_env::{OBS_DIM, TrackingEnv};
use crate::env::Env;
use std::fmt::Write;

/// The most control periods one evaluation runs.
const MAX_EVAL_STEPS: f64 = 1e6;

/// How long to run and from when to measure.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalOptions {
    /// Simulated time \[s\].
    pub duration: f64,
    /// Errors are summarised over samples with `t ≥ convergence_time` \[s\].
    pub convergence_time: f64,
    /// Seed of the episode (start noise, random disturbance).
    pub seed: u64,
}

impl Default for EvalOptions {
    /// 60 s (2.4 laps of the default circle), measured over the last half.
    fn default() -> Self {
        Self { duration: 60.0, convergence_time: 30.0, seed: 0 }
    }
}

/// One instant of an evaluated episode. Sample 0 is the start (action and
/// reward 0); sample k > 0 is the state after step k, with the action applied
/// during that step and the reward it earned.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrackingSample {
    pub t: f64,
    pub x: f64,
    pub y: f64,
    pub psi: f64,
    pub x_ref: f64,
    pub y_ref: f64,
    pub psi_ref: f64,
    /// `x_ref − x`, `y_ref − y` \[m\] (paper Figs. 14–15).
    pub error_x: f64,
    pub error_y: f64,
    /// LOS along-track and cross-track errors `x_e`, `y_e` \[m\].
    pub along_track: f64,
    pub cross_track: f64,
    /// Signed distance to the closest path point \[m\] (radius error on a circle).
    pub path_error: f64,
    pub u: f64,
    pub v: f64,
    pub r: f64,
    /// The reference's speed and yaw rate.
    pub u_ref: f64,
    pub r_ref: f64,
    /// Wheel speeds \[rad/s\] of the robot and of the reference (paper Figs. 16–17).
    pub wheel_left: f64,
    pub wheel_right: f64,
    pub wheel_left_ref: f64,
    pub wheel_right_ref: f64,
    /// Normalised action `[F_u / max_force, F_r / max_torque]`.
    pub action_u: f64,
    pub action_r: f64,
    pub reward: f64,
}

/// Error summary over the samples after the convergence time. Serialises as the
/// tracking experiment's per-controller summary, which leaves out the fields
/// marked `skip_serializing`.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct TrackingErrors {
    /// RMS and max of `‖p_ref − p‖` \[m\].
    pub rms_position: f64,
    pub max_position: f64,
    /// RMS and max of `|x_ref − x|`, `|y_ref − y|` \[m\].
    pub rms_x: f64,
    pub rms_y: f64,
    pub max_x: f64,
    pub max_y: f64,
    /// RMS, max and mean (signed) of the path error \[m\]; the radius error on a circle.
    pub radius_error_rms: f64,
    #[serde(skip_serializing)]
    pub radius_error_max: f64,
    #[serde(skip_serializing)]
    pub radius_error_mean: f64,
    /// RMS wheel speed errors \[rad/s\].
    pub wheel_left_rms: f64,
    pub wheel_right_rms: f64,
    /// Number of samples summarised.
    #[serde(skip_serializing)]
    pub samples: usize,
}

/// The result of [`evaluate`].
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    pub samples: Vec<TrackingSample>,
    pub errors: TrackingErrors,
    /// Sum of the eq. 40 rewards over the whole run.
    pub total_reward: f64,
}

fn sample(env: &TrackingEnv, action: [f64; 2], reward: f64) -> TrackingSample {
    let (s, re, cfg) = (env.state(), env.reference(), env.config());
    let p = &re.point;
    let closest = cfg.trajectory.closest(s.x, s.y);
    let [wl, wr] = cfg.wheels.wheel_speeds(s.u, s.r);
    let [wl_ref, wr_ref] = cfg.wheels.wheel_speeds(p.speed, p.yaw_rate);
    TrackingSample {
        t: env.time(),
        x: s.x,
        y: s.y,
        psi: s.psi,
        x_ref: p.x,
        y_ref: p.y,
        psi_ref: p.heading,
        error_x: p.x - s.x,
        error_y: p.y - s.y,
        along_track: re.guidance.along_track,
        cross_track: re.guidance.cross_track,
        path_error: closest.signed_distance,
        u: s.u,
        v: s.v,
        r: s.r,
        u_ref: p.speed,
        r_ref: p.yaw_rate,
        wheel_left: wl,
        wheel_right: wr,
        wheel_left_ref: wl_ref,
        wheel_right_ref: wr_ref,
        action_u: action[0],
        action_r: action[1],
        reward,
    }
}

/// Summarises `samples` with `t ≥ convergence_time` (all zero when there are none).
pub fn summarize(samples: &[TrackingSample], convergence_time: f64) -> TrackingErrors {
    let mut e = TrackingErrors::default();
    let (mut sp, mut sx, mut sy, mut sr, mut sl, mut swr, mut mean) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    // Half a step of slack so that float time stamps exactly at the boundary count.
    for s in samples.iter().filter(|s| s.t >= convergence_time - 1e-9) {
        let pos = s.error_x.hypot(s.error_y);
        sp += pos * pos;
        sx += s.error_x * s.error_x;
        sy += s.error_y * s.error_y;
        sr += s.path_error * s.path_error;
        mean += s.path_error;
        sl += (s.wheel_left_ref - s.wheel_left).powi(2);
        swr += (s.wheel_right_ref - s.wheel_right).powi(2);
        e.max_position = e.max_position.max(pos);
        e.max_x = e.max_x.max(s.error_x.abs());
        e.max_y = e.max_y.max(s.error_y.abs());
        e.radius_error_max = e.radius_error_max.max(s.path_error.abs());
        e.samples += 1;
    }
    if e.samples > 0 {
        let n = e.samples as f64;
        e.rms_position = (sp / n).sqrt();
        e.rms_x = (sx / n).sqrt();
        e.rms_y = (sy / n).sqrt();
        e.radius_error_rms = (sr / n).sqrt();
        e.radius_error_mean = mean / n;
        e.wheel_left_rms = (sl / n).sqrt();
        e.wheel_right_rms = (swr / n).sqrt();
    }
    e
}

/// Summarises every sample, the start transient included.
pub fn summarize_whole_run(samples: &[TrackingSample]) -> TrackingErrors {
    summarize(samples, f64::NEG_INFINITY)
}

/// Runs `controller` on `cfg` for `opts.duration` seconds from the episode of
/// `opts.seed` and returns every sample and the error summary.
pub fn evaluate(
    cfg: &TrackingConfig,
    controller: &mut dyn TrackingController,
    opts: &EvalOptions,
) -> Result<Evaluation, TrackingError> {
    positive("duration", opts.duration)?;
    non_negative("convergence_time", opts.convergence_time)?;
    // Every sample is kept: bound the memory (10⁶ samples ≈ 200 MB).
    let periods = opts.duration / cfg.control_period;
    // Negated on purpose: a NaN (or infinite) period count is refused too.
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    if !(periods <= MAX_EVAL_STEPS) {
        return Err(TrackingError::invalid(
            "duration",
            opts.duration,
            format!("at most {MAX_EVAL_STEPS} control periods ({} s)", MAX_EVAL_STEPS * cfg.control_period),
        ));
    }
    let mut cfg = cfg.clone();
    cfg.episode_time = opts.duration;
    cfg.max_position_error = f64::INFINITY;
    let mut env = TrackingEnv::new(cfg)?;
    let dt = env.config().control_period;
    let mut obs = [0f32; OBS_DIM];
    env.reset(Some(opts.seed), &mut obs);
    controller.reset();
    let steps = env.config().max_steps() as usize;
    let mut samples = Vec::with_capacity(steps + 1);
    samples.push(sample(&env, [0.0; 2], 0.0));
    let mut total_reward = 0.0;
    for _ in 0..steps {
        let a = controller.control(env.state(), env.reference(), dt);
        let step = env.step(&a, &mut obs);
        controller.feedback(step.reward, step.terminated);
        total_reward += step.reward as f64;
        samples.push(sample(&env, env.prev_action(), step.reward as f64));
        if step.done() {
            break;
        }
    }
    let errors = summarize(&samples, opts.convergence_time);
    Ok(Evaluation { samples, errors, total_reward })
}

/// The samples as CSV (header + one row per sample), for plots of Figs. 12–17.
pub fn to_csv(samples: &[TrackingSample]) -> String {
    let mut out = String::with_capacity(64 + samples.len() * 256);
    out.push_str(
        "t,x,y,psi,x_ref,y_ref,psi_ref,error_x,error_y,along_track,cross_track,path_error,u,v,r,u_ref,r_ref,\
         wheel_left,wheel_right,wheel_left_ref,wheel_right_ref,action_u,action_r,reward\n",
    );
    for s in samples {
        let f = [
            s.t,
            s.x,
            s.y,
            s.psi,
            s.x_ref,
            s.y_ref,
            s.psi_ref,
            s.error_x,
            s.error_y,
            s.along_track,
            s.cross_track,
            s.path_error,
            s.u,
            s.v,
            s.r,
            s.u_ref,
            s.r_ref,
            s.wheel_left,
            s.wheel_right,
            s.wheel_left_ref,
            s.wheel_right_ref,
            s.action_u,
            s.action_r,
            s.reward,
        ];
        for (i, v) in f.iter().enumerate() {
            if i > 0 {
                out.push(',');
            }
            let _ = write!(out, "{v}");
        }
        out.push('\n');
    }
    out
}
