//! The trajectory-tracking environment as an `Env`: spaces, observation (eq. 36),
//! reward (eqs. 38–40), episode ends, determinism and configuration errors.

use roam_sim::tracking::tracking_env::write_observation;
use roam_sim::tracking::{
    Disturbance, RobotState, StartConfig, TrackingConfig, TrackingEnv, TrackingError, Trajectory,
};
use roam_sim::{Env, Outcome};
use std::f64::consts::PI;

fn quiet() -> TrackingConfig {
    TrackingConfig {
        disturbance: Disturbance::none(),
        start: StartConfig { position_noise: 0.0, heading_noise: 0.0, ..Default::default() },
        ..Default::default()
    }
}

#[test]
fn spaces_and_first_observation() {
    let mut env = TrackingEnv::new(quiet()).unwrap();
    assert_eq!(env.observation_space().dim(), 10);
    assert_eq!(env.action_space().dim(), 2);
    assert_eq!(env.action_space().low, vec![-1.0, -1.0]);
    let mut obs = [0f32; 10];
    env.reset(Some(1), &mut obs);
    assert!(env.observation_space().contains(&obs));
    // Default start: at rest, 0.5 m right of (outside) the circle's bottom point, heading +x.
    let s = *env.state();
    assert!((s.x - 0.0).abs() < 1e-12 && (s.y + 2.5).abs() < 1e-12 && s.psi.abs() < 1e-12 && s.u == 0.0);
    // x_e = 0, y_e = +0.5 (path to the left), ψ = 0, ψ_e = atan(0.5 / Δ=1) / π,
    // u_e = (U_ref = 0.5) / top speed (2 m/s), previous actions 0.
    let expect = [0.0, 0.5, 0.0, (0.5f64.atan() / PI) as f32, 0.0, 0.0, 0.0, 0.25, 0.0, 0.0];
    for i in 0..10 {
        assert!((obs[i] - expect[i]).abs() < 1e-6, "obs[{i}] = {} expected {}", obs[i], expect[i]);
    }
}

#[test]
fn step_reward_is_eq_40_of_the_new_errors_and_actions_are_remembered() {
    let cfg = quiet();
    let mut env = TrackingEnv::new(cfg.clone()).unwrap();
    let mut obs = [0f32; 10];
    env.reset(Some(0), &mut obs);
    let actions = [[0.6f32, -0.2], [0.1, 0.4], [2.0, -7.0]];
    let mut history: Vec<[f64; 2]> = Vec::new();
    for a in actions {
        let step = env.step(&a, &mut obs);
        let clipped = [a[0].clamp(-1.0, 1.0) as f64, a[1].clamp(-1.0, 1.0) as f64];
        history.push(clipped);
        assert_eq!(env.prev_action(), clipped);
        assert_eq!((obs[8], obs[9]), (clipped[0] as f32, clipped[1] as f32));
        // σ over the actions so far (window N = 10 > 3), population deviation.
        let n = history.len() as f64;
        let sigma = |k: usize| {
            let m = history.iter().map(|h| h[k]).sum::<f64>() / n;
            (history.iter().map(|h| (h[k] - m).powi(2)).sum::<f64>() / n).sqrt()
        };
        let g = env.reference().guidance;
        let r = &cfg.reward;
        let r1 = r.lambda * (2.0 * (-r.k1 * g.speed_error.abs()).exp() - 1.0)
            + (2.0 * (-r.k2 * g.heading_error.abs()).exp() - 1.0)
            + (2.0 * (-r.k3 * g.along_track.hypot(g.cross_track)).exp() - 1.0);
        let r2 = (-r.k4 * sigma(0)).exp() + (-r.k4 * sigma(1)).exp() - 1.0;
        assert!((step.reward as f64 - (r1 + r.w * r2)).abs() < 1e-5, "{} vs {}", step.reward, r1 + r.w * r2);
        assert!(!step.done());
    }
}

#[test]
fn full_forward_force_accelerates_and_torque_turns_left() {
    let mut env = TrackingEnv::new(quiet()).unwrap();
    let mut obs = [0f32; 10];
    env.reset(Some(0), &mut obs);
    for _ in 0..10 {
        env.step(&[1.0, 0.0], &mut obs);
    }
    let s = *env.state();
    // 1 s at 20 N on 10 kg with d_u = 10: u = 2 (1 − e^{−1}) ≈ 1.26 m/s, straight on.
    assert!((s.u - 2.0 * (1.0 - (-1.0f64).exp())).abs() < 1e-6, "u = {}", s.u);
    assert!(s.psi == 0.0 && s.r == 0.0 && s.v == 0.0, "{s:?}");
    for _ in 0..5 {
        env.step(&[1.0, 1.0], &mut obs);
    }
    let s = *env.state();
    // Full torque turns left, and the turn makes the robot slide outward (v < 0).
    assert!(s.r > 1.0 && s.psi > 0.3 && s.v < 0.0, "{s:?}");
    assert!(env.observation_space().contains(&obs));
}

