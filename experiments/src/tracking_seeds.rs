//! `orchestrator experiment tracking --seeds 0,1,2`: one tracking experiment
//! ([`crate::tracking::run`]) per seed, side by side on up to `jobs` threads (the
//! single-process trainer uses one core), each into `<out>/seed<S>/` with its own
//! training and evaluation seed, and their aggregate — per controller and figure,
//! each seed's value with the median, min and max ([`crate::seeds::Aggregate`]) —
//! in `<out>/seeds.json`, `<out>/seeds.csv` and as a table.

use crate::seeds::Aggregate;
use crate::tracking::{ControllerResult, TrackingExperiment, TrackingReport};
use anyhow::{Result, anyhow};
use serde::Serialize;
use std::fmt::Write;
use std::path::Path;

/// The figures aggregated per controller: name and how to read it.
type Figure = (&'static str, fn(&ControllerResult) -> f64);

const FIGURES: [Figure; 8] = [
    ("rms_position", |c| c.errors.rms_position),
    ("max_position", |c| c.errors.max_position),
    ("radius_error_rms", |c| c.errors.radius_error_rms),
    ("wheel_error_rms", |c| c.vibration.wheel_error_rms),
    ("wheel_accel_reversals_per_s", |c| c.vibration.wheel_accel_reversals_per_s),
    ("command_reversals_per_s", |c| c.vibration.command_reversals_per_s),
    ("wheel_error_high_freq_share", |c| c.vibration.wheel_error_high_freq_share),
    ("total_reward", |c| c.total_reward),
];

#[derive(Debug, Clone, Serialize)]
pub struct ControllerAggregate {
    pub controller: String,
    pub figures: Vec<Aggregate>,
}

#[derive(Debug, Clone, Serialize)]
pub struct TrackingSeedsReport {
    pub seeds: Vec<u64>,
    pub per_seed: Vec<TrackingReport>,
    pub aggregate: Vec<ControllerAggregate>,
    pub out: String,
}

/// Runs `make(seed)`'s experiment for every seed on up to `jobs` threads and
/// aggregates the reports.
pub fn run(
    make: &(dyn Fn(u64) -> Result<TrackingExperiment> + Sync),
    seeds: &[u64],
    jobs: usize,
    out: &Path,
) -> Result<TrackingSeedsReport> {
    if seeds.is_empty() {
        return Err(anyhow!("--seeds is empty: name at least one seed"));
    }
    std::fs::create_dir_all(out).map_err(|e| anyhow!("creating {}: {e}", out.display()))?;
    let per_seed =
        crate::seeds::per_seed(seeds, jobs, |seed| make(seed).and_then(|e| crate::tracking::run(&e)))?;
    let report = TrackingSeedsReport {
        seeds: seeds.to_vec(),
        aggregate: aggregate(&per_seed),
        per_seed,
        out: out.display().to_string(),
    };
    crate::write_file(&out.join("seeds.json"), &serde_json::to_string_pretty(&report)?)?;
    crate::write_file(&out.join("seeds.csv"), &to_csv(&report))?;
    Ok(report)
}

/// Every controller's figures over the seeds (controllers matched by position).
pub fn aggregate(per_seed: &[TrackingReport]) -> Vec<ControllerAggregate> {
    let Some(first) = per_seed.first() else { return Vec::new() };
    (0..first.results.len())
        .map(|i| ControllerAggregate {
            controller: first.results[i].controller.clone(),
            figures: FIGURES
                .iter()
                .map(|(name, f)| {
                    Aggregate::new(*name, per_seed.iter().map(|r| r.results.get(i).map(f)).collect())
                })
                .collect(),
        })
        .collect()
}

/// `controller,figure,seed<S>…,median,min,max`, one row per controller and figure.
pub fn to_csv(r: &TrackingSeedsReport) -> String {
    let mut s = String::from("controller,figure");
    for seed in &r.seeds {
        let _ = write!(s, ",seed{seed}");
    }
    s.push_str(",median,min,max\n");
    let cell = |v: Option<f64>| v.map_or(String::new(), |x| x.to_string());
    for c in &r.aggregate {
        for f in &c.figures {
            let _ = write!(s, "{},{}", c.controller, f.figure);
            for v in f.values.iter().copied().chain([f.median, f.min, f.max]) {
                let _ = write!(s, ",{}", cell(v));
            }
            s.push('\n');
        }
    }
    s
}

/// The per-seed values and their median / min / max, one line per controller and figure.
pub fn format_table(r: &TrackingSeedsReport) -> String {
    let mut s = format!("tracking over seeds {:?}\n{:<22} {:<28}", r.seeds, "controller", "figure");
    for h in r.seeds.iter().map(|x| format!("seed {x}")).chain(["median", "min", "max"].map(String::from)) {
        let _ = write!(s, " {h:>9}");
    }
    s.push('\n');
    let cell = |v: Option<f64>| v.map_or("—".to_string(), |x| format!("{x:.4}"));
    for c in &r.aggregate {
        for f in &c.figures {
            let _ = write!(s, "{:<22} {:<28}", c.controller, f.figure);
            for v in f.values.iter().copied().chain([f.median, f.min, f.max]) {
                let _ = write!(s, " {:>9}", cell(v));
            }
            s.push('\n');
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use roam_sim::tracking::{TrackingErrors, Vibration};

    fn report(seed: u64, rms: f64) -> TrackingReport {
        let c = ControllerResult {
            controller: "PD".into(),
            errors: TrackingErrors { rms_position: rms, ..Default::default() },
            vibration: Vibration { wheel_error_rms: 2.0 * rms, ..Default::default() },
            total_reward: 0.0,
            updates_during_run: 0,
        };
        TrackingReport {
            seed,
            train_steps: 0,
            train_wall_seconds: 0.0,
            eval_seed: seed,
            duration: 60.0,
            convergence_time: 30.0,
            results: vec![c],
            out: String::new(),
        }
    }

    #[test]
    fn aggregate_and_csv_columns() {
        let per_seed = vec![report(0, 0.3), report(1, 0.1), report(2, 0.2)];
        let agg = aggregate(&per_seed);
        assert_eq!(agg.len(), 1);
        let rms = &agg[0].figures[0];
        assert_eq!(
            (rms.figure.as_str(), rms.median, rms.min, rms.max),
            ("rms_position", Some(0.2), Some(0.1), Some(0.3))
        );
        assert_eq!(agg[0].figures[3].median, Some(0.4));
        let r = TrackingSeedsReport { seeds: vec![0, 1, 2], per_seed, aggregate: agg, out: String::new() };
        let csv = to_csv(&r);
        let mut lines = csv.lines();
        assert_eq!(lines.next(), Some("controller,figure,seed0,seed1,seed2,median,min,max"));
        assert_eq!(lines.next(), Some("PD,rms_position,0.3,0.1,0.2,0.2,0.1,0.3"));
        assert_eq!(csv.lines().count(), 1 + FIGURES.len());
    }
}
