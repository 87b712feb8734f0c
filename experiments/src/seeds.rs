//! `orchestrator experiment <table1|table2|baseline> --seeds 0,1,2`: one table
//! experiment (`crate::table`) per seed, run side by side on up to `jobs` threads
//! (one seed per thread; the single-process trainer uses one core), each into
//! `<out>/seed<S>/`, and their aggregate: for every variant and figure the value of
//! each seed with the median, min and max, in `<out>/seeds.json` and as a table.
//! A figure a seed does not reach (a threshold never met) counts in `reached`, and
//! the median / min / max are over the seeds that reached it.

use crate::table::{self, TableOverrides, TableReport, TableSpec, VariantResult};
use anyhow::{Result, anyhow};
use serde::Serialize;
use std::path::Path;
use std::sync::Mutex;

/// One figure over the seeds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Aggregate {
    pub figure: String,
    /// Per seed, in the order of `SeedsReport::seeds` (`None`: not reached).
    pub values: Vec<Option<f64>>,
    pub reached: usize,
    pub median: Option<f64>,
    pub min: Option<f64>,
    pub max: Option<f64>,
}

impl Aggregate {
    pub fn new(figure: impl Into<String>, values: Vec<Option<f64>>) -> Self {
        let mut v: Vec<f64> = values.iter().flatten().copied().collect();
        v.sort_by(f64::total_cmp);
        let median = match v.len() {
            0 => None,
            n if n % 2 == 1 => Some(v[n / 2]),
            n => Some((v[n / 2 - 1] + v[n / 2]) / 2.0),
        };
        Aggregate {
            figure: figure.into(),
            reached: v.len(),
            median,
            min: v.first().copied(),
            max: v.last().copied(),
            values,
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct VariantAggregate {
    pub label: String,
    pub figures: Vec<Aggregate>,
}

#[derive(Debug, Clone, Serialize)]
pub struct SeedsReport {
    pub title: String,
    pub seeds: Vec<u64>,
    /// Each seed's own report (its `summary.json`).
    pub per_seed: Vec<TableReport>,
    pub aggregate: Vec<VariantAggregate>,
    pub out: String,
}

/// Runs `one(seed)` for every seed on up to `jobs` threads (each takes the next seed
/// when it is done) and returns the results in the seeds' order; the first failure,
/// named by its seed, fails the whole run. Shared by every `--seeds` runner.
pub fn per_seed<T: Send>(
    seeds: &[u64],
    jobs: usize,
    one: impl Fn(u64) -> Result<T> + Sync,
) -> Result<Vec<T>> {
    if seeds.is_empty() {
        return Err(anyhow!("--seeds is empty: name at least one seed"));
    }
    let next = Mutex::new(0usize);
    let results: Mutex<Vec<Option<Result<T>>>> = Mutex::new((0..seeds.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..jobs.clamp(1, seeds.len()) {
            scope.spawn(|| {
                loop {
                    let i = {
                        let mut n = next.lock().unwrap_or_else(|e| e.into_inner());
                        *n += 1;
                        *n - 1
                    };
                    let Some(&seed) = seeds.get(i) else { break };
                    let r = one(seed);
                    results.lock().unwrap_or_else(|e| e.into_inner())[i] = Some(r);
                }
            });
        }
    });
    let mut out = Vec::with_capacity(seeds.len());
    for (seed, r) in seeds.iter().zip(results.into_inner().unwrap_or_else(|e| e.into_inner())) {
        let r = r.ok_or_else(|| anyhow!("seed {seed}: its thread ended without a result"))?;
        out.push(r.map_err(|e| e.context(format!("seed {seed}")))?);
    }
    Ok(out)
}

/// Runs `spec` once per seed on up to `jobs` threads and aggregates the reports.
pub fn run(
    spec_path: &Path,
    spec: &TableSpec,
    ov: &TableOverrides,
    seeds: &[u64],
    jobs: usize,
    out: &Path,
) -> Result<SeedsReport> {
    let per_seed = per_seed(seeds, jobs, |seed| {
        let ov = TableOverrides { seed: Some(seed), ..ov.clone() };
        table::run(spec_path, spec, &ov, &out.join(format!("seed{seed}")))
    })?;
    let aggregate = aggregate(&per_seed);
    let report = SeedsReport {
        title: spec.title.clone(),
        seeds: seeds.to_vec(),
        per_seed,
        aggregate,
        out: out.display().to_string(),
    };
    crate::write_file(&out.join("seeds.json"), &serde_json::to_string_pretty(&report)?)?;
    Ok(report)
}

/// Every variant's figures over the seeds (variants matched by position).
pub fn aggregate(per_seed: &[TableReport]) -> Vec<VariantAggregate> {
    let Some(first) = per_seed.first() else { return Vec::new() };
    (0..first.variants.len())
        .map(|i| {
            let vs: Vec<&VariantResult> = per_seed.iter().filter_map(|r| r.variants.get(i)).collect();
            let fig = |name: String, f: &dyn Fn(&VariantResult) -> Option<f64>| {
                Aggregate::new(name, vs.iter().map(|v| f(v)).collect())
            };
            let mut figures = Vec::new();
            for (k, (t, _, _)) in first.variants[i].first_reached.iter().enumerate() {
                let pct = 100.0 * t;
                figures.push(fig(format!("first episode >= {pct:.0}%"), &|v| {
                    v.first_reached[k].1.map(|e| e as f64)
                }));
                figures.push(fig(format!("share of later episodes >= {pct:.0}%"), &|v| v.share_staying[k].1));
            }
            figures.push(fig("final success(50)".into(), &|v| Some(v.final_success_rate_50)));
            figures.push(fig("max success(50)".into(), &|v| Some(v.max_success_rate_50)));
            figures.push(fig("final score(50)".into(), &|v| Some(v.final_score_50)));
            figures.push(fig("final steps(50)".into(), &|v| Some(v.final_steps_50)));
            figures.push(fig("steps(50) peak episode".into(), &|v| v.steps_peak.map(|p| p.0 as f64)));
            figures.push(fig("steps(50) peak".into(), &|v| v.steps_peak.map(|p| p.1)));
            figures.push(fig("env steps".into(), &|v| Some(v.env_steps as f64)));
            figures.push(fig("wall s".into(), &|v| Some(v.wall_seconds)));
            VariantAggregate { label: first.variants[i].label.clone(), figures }
        })
        .collect()
}

/// The per-seed values and their median / min / max, one line per figure.
pub fn format_table(r: &SeedsReport) -> String {
    let seeds: Vec<String> = r.seeds.iter().map(|s| format!("seed {s}")).collect();
    let mut s = format!("{} over seeds {:?}\n", r.title, r.seeds);
    let cell = |v: Option<f64>| {
        v.map_or("—".to_string(), |x| if x.abs() < 1.0 { format!("{x:.3}") } else { format!("{x:.1}") })
    };
    for v in &r.aggregate {
        s += &format!("{}\n  {:<36}", v.label, "figure");
        for h in seeds.iter().map(String::as_str).chain(["median", "min", "max", "reached"]) {
            s += &format!(" {h:>9}");
        }
        s.push('\n');
        for f in &v.figures {
            s += &format!("  {:<36}", f.figure);
            for x in f.values.iter().copied().chain([f.median, f.min, f.max]) {
                s += &format!(" {:>9}", cell(x));
            }
            s += &format!(" {:>9}\n", format!("{}/{}", f.reached, f.values.len()));
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_min_max_over_reached_seeds() {
        let a = Aggregate::new("x", vec![Some(3.0), None, Some(1.0), Some(2.0)]);
        assert_eq!((a.reached, a.median, a.min, a.max), (3, Some(2.0), Some(1.0), Some(3.0)));
        let b = Aggregate::new("y", vec![Some(4.0), Some(1.0)]);
        assert_eq!(b.median, Some(2.5));
        let none = Aggregate::new("z", vec![None]);
        assert_eq!((none.reached, none.median), (0, None));
    }
}