#[test]
fn truncates_at_the_time_limit() {
    let cfg = TrackingConfig { episode_time: 2.0, ..quiet() };
    let mut env = TrackingEnv::new(cfg).unwrap();
    let mut obs = [0f32; 10];
    env.reset(Some(0), &mut obs);
    for k in 1..=20 {
        let s = env.step(&[0.3, 0.0], &mut obs);
        assert_eq!(s.truncated, k == 20, "step {k}");
        assert!(!s.terminated);
        assert_eq!(s.outcome, if k == 20 { Outcome::Timeout } else { Outcome::Running });
    }
    assert!((env.time() - 2.0).abs() < 1e-12);
}

#[test]
fn terminates_when_the_reference_escapes() {
    // Standing still, the reference (0.5 m/s) runs away: > 1 m error after ~2–3 s.
    let cfg = TrackingConfig { max_position_error: 1.0, ..quiet() };
    let mut env = TrackingEnv::new(cfg).unwrap();
    let mut obs = [0f32; 10];
    env.reset(Some(0), &mut obs);
    let mut ended = None;
    for k in 1..=100 {
        let s = env.step(&[0.0, 0.0], &mut obs);
        if s.done() {
            assert!(s.terminated && !s.truncated && s.outcome == Outcome::Collision);
            ended = Some(k);
            break;
        }
    }
    let g = env.reference().guidance;
    assert!(g.along_track.hypot(g.cross_track) > 1.0);
    let k = ended.expect("episode must terminate");
    assert!((15..40).contains(&k), "terminated at step {k}");
}

#[test]
fn same_seed_same_episode_and_seeds_differ() {
    let cfg = TrackingConfig::default(); // start noise and random disturbance on
    let run = |seed: u64| {
        let mut env = TrackingEnv::new(cfg.clone()).unwrap();
        let mut obs = [0f32; 10];
        env.reset(Some(seed), &mut obs);
        let mut trace = obs.to_vec();
        for k in 0..300 {
            let a = [((k as f32) * 0.1).sin() * 0.5 + 0.3, ((k as f32) * 0.07).cos() * 0.2];
            let s = env.step(&a, &mut obs);
            trace.extend_from_slice(&obs);
            trace.push(s.reward);
        }
        (trace, *env.state())
    };
    let (a, sa) = run(42);
    let (b, sb) = run(42);
    assert_eq!(a, b);
    assert_eq!(sa, sb);
    let (c, _) = run(43);
    assert_ne!(a, c);
    // `reset(None)` continues the stream: a second episode differs from the first.
    let mut env = TrackingEnv::new(cfg).unwrap();
    let mut obs = [0f32; 10];
    env.reset(Some(42), &mut obs);
    let first: RobotState = *env.state();
    env.reset(None, &mut obs);
    assert_ne!(first, *env.state());
}

#[test]
fn disturbance_pushes_a_robot_at_rest() {
    let cfg = TrackingConfig {
        disturbance: Disturbance { constant: [2.0, 0.0, 0.0], ..Disturbance::none() },
        max_position_error: f64::INFINITY,
        ..quiet()
    };
    let mut env = TrackingEnv::new(cfg).unwrap();
    let mut obs = [0f32; 10];
    env.reset(Some(0), &mut obs);
    let x0 = env.state().x;
    for _ in 0..100 {
        env.step(&[0.0, 0.0], &mut obs);
    }
    // Heading +x, world +x push of 2 N: drifts toward u = 2 / d_u = 0.2 m/s.
    let s = env.state();
    assert!((s.u - 0.2).abs() < 1e-3 && s.x - x0 > 1.5, "{s:?}");
}

#[test]
fn nan_actions_count_as_zero() {
    let mut a = TrackingEnv::new(quiet()).unwrap();
    let mut b = TrackingEnv::new(quiet()).unwrap();
    let (mut oa, mut ob) = ([0f32; 10], [0f32; 10]);
    a.reset(Some(5), &mut oa);
    b.reset(Some(5), &mut ob);
    let sa = a.step(&[f32::NAN, f32::NAN], &mut oa);
    let sb = b.step(&[0.0, 0.0], &mut ob);
    assert_eq!((oa, sa), (ob, sb));
}

fn invalid_key(err: TrackingError) -> String {
    match err {
        TrackingError::InvalidConfig { key, .. } => key,
    }
}

