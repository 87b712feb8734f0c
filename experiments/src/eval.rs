//! Deterministic evaluation of a checkpoint (`orchestrator eval`): its policy
//! ([`CheckpointPolicy`]) without exploration for `episodes` episodes, episode `i`
//! reset with seed `seed + i`, in the env the checkpoint describes (or another
//! scene, map or `[env]` that its policy still fits: [`CheckpointMeta::check_env`]).
//! It reports success / collision / timeout rates with Wilson 95 % intervals, the
//! return, and for navigation the path length and time to goal; optionally it
//! records every (observation, action) pair and animates chosen episodes as SVG.
//! Pure computation: the command writes the files.

use crate::describe::describe;
use crate::policy::CheckpointPolicy;
use anyhow::{Context, Result, bail};
use roam_config::{Config, EnvConfig, EnvKind};
use roam_sim::nav::{AnimFrame, NavEnv, Vec2, render_animated_svg};
use roam_sim::{Env, Outcome};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Where the eval env comes from and how it runs.
#[derive(Debug, Clone, Default)]
pub struct EvalOptions {
    pub episodes: usize,
    pub seed: u64,
    /// A built-in scene instead of the checkpoint's.
    pub scene: Option<u32>,
    /// A ROS `map.yaml` instead of the checkpoint's world.
    pub map: Option<PathBuf>,
    /// A roam config whose `[env]` replaces the checkpoint's.
    pub config: Option<PathBuf>,
    /// Episodes (indices) animated as SVG (navigation only).
    pub render: Vec<usize>,
    /// Record every raw observation and the action taken, up to this many steps.
    pub record: usize,
}

/// A rate with its Wilson score interval at 95 %.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Rate {
    pub count: usize,
    pub rate: f64,
    pub ci_low: f64,
    pub ci_high: f64,
}

impl Rate {
    /// `count` of `n`; `n = 0` gives the uninformative `[0, 1]`.
    pub fn wilson(count: usize, n: usize) -> Rate {
        if n == 0 {
            return Rate { count, rate: 0.0, ci_low: 0.0, ci_high: 1.0 };
        }
        const Z: f64 = 1.959_963_984_540_054;
        let (k, n) = (count as f64, n as f64);
        let p = k / n;
        let denom = 1.0 + Z * Z / n;
        let centre = (p + Z * Z / (2.0 * n)) / denom;
        let half = Z * (p * (1.0 - p) / n + Z * Z / (4.0 * n * n)).sqrt() / denom;
        // The interval contains p in exact arithmetic; clamp away the rounding at p = 0 or 1.
        Rate { count, rate: p, ci_low: (centre - half).clamp(0.0, p), ci_high: (centre + half).clamp(p, 1.0) }
    }
}

/// One evaluation episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeResult {
    pub seed: u64,
    /// `success`, `collision`, `timeout`.
    pub outcome: &'static str,
    pub steps: u32,
    pub episode_return: f64,
    /// Navigation: metres driven.
    pub path_length: Option<f64>,
    /// Navigation successes: steps × `dt` (s).
    pub time_to_goal: Option<f64>,
}

/// Means over episodes (`None` when no episode has the quantity).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalReport {
    pub checkpoint: PathBuf,
    pub algorithm: String,
    pub env: String,
    pub episodes: usize,
    pub seed: u64,
    pub success: Rate,
    pub collision: Rate,
    pub timeout: Rate,
    pub mean_return: f64,
    pub mean_path_length: Option<f64>,
    /// Over successful episodes.
    pub mean_time_to_goal: Option<f64>,
    pub per_episode: Vec<EpisodeResult>,
}

/// Every (raw observation, env action) the policy saw and chose, in order.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Recording {
    pub observations: Vec<Vec<f32>>,
    pub actions: Vec<Vec<f32>>,
}

/// What [`evaluate`] returns: the report, the recording, the animations.
#[derive(Debug, Clone)]
pub struct EvalOutput {
    pub report: EvalReport,
    pub recording: Recording,
    /// `(episode index, SVG document)`.
    pub renders: Vec<(usize, String)>,
}

