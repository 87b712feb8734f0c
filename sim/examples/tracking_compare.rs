//! Compares the PD and Kanayama tracking controllers on the paper's circle, with
//! and without the default disturbance, over seeds 0–4; prints a Markdown table of
//! the errors and, given a folder, writes each seed-0 run as CSV (paper Figs. 12–17).
//!
//! `cargo run --release -p roam-sim --example tracking_compare [-- OUT_DIR]`

use roam_sim::tracking::{
    Disturbance, EvalOptions, KanayamaController, KanayamaGains, PdController, PdGains, TrackingConfig,
    TrackingController, evaluate, summarize_whole_run, to_csv,
};

fn main() {
    let out_dir = std::env::args().nth(1);
    println!(
        "| controller | disturbance | RMS position [m] | max position [m] | RMS radius error [m] | max radius error [m] | max |x err| whole run [m] | max |y err| whole run [m] |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for disturbed in [false, true] {
        let mut cfg = TrackingConfig::default();
        if !disturbed {
            cfg.disturbance = Disturbance::none();
        }
        for name in ["PD", "Kanayama"] {
            let mut acc = [0f64; 6];
            let seeds = 0..5u64;
            let n = seeds.clone().count() as f64;
            for seed in seeds {
                let mut c: Box<dyn TrackingController> = match name {
                    "PD" => Box::new(PdController::new(PdGains::default(), &cfg.robot)),
                    _ => Box::new(KanayamaController::new(KanayamaGains::default(), &cfg.robot)),
                };
                let opts = EvalOptions { seed, ..Default::default() };
                let ev = evaluate(&cfg, c.as_mut(), &opts).expect("valid config");
                let (e, whole) = (ev.errors, summarize_whole_run(&ev.samples));
                acc[0] += e.rms_position / n;
                acc[1] = acc[1].max(e.max_position);
                acc[2] += e.radius_error_rms / n;
                acc[3] = acc[3].max(e.radius_error_max);
                acc[4] = acc[4].max(whole.max_x);
                acc[5] = acc[5].max(whole.max_y);
                if let (Some(dir), 0) = (&out_dir, seed) {
                    let tag = if disturbed { "disturbed" } else { "clean" };
                    let path = format!("{dir}/{}_{tag}.csv", name.to_lowercase());
                    std::fs::write(&path, to_csv(&ev.samples)).expect("write csv");
                }
            }
            println!(
                "| {name} | {} | {:.4} | {:.4} | {:.4} | {:.4} | {:.3} | {:.3} |",
                if disturbed { "default" } else { "none" },
                acc[0],
                acc[1],
                acc[2],
                acc[3],
                acc[4],
                acc[5]
            );
        }
    }
}
