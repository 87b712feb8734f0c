//! `orchestrator experiment nmf`: laser-scan reduction (docs/paper.md §4) — NMF features
//! against min-pooling into the same number of bins, by relative reconstruction
//! error on held-out NavEnv scans (`roam_plan::scan_reduction::compare_reductions`),
//! for several feature counts. Writes `nmf.csv`, `nmf.svg` and `summary.json`.

use crate::plot::{PlotOptions, Series, line_plot};
use anyhow::{Context, Result};
use roam_plan::scan_reduction::{ReductionComparison, compare_reductions, record_scans};
use roam_sim::nav::{NavConfig, NavEnv, Scene};
use std::path::PathBuf;

#[derive(Debug, Clone)]
pub struct NmfExperiment {
    pub scene: u32,
    pub beams: usize,
    pub features: Vec<usize>,
    pub train_scans: usize,
    pub test_scans: usize,
    pub iters: usize,
    pub seed: u64,
    pub out: PathBuf,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct NmfRow {
    pub features: usize,
    pub nmf_error: f64,
    pub min_pool_error: f64,
}

pub fn run(e: &NmfExperiment) -> Result<Vec<NmfRow>> {
    let cfg = NavConfig { beams: e.beams, ..NavConfig::default() };
    let scene = Scene::builtin(e.scene).map_err(|x| anyhow::anyhow!("--scene {}: {x}", e.scene))?;
    let env = NavEnv::with_scene(cfg, scene).map_err(|x| anyhow::anyhow!("--beams {}: {x}", e.beams))?;
    // Train and test scans come from disjoint episode seeds, one scan every 5 steps.
    let train = record_scans(&env, e.train_scans, e.seed, 5);
    let test = record_scans(&env, e.test_scans, e.seed + 1_000_000, 5);
    let mut rows = Vec::new();
    for &f in &e.features {
        let c: ReductionComparison = compare_reductions(&train, &test, f, e.iters)
            .map_err(|x| anyhow::anyhow!("--features {f}: {x}"))?;
        rows.push(NmfRow { features: f, nmf_error: c.nmf_error, min_pool_error: c.min_pool_error });
    }
    std::fs::create_dir_all(&e.out).with_context(|| format!("creating {}", e.out.display()))?;
    let mut csv = String::from("features,nmf_error,min_pool_error\n");
    for r in &rows {
        csv += &format!("{},{},{}\n", r.features, r.nmf_error, r.min_pool_error);
    }
    let w = |n: &str, t: &str| super::write_file(&e.out.join(n), t);
    w("nmf.csv", &csv)?;
    let pts = |f: fn(&NmfRow) -> f64| rows.iter().map(|r| (r.features as f64, f(r))).collect();
    let series =
        [Series::new("NMF", pts(|r| r.nmf_error)), Series::new("min-pooling", pts(|r| r.min_pool_error))];
    let title = format!("Scan reduction, scene {}, {} beams (held-out scans)", e.scene, e.beams);
    w(
        "nmf.svg",
        &line_plot(&series, &PlotOptions::new(&title, "features (bins)", "relative reconstruction error")),
    )?;
    w("summary.json", &serde_json::to_string_pretty(&rows)?)?;
    Ok(rows)
}