/// The `[env]` the policy is evaluated in: `--config`'s, else the checkpoint's
/// own, else (checkpoints of roam before the env was recorded) its run
/// directory's `config.toml`; then `--scene` / `--map`.
pub fn eval_env_config(policy: &CheckpointPolicy, opts: &EvalOptions) -> Result<EnvConfig> {
    let run_config = policy.path.parent().and_then(Path::parent).map(|run| run.join("config.toml"));
    let mut env: EnvConfig = if let Some(file) = &opts.config {
        Config::load(Some(file), &[])?.env
    } else if let Some(json) = &policy.meta.env.config {
        serde_json::from_value(json.clone())
            .with_context(|| format!("{}: metadata env.config", policy.path.display()))?
    } else if let Some(file) = run_config.filter(|f| f.is_file()) {
        tracing::info!("{}: no env in the metadata, using {}", policy.path.display(), file.display());
        Config::load(Some(&file), &[])?.env
    } else {
        bail!(
            "{}: the checkpoint does not record its env (written by an older roam) and has no run directory \
             config.toml beside it; pass --config FILE",
            policy.path.display()
        );
    };
    if let Some(scene) = opts.scene {
        (env.scene, env.nav.scene, env.nav.scene_file, env.nav.map) = (scene, scene, None, None);
    }
    if let Some(map) = &opts.map {
        env.nav.map = Some(map.clone());
    }
    Ok(env)
}

/// Evaluates `policy` as `opts` says.
pub fn evaluate(policy: &mut CheckpointPolicy, opts: &EvalOptions) -> Result<EvalOutput> {
    let env_cfg = eval_env_config(policy, opts)?;
    let (layout, settings) = describe(&env_cfg)?;
    policy.meta.check_env(&layout, &settings, &policy.path)?;
    let mut run = Runner { policy, opts, recording: Recording::default(), renders: Vec::new() };
    let (name, results) = match env_cfg.kind {
        EnvKind::Nav => {
            let mut env = NavEnv::new(env_cfg.nav.clone()).context("[env.nav]")?;
            (format!("nav ({})", env.scene_name()), run.episodes_nav(&mut env))
        }
        EnvKind::Pendulum => ("pendulum".into(), run.episodes(&mut roam_sim::Pendulum::default())),
        EnvKind::Tracking => {
            let mut env =
                roam_sim::tracking::TrackingEnv::new(env_cfg.tracking.clone()).context("[env.tracking]")?;
            ("tracking".into(), run.episodes(&mut env))
        }
    };
    let (recording, renders) = (run.recording, run.renders);
    Ok(EvalOutput { report: report(policy, opts, name, results), recording, renders })
}

fn report(policy: &CheckpointPolicy, opts: &EvalOptions, env: String, eps: Vec<EpisodeResult>) -> EvalReport {
    let n = eps.len();
    let count = |o: &str| eps.iter().filter(|e| e.outcome == o).count();
    let mean = |v: Vec<f64>| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
    EvalReport {
        checkpoint: policy.path.clone(),
        algorithm: policy.meta.algorithm.clone(),
        env,
        episodes: n,
        seed: opts.seed,
        success: Rate::wilson(count("success"), n),
        collision: Rate::wilson(count("collision"), n),
        timeout: Rate::wilson(count("timeout"), n),
        mean_return: mean(eps.iter().map(|e| e.episode_return).collect()).unwrap_or(0.0),
        mean_path_length: mean(eps.iter().filter_map(|e| e.path_length).collect()),
        mean_time_to_goal: mean(eps.iter().filter_map(|e| e.time_to_goal).collect()),
        per_episode: eps,
    }
}

/// The episode loop, shared by every env.
struct Runner<'a> {
    policy: &'a mut CheckpointPolicy,
    opts: &'a EvalOptions,
    recording: Recording,
    renders: Vec<(usize, String)>,
}

