//! Compares the PD and Kanayama tracking controllers on the paper's circle, with
//! and without the default disturbance, over several seeds; prints the errors and
//! optionally writes the samples as CSV.
//!
//! `cargo run --release -p roam-sim --example tracking_compare [-- OUT_DIR]`

use roam_sim::tracking::{
    Disturbance, EvalOptions, KanayamaController, KanayamaGains, PdController, PdGains, TrackingConfig,
    TrackingController, evaluate, to_csv,
};

fn main() {
    let out_dir = std::env::args().nth(1);
    for disturbed in [false, true] {
        let mut cfg = TrackingConfig::default();
        if !disturbed {
            cfg.disturbance = Disturbance::none();
        }
        for name in ["pd", "kanayama"] {
            let mut worst = roam_sim::tracking::TrackingErrors::default();
            for seed in 0..5 {
                let mut c: Box<dyn TrackingController> = match name {
                    "pd" => Box::new(PdController::new(PdGains::default(), &cfg.robot)),
                    _ => Box::new(KanayamaController::new(KanayamaGains::default(), &cfg.robot)),
                };
                let opts = EvalOptions { seed, ..Default::default() };
                let ev = evaluate(&cfg, c.as_mut(), &opts).expect("valid config");
                let e = ev.errors;
                println!(
                    "{name:9} disturbed={disturbed:5} seed={seed} rms_pos={:.4} max_pos={:.4} max_x={:.4} max_y={:.4} \
                     radius rms={:.4} max={:.4} mean={:+.4} wheelL={:.3} wheelR={:.3} reward={:.1}",
                    e.rms_position,
                    e.max_position,
                    e.max_x,
                    e.max_y,
                    e.radius_error_rms,
                    e.radius_error_max,
                    e.radius_error_mean,
                    e.wheel_left_rms,
                    e.wheel_right_rms,
                    ev.total_reward
                );
                worst.max_position = worst.max_position.max(e.max_position);
                worst.radius_error_max = worst.radius_error_max.max(e.radius_error_max);
                if let (Some(dir), 0) = (&out_dir, seed) {
                    let path = format!("{dir}/{name}_{}.csv", if disturbed { "disturbed" } else { "clean" });
                    std::fs::write(&path, to_csv(&ev.samples)).expect("write csv");
                }
            }
            println!(
                "{name:9} disturbed={disturbed:5} WORST max_pos={:.4} radius_max={:.4}",
                worst.max_position, worst.radius_error_max
            );
        }
    }
}
