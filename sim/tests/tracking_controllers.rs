//! The classical tracking controllers on the paper's circle (and the other
//! references), measured with `evaluate`: bounds are the measured values with a
//! margin (measured values in comments; `cargo test --release -p roam-sim --test
//! tracking_controllers -- --nocapture` prints them).

use roam_sim::tracking::{
    Disturbance, EvalOptions, KanayamaController, KanayamaGains, PdController, PdGains, TrackingConfig,
    TrackingErrors, Trajectory, evaluate, to_csv,
};

fn clean(cfg: TrackingConfig) -> TrackingConfig {
    TrackingConfig { disturbance: Disturbance::none(), ..cfg }
}

fn run_pd(cfg: &TrackingConfig, seed: u64) -> TrackingErrors {
    let mut c = PdController::new(PdGains::default(), &cfg.robot);
    let e = evaluate(cfg, &mut c, &EvalOptions { seed, ..Default::default() }).unwrap().errors;
    eprintln!("pd       seed {seed}: {e:?}");
    e
}

fn run_kanayama(cfg: &TrackingConfig, seed: u64) -> TrackingErrors {
    let mut c = KanayamaController::new(KanayamaGains::default(), &cfg.robot);
    let e = evaluate(cfg, &mut c, &EvalOptions { seed, ..Default::default() }).unwrap().errors;
    eprintln!("kanayama seed {seed}: {e:?}");
    e
}

const SEEDS: [u64; 3] = [0, 1, 2];

#[test]
fn pd_keeps_the_robot_on_the_circle_without_disturbance() {
    let cfg = clean(TrackingConfig::default());
    for seed in SEEDS {
        let e = run_pd(&cfg, seed);
        // Measured (seeds 0–4): max position error 0.2303 m (the along-track lag
        // d_u U / (K_pu k_x) = 0.25 m of a PD without feed-forward), radius error 0.0453 m.
        assert!(e.max_position < 0.30, "max position error {}", e.max_position);
        assert!(e.radius_error_max < 0.07, "max radius error {}", e.radius_error_max);
        // It does track: the error is steady, not growing (RMS ≈ max).
        assert!(e.max_position - e.rms_position < 0.01);
    }
}

#[test]
fn kanayama_keeps_the_robot_on_the_circle_without_disturbance() {
    let cfg = clean(TrackingConfig::default());
    for seed in SEEDS {
        let e = run_kanayama(&cfg, seed);
        // Measured (seeds 0–4): max position error 0.0002 m, radius error 0.0001 m.
        assert!(e.max_position < 0.005, "max position error {}", e.max_position);
        assert!(e.radius_error_max < 0.005, "max radius error {}", e.radius_error_max);
    }
}

#[test]
fn under_the_default_disturbance_pd_errs_visibly_and_kanayama_does_much_better() {
    let cfg = TrackingConfig::default();
    for seed in SEEDS {
        let (pd, ka) = (run_pd(&cfg, seed), run_kanayama(&cfg, seed));
        // Measured (seeds 0–4): PD RMS position 0.236–0.245 m, max 0.30–0.32 m,
        // radius error RMS 0.060–0.066 m, max 0.104–0.115 m;
        // Kanayama RMS position ≈ 0.007 m, max ≤ 0.0154 m, radius error max ≤ 0.0108 m.
        assert!(pd.rms_position > 0.15 && pd.rms_position < 0.35, "PD rms {}", pd.rms_position);
        assert!(pd.radius_error_max > 0.05 && pd.radius_error_max < 0.2, "PD radius {}", pd.radius_error_max);
        assert!(ka.max_position < 0.03, "Kanayama max {}", ka.max_position);
        assert!(ka.radius_error_max < 0.025, "Kanayama radius {}", ka.radius_error_max);
        assert!(
            ka.rms_position * 10.0 < pd.rms_position,
            "Kanayama {} vs PD {}",
            ka.rms_position,
            pd.rms_position
        );
        // The disturbance makes the PD worse than without it.
        let pd_clean = run_pd(&clean(cfg.clone()), seed);
        assert!(pd.radius_error_max > pd_clean.radius_error_max * 1.5);
    }
}

#[test]
fn both_controllers_track_a_line_and_a_figure_eight() {
    let trajectories = [
        Trajectory::Line { start: [0.0, 0.0], heading: 0.7, speed: 0.5 },
        Trajectory::FigureEight { center: [0.0, 0.0], size: 2.0, period: 40.0 },
    ];
    for tr in trajectories {
        let cfg = TrackingConfig { trajectory: tr.clone(), ..Default::default() };
        let (pd, ka) = (run_pd(&cfg, 0), run_kanayama(&cfg, 0));
        eprintln!("{tr:?}");
        // Measured (seed 0, default disturbance): line — PD max 0.260 m, Kanayama
        // 0.0093 m; figure-eight — PD max 0.268 m, Kanayama 0.0285 m.
        assert!(pd.max_position < 0.5, "{tr:?}: PD max {}", pd.max_position);
        assert!(ka.max_position < 0.05, "{tr:?}: Kanayama max {}", ka.max_position);
    }
}

#[test]
fn evaluate_samples_and_csv() {
    let cfg = TrackingConfig::default();
    let mut c = PdController::new(PdGains::default(), &cfg.robot);
    let opts = EvalOptions { duration: 10.0, convergence_time: 5.0, seed: 3 };
    let ev = evaluate(&cfg, &mut c, &opts).unwrap();
    assert_eq!(ev.samples.len(), 101);
    assert_eq!(ev.samples[0].t, 0.0);
    assert!((ev.samples[100].t - 10.0).abs() < 1e-12);
    assert_eq!(ev.errors.samples, 51);
    // Same seed, same run.
    let mut c2 = PdController::new(PdGains::default(), &cfg.robot);
    assert_eq!(evaluate(&cfg, &mut c2, &opts).unwrap(), ev);
    let s = &ev.samples[50];
    assert!((s.error_x - (s.x_ref - s.x)).abs() < 1e-15);
    // Wheel speed references follow the circle: ω = (U ∓ r b/2)/ρ.
    assert!((s.wheel_left_ref - (0.5 - 0.25 * 0.15) / 0.05).abs() < 1e-12);
    let csv = to_csv(&ev.samples);
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 102);
    assert!(lines[0].starts_with("t,x,y,psi,x_ref,y_ref"));
    assert_eq!(lines[0].split(',').count(), lines[51].split(',').count());
    assert_eq!(lines[51].split(',').next().unwrap().parse::<f64>().unwrap(), s.t);
    // Bad options are errors, not panics.
    let bad = EvalOptions { duration: -1.0, ..Default::default() };
    assert!(evaluate(&cfg, &mut c, &bad).unwrap_err().to_string().contains("duration"));
    let huge = EvalOptions { duration: 1e9, ..Default::default() };
    assert!(evaluate(&cfg, &mut c, &huge).unwrap_err().to_string().contains("at most"));
}