impl Runner<'_> {
    fn episodes<E: Env + GoalOf>(&mut self, env: &mut E) -> Vec<EpisodeResult> {
        (0..self.opts.episodes).map(|i| self.episode(env, i, |_| {}).0).collect()
    }

    /// Navigation: path length, time to goal and the animations besides.
    fn episodes_nav(&mut self, env: &mut NavEnv) -> Vec<EpisodeResult> {
        let dt = env.config().dt;
        let mut results = Vec::with_capacity(self.opts.episodes);
        for i in 0..self.opts.episodes {
            let animate = self.opts.render.contains(&i);
            let mut frames: Vec<AnimFrame> = Vec::new();
            let mut length = 0.0;
            let (mut r, goal) = self.episode(env, i, |e: &NavEnv| {
                let s = e.robot_state();
                let p = Vec2::new(s.x, s.y);
                if let Some(last) = frames.last() {
                    length += (p - last.position).norm();
                }
                let rays = if animate { e.lidar_rays() } else { Vec::new() };
                frames.push(AnimFrame { position: p, yaw: s.yaw, rays });
            });
            r.path_length = Some(length);
            r.time_to_goal = (r.outcome == "success").then_some(r.steps as f64 * dt);
            if animate {
                let title = format!("episode {i} (seed {}): {} after {} steps", r.seed, r.outcome, r.steps);
                let g = (goal, env.config().goal_radius);
                let svg =
                    render_animated_svg(env.world(), Some(&title), g, env.config().robot_radius, &frames, dt);
                self.renders.push((i, svg));
            }
            results.push(r);
        }
        results
    }

    /// Runs episode `i` to its end; `watch` sees the env after the reset and after
    /// every step. Returns the result and (navigation) the goal.
    fn episode<E: Env + GoalOf>(
        &mut self,
        env: &mut E,
        i: usize,
        mut watch: impl FnMut(&E),
    ) -> (EpisodeResult, Vec2) {
        let seed = self.opts.seed.wrapping_add(i as u64);
        let mut obs = vec![0.0f32; env.observation_space().dim()];
        let mut action = vec![0.0f32; self.policy.act_dim()];
        env.reset(Some(seed), &mut obs);
        watch(env);
        let (mut steps, mut ret) = (0u32, 0.0f64);
        let outcome = loop {
            self.policy.act(&obs, &mut action);
            if self.recording.observations.len() < self.opts.record {
                self.recording.observations.push(obs.clone());
                self.recording.actions.push(action.clone());
            }
            let step = env.step(&action, &mut obs);
            steps += 1;
            ret += step.reward as f64;
            watch(env);
            if step.done() {
                break step.outcome;
            }
        };
        let outcome = match outcome {
            Outcome::Success => "success",
            Outcome::Collision => "collision",
            Outcome::Timeout | Outcome::Running => "timeout",
        };
        let r = EpisodeResult {
            seed,
            outcome,
            steps,
            episode_return: ret,
            path_length: None,
            time_to_goal: None,
        };
        (r, env.goal_of())
    }
}

/// The goal an env's episode drives to (navigation), for the picture.
trait GoalOf {
    fn goal_of(&self) -> Vec2 {
        Vec2::default()
    }
}

impl GoalOf for NavEnv {
    fn goal_of(&self) -> Vec2 {
        self.goal()
    }
}
impl GoalOf for roam_sim::Pendulum {}
impl GoalOf for roam_sim::tracking::TrackingEnv {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_interval_matches_the_formula_and_stays_in_unit_range() {
        // 8 of 10: the textbook Wilson 95 % interval is [0.490, 0.943].
        let r = Rate::wilson(8, 10);
        assert!((r.ci_low - 0.4902).abs() < 1e-3 && (r.ci_high - 0.9433).abs() < 1e-3, "{r:?}");
        let all = Rate::wilson(20, 20);
        assert_eq!(all.rate, 1.0);
        assert!(all.ci_high <= 1.0 && all.ci_low > 0.8 && all.ci_low < 0.9, "{all:?}");
        let none = Rate::wilson(0, 12);
        assert!(none.ci_low == 0.0 && none.ci_high > 0.2 && none.ci_high < 0.3, "{none:?}");
        assert_eq!(Rate::wilson(0, 0), Rate { count: 0, rate: 0.0, ci_low: 0.0, ci_high: 1.0 });
    }
}