#[test]
fn config_validation_names_key_and_range() {
    let bad = |f: &dyn Fn(&mut TrackingConfig)| {
        let mut c = TrackingConfig::default();
        f(&mut c);
        TrackingEnv::new(c).err().expect("must be rejected")
    };
    let e = bad(&|c| c.robot.mass = 0.0);
    assert_eq!(e.to_string(), "invalid tracking config: `robot.mass` = 0 (allowed: finite and > 0)");
    assert_eq!(invalid_key(bad(&|c| c.substeps = 0)), "substeps");
    assert!(bad(&|c| c.substeps = 0).to_string().contains("1..=1000"));
    assert_eq!(invalid_key(bad(&|c| c.control_period = f64::NAN)), "control_period");
    assert_eq!(invalid_key(bad(&|c| c.episode_time = 0.01)), "episode_time");
    assert_eq!(invalid_key(bad(&|c| c.max_position_error = 0.0)), "max_position_error");
    assert_eq!(invalid_key(bad(&|c| c.reward.window = 0)), "reward.window");
    assert_eq!(invalid_key(bad(&|c| c.reward.k3 = -1.0)), "reward.k3");
    assert_eq!(invalid_key(bad(&|c| c.guidance.lookahead = 0.0)), "guidance.lookahead");
    assert_eq!(invalid_key(bad(&|c| c.disturbance.random_std[2] = -0.1)), "disturbance.random_std[2]");
    assert_eq!(
        invalid_key(bad(&|c| c.disturbance.random_time_constant = 0.0)),
        "disturbance.random_time_constant"
    );
    assert_eq!(invalid_key(bad(&|c| c.wheels.track_width = -0.3)), "wheels.track_width");
    assert_eq!(invalid_key(bad(&|c| c.start.position_noise = f64::INFINITY)), "start.position_noise");
    assert_eq!(
        invalid_key(bad(
            &|c| c.trajectory = Trajectory::FigureEight { center: [0.0, 0.0], size: 2.0, period: 0.0 }
        )),
        "trajectory.period"
    );
    assert_eq!(
        invalid_key(bad(&|c| {
            c.trajectory = Trajectory::Circle {
                center: [0.0, 0.0],
                radius: -1.0,
                speed: 0.5,
                start_angle: 0.0,
                clockwise: false,
            }
        })),
        "trajectory.radius"
    );
    // `inf` disables the failure bound and is valid.
    let c = TrackingConfig { max_position_error: f64::INFINITY, ..Default::default() };
    assert!(TrackingEnv::new(c).is_ok());
}

#[test]
fn toml_config_with_defaults_and_unknown_keys() {
    let cfg: TrackingConfig = toml::from_str(
        r#"
        control_period = 0.05
        max_position_error = inf
        [trajectory]
        kind = "figure_eight"
        center = [1.0, 0.0]
        size = 3.0
        period = 60.0
        [disturbance]
        frame = "body"
        constant = [0.5, 0.0, 0.0]
        [reward]
        window = 20
        "#,
    )
    .unwrap();
    assert_eq!(cfg.control_period, 0.05);
    assert_eq!(cfg.trajectory, Trajectory::FigureEight { center: [1.0, 0.0], size: 3.0, period: 60.0 });
    assert_eq!(cfg.disturbance.constant, [0.5, 0.0, 0.0]);
    assert_eq!(cfg.disturbance.random_std, Disturbance::default().random_std, "unset keys keep defaults");
    assert_eq!(cfg.reward.window, 20);
    assert!(cfg.max_position_error.is_infinite());
    assert!(TrackingEnv::new(cfg).is_ok());
    // Trajectory fields left out take their defaults.
    let c: TrackingConfig = toml::from_str("[trajectory]\nkind = \"circle\"\nradius = 3.0").unwrap();
    assert_eq!(
        c.trajectory,
        Trajectory::Circle {
            center: [0.0, 0.0],
            radius: 3.0,
            speed: 0.5,
            start_angle: -PI / 2.0,
            clockwise: false
        }
    );
    let c: TrackingConfig = toml::from_str("[trajectory]\nkind = \"line\"\nheading = 1.0").unwrap();
    assert_eq!(c.trajectory, Trajectory::Line { start: [0.0, 0.0], heading: 1.0, speed: 0.5 });
    // The default config round-trips through TOML.
    let text = toml::to_string(&TrackingConfig::default()).unwrap();
    assert_eq!(toml::from_str::<TrackingConfig>(&text).unwrap(), TrackingConfig::default());
    for bad in [
        "substep = 3",
        "[robot]\nmas = 1.0",
        "[trajectory]\nkind = \"circle\"\nradius = 2.0\nspeed = 0.5\nstart_angle = 0.0\nclockwise = false\nsize = 1.0",
        "[trajectory]\nkind = \"spiral\"",
        "[disturbance]\nframe = \"robot\"",
    ] {
        let err = toml::from_str::<TrackingConfig>(bad).err().unwrap_or_else(|| panic!("accepted: {bad}"));
        let msg = err.to_string();
        assert!(msg.contains("unknown") || msg.contains("expected"), "{bad}: {msg}");
    }
}

#[test]
fn write_observation_reproduces_the_env_observation() {
    // A controller (e.g. TD3) that builds its input from state + reference sees
    // exactly what the env gives a learner.
    let cfg = TrackingConfig::default();
    let mut env = TrackingEnv::new(cfg.clone()).unwrap();
    let (mut obs, mut mine) = ([0f32; 10], [0f32; 10]);
    env.reset(Some(9), &mut obs);
    for k in 0..50 {
        write_observation(&cfg, env.state(), env.reference(), env.prev_action(), &mut mine);
        assert_eq!(obs, mine, "step {k}");
        env.step(&[0.5, (k as f32 * 0.3).sin()], &mut obs);
    }
}
