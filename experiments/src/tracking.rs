//! `orchestrator experiment tracking`: the paper's §6 experiment. Trains a TD3
//! tracking controller on the circle under the configured disturbance (the `train
//! --env tracking` machinery), then runs it frozen, it learning online
//! ([`crate::tracking_online`], with and without exploration noise), the PD on the
//! LOS errors, the paper's kinematic + dynamic PD cascade and the Kanayama law
//! through `roam_sim::tracking::evaluate` on exactly the same configuration and
//! episode seed, prints RMS / max position error and the wheel-speed vibration
//! (`roam_sim::tracking::vibration`) after convergence side by side, and writes one
//! CSV per controller plus SVG figures like the paper's Figs. 12–17.

use crate::plot::{PlotOptions, Series, line_plot};
use crate::tracking_online::{OnlinePolicyController, copy_agent};
use anyhow::{Context, Result};
use roam_config::{Config, EnvKind};
use roam_rl::agent::Agent;
use roam_sim::tracking::tracking_env::{OBS_DIM, write_observation};
use roam_sim::tracking::{
    CascadeController, CascadeGains, EvalOptions, Evaluation, KanayamaController, KanayamaGains,
    PdController, PdGains, Reference, RobotState, TrackingConfig, TrackingController, TrackingErrors,
    Vibration, evaluate, to_csv, vibration,
};
use std::path::{Path, PathBuf};

/// A trained actor as a [`TrackingController`]: it builds the environment's eq. 36
/// observation with [`write_observation`] (remembering its own previous action,
/// as the environment does) and outputs the deterministic policy action.
pub struct PolicyController<'a> {
    agent: &'a mut dyn Agent,
    cfg: TrackingConfig,
    prev_action: [f64; 2],
    obs: [f32; OBS_DIM],
    action: [f32; 2],
}

impl<'a> PolicyController<'a> {
    pub fn new(agent: &'a mut dyn Agent, cfg: &TrackingConfig) -> Self {
        Self { agent, cfg: cfg.clone(), prev_action: [0.0; 2], obs: [0.0; OBS_DIM], action: [0.0; 2] }
    }

    /// The observation the policy saw at the last `control` call.
    pub fn last_observation(&self) -> &[f32; OBS_DIM] {
        &self.obs
    }
}

impl TrackingController for PolicyController<'_> {
    fn reset(&mut self) {
        self.prev_action = [0.0; 2];
    }

    fn control(&mut self, state: &RobotState, reference: &Reference, _dt: f64) -> [f32; 2] {
        write_observation(&self.cfg, state, reference, self.prev_action, &mut self.obs);
        self.agent.act(&self.obs, false, &mut self.action);
        // The environment clamps to [-1, 1] and remembers the clamped action (NaN → 0).
        self.prev_action = std::array::from_fn(|i| {
            let x = self.action[i];
            if x.is_nan() { 0.0 } else { x.clamp(-1.0, 1.0) as f64 }
        });
        self.action
    }
}

/// Options of one tracking experiment.
#[derive(Debug, Clone)]
pub struct TrackingExperiment {
    /// The train config (env.kind must be `tracking`).
    pub config: Config,
    /// Output directory (CSV, SVG, summary.json).
    pub out: PathBuf,
    /// Evaluation episode: duration, convergence time, seed.
    pub eval: EvalOptions,
}

/// Errors of one controller: sim's summary and its vibration figures (flattened,
/// their keys in their order), the run's total reward and the learning updates
/// done during the run (0 for all but the online TD3).
#[derive(Debug, Clone, serde::Serialize)]
pub struct ControllerResult {
    pub controller: String,
    #[serde(flatten)]
    pub errors: TrackingErrors,
    #[serde(flatten)]
    pub vibration: Vibration,
    pub total_reward: f64,
    pub updates_during_run: u64,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct TrackingReport {
    pub seed: u64,
    pub train_steps: u64,
    pub train_wall_seconds: f64,
    pub eval_seed: u64,
    pub duration: f64,
    pub convergence_time: f64,
    pub results: Vec<ControllerResult>,
    pub out: String,
}

fn result(name: &str, e: &Evaluation, eval: &EvalOptions, dt: f64, updates: u64) -> ControllerResult {
    ControllerResult {
        controller: name.to_string(),
        errors: e.errors,
        vibration: vibration(&e.samples, eval.convergence_time, dt),
        total_reward: e.total_reward,
        updates_during_run: updates,
    }
}

/// Writes the figures (Figs. 12–17 of the paper) for the evaluated controllers.
pub fn write_figures(out: &Path, runs: &[(&str, &Evaluation)]) -> Result<()> {
    let pick = |e: &Evaluation, f: fn(&roam_sim::tracking::TrackingSample) -> (f64, f64)| {
        e.samples.iter().map(f).collect::<Vec<_>>()
    };
    let Some((_, first)) = runs.first() else { return Ok(()) };
    // Figs. 12–13: trajectories vs the reference.
    let mut traj = vec![Series::new("reference", pick(first, |s| (s.x_ref, s.y_ref))).dashed()];
    traj.extend(runs.iter().map(|(n, e)| Series::new(*n, pick(e, |s| (s.x, s.y)))));
    let mut o = PlotOptions::new("Trajectory vs reference (circle, disturbance)", "x [m]", "y [m]");
    o.equal_axes = true;
    super::write_file(&out.join("trajectory.svg"), &line_plot(&traj, &o))?;
    // Figs. 14–17: errors over time.
    type Pick = fn(&roam_sim::tracking::TrackingSample) -> (f64, f64);
    let figs: [(&str, &str, &str, Pick); 4] = [
        ("error_x.svg", "X position error x_ref − x", "error [m]", |s| (s.t, s.error_x)),
        ("error_y.svg", "Y position error y_ref − y", "error [m]", |s| (s.t, s.error_y)),
        ("wheel_left_error.svg", "Left wheel speed error", "error [rad/s]", |s| {
            (s.t, s.wheel_left_ref - s.wheel_left)
        }),
        ("wheel_right_error.svg", "Right wheel speed error", "error [rad/s]", |s| {
            (s.t, s.wheel_right_ref - s.wheel_right)
        }),
    ];
    for (file, title, y, f) in figs {
        let series: Vec<Series> = runs.iter().map(|(n, e)| Series::new(*n, pick(e, f))).collect();
        super::write_file(&out.join(file), &line_plot(&series, &PlotOptions::new(title, "t [s]", y)))?;
    }
    Ok(())
}

/// Trains TD3, evaluates the controllers, writes CSV/SVG/summary.json/summary.csv.
pub fn run(exp: &TrackingExperiment) -> Result<TrackingReport> {
    let cfg = &exp.config;
    anyhow::ensure!(
        cfg.env.kind == EnvKind::Tracking,
        "experiment tracking: env.kind = \"{}\", must be \"tracking\"",
        cfg.env.kind.as_str()
    );
    anyhow::ensure!(cfg.laser_bins() == 0, "experiment tracking: env.laser_bins must be 0 (no lidar)");
    std::fs::create_dir_all(&exp.out).with_context(|| format!("creating {}", exp.out.display()))?;
    let dir = roam_run::RunDir::create_or_open(&exp.out.join("train"))?;
    dir.write_config(&cfg.to_toml()?)?;
    let tcfg = &cfg.env.tracking;
    let (summary, mut agent) = crate::train::train_config_run(cfg, &dir)?;

    let ev = |c: &mut dyn TrackingController| {
        evaluate(tcfg, c, &exp.eval).map_err(|e| anyhow::anyhow!("tracking evaluation: {e}"))
    };
    // The online learners start from copies of the trained agent, seeded by the
    // evaluation seed; the frozen one runs the trained agent itself.
    let fresh = || cfg.agent_spec(OBS_DIM, 2).build();
    let mut online =
        OnlinePolicyController::new(copy_agent(agent.as_ref(), fresh())?, tcfg, false, exp.eval.seed)?;
    let mut online_x =
        OnlinePolicyController::new(copy_agent(agent.as_ref(), fresh())?, tcfg, true, exp.eval.seed)?;
    let td3 = ev(&mut PolicyController::new(agent.as_mut(), tcfg))?;
    let td3_online = ev(&mut online)?;
    let td3_online_x = ev(&mut online_x)?;
    let pd = ev(&mut PdController::new(PdGains::default(), &tcfg.robot))?;
    let cascade = ev(&mut CascadeController::new(CascadeGains::default(), &tcfg.robot, &tcfg.wheels))?;
    let kan = ev(&mut KanayamaController::new(KanayamaGains::default(), &tcfg.robot))?;
    let name = cfg.algo.kind.as_str().to_uppercase();
    let (n_online, n_online_x) = (format!("{name}-online"), format!("{name}-online-explore"));
    let runs = [
        (name.as_str(), &td3, 0),
        (n_online.as_str(), &td3_online, online.updates()),
        (n_online_x.as_str(), &td3_online_x, online_x.updates()),
        ("PD", &pd, 0),
        ("PD-cascade", &cascade, 0),
        ("Kanayama", &kan, 0),
    ];
    for (n, e, _) in &runs {
        super::write_file(&exp.out.join(format!("tracking_{}.csv", n.to_lowercase())), &to_csv(&e.samples))?;
    }
    let figure_runs: Vec<(&str, &Evaluation)> = runs.iter().map(|(n, e, _)| (*n, *e)).collect();
    write_figures(&exp.out, &figure_runs)?;
    let report = TrackingReport {
        seed: cfg.run.seed,
        train_steps: summary.env_steps,
        train_wall_seconds: summary.wall_seconds,
        eval_seed: exp.eval.seed,
        duration: exp.eval.duration,
        convergence_time: exp.eval.convergence_time,
        results: runs.iter().map(|(n, e, u)| result(n, e, &exp.eval, tcfg.control_period, *u)).collect(),
        out: exp.out.display().to_string(),
    };
    super::write_file(&exp.out.join("summary.json"), &serde_json::to_string_pretty(&report)?)?;
    super::write_file(&exp.out.join("summary.csv"), &summary_csv(&report.results))?;
    Ok(report)
}

/// `summary.csv`: one row per controller, the figures of summary.json.
pub fn summary_csv(results: &[ControllerResult]) -> String {
    let mut out = String::from(
        "controller,rms_position,max_position,rms_x,rms_y,max_x,max_y,radius_error_rms,wheel_left_rms,\
         wheel_right_rms,wheel_error_rms,wheel_accel_reversals_per_s,command_reversals_per_s,\
         wheel_error_high_freq_share,total_reward,updates_during_run\n",
    );
    for r in results {
        let (e, v) = (&r.errors, &r.vibration);
        let f = [
            e.rms_position,
            e.max_position,
            e.rms_x,
            e.rms_y,
            e.max_x,
            e.max_y,
            e.radius_error_rms,
            e.wheel_left_rms,
            e.wheel_right_rms,
            v.wheel_error_rms,
            v.wheel_accel_reversals_per_s,
            v.command_reversals_per_s,
            v.wheel_error_high_freq_share,
            r.total_reward,
        ];
        out += &r.controller;
        for x in f {
            out += &format!(",{x}");
        }
        out += &format!(",{}\n", r.updates_during_run);
    }
    out
}

/// The side-by-side table printed by the command.
pub fn format_table(r: &TrackingReport) -> String {
    let mut s = format!(
        "tracking after convergence (t ≥ {} s of {} s, eval seed {}; TD3 trained {} steps, seed {}, {:.1} s)\n\
         {:<20} {:>9} {:>9} {:>9} {:>9} {:>10} {:>11} {:>10} {:>9} {:>8} {:>7}\n",
        r.convergence_time,
        r.duration,
        r.eval_seed,
        r.train_steps,
        r.seed,
        r.train_wall_seconds,
        "controller",
        "rms pos m",
        "max pos m",
        "max x m",
        "max y m",
        "radius rms",
        "wheel e rms",
        "accel rev/s",
        "cmd rev/s",
        "hf share",
        "updates"
    );
    for c in &r.results {
        let v = &c.vibration;
        s += &format!(
            "{:<20} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>10.4} {:>11.3} {:>10.2} {:>9.2} {:>8.3} {:>7}\n",
            c.controller,
            c.errors.rms_position,
            c.errors.max_position,
            c.errors.max_x,
            c.errors.max_y,
            c.errors.radius_error_rms,
            v.wheel_error_rms,
            v.wheel_accel_reversals_per_s,
            v.command_reversals_per_s,
            v.wheel_error_high_freq_share,
            c.updates_during_run
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use roam_rl::td3::{Td3, Td3Config};
    use roam_sim::Env;
    use roam_sim::tracking::TrackingEnv;

    /// The adapter sees exactly the environment's observation at every step when it
    /// drives the environment itself.
    #[test]
    fn policy_controller_observation_matches_the_env() {
        let cfg = TrackingConfig::default();
        let mut env = TrackingEnv::new(cfg.clone()).unwrap();
        let mut agent = Td3::new(OBS_DIM, 2, Td3Config::default(), 3);
        let mut c = PolicyController::new(&mut agent, &cfg);
        c.reset();
        let mut obs = [0f32; OBS_DIM];
        env.reset(Some(5), &mut obs);
        for _ in 0..50 {
            let a = c.control(env.state(), env.reference(), cfg.control_period);
            assert_eq!(c.last_observation(), &obs);
            env.step(&a, &mut obs);
        }
    }

    /// summary.json keeps its per-controller keys, in their order, now that the
    /// errors are sim's struct flattened.
    #[test]
    fn controller_result_keys_are_the_summarys() {
        let r = ControllerResult {
            controller: "pd".into(),
            errors: TrackingErrors::default(),
            vibration: Vibration::default(),
            total_reward: 1.0,
            updates_during_run: 0,
        };
        let text = serde_json::to_string(&r).unwrap();
        let want = [
            "controller",
            "rms_position",
            "max_position",
            "rms_x",
            "rms_y",
            "max_x",
            "max_y",
            "radius_error_rms",
            "wheel_left_rms",
            "wheel_right_rms",
            "wheel_error_rms",
            "wheel_accel_reversals_per_s",
            "command_reversals_per_s",
            "wheel_error_high_freq_share",
            "total_reward",
            "updates_during_run",
        ];
        let at: Vec<usize> = want.iter().map(|k| text.find(&format!("\"{k}\":")).expect(k)).collect();
        assert!(at.windows(2).all(|w| w[0] < w[1]), "{text}");
        assert_eq!(text.matches("\":").count(), want.len(), "{text}");
        // summary.csv has the same figures as columns.
        let csv = summary_csv(&[r]);
        assert_eq!(csv.lines().next().unwrap().split(',').collect::<Vec<_>>(), want);
        assert_eq!(csv.lines().nth(1).unwrap().split(',').count(), want.len());
    }
}
