//! `orchestrator experiment table1 | table2 | baseline`: the paper's navigation
//! learning-curve experiments (§5: Table 1 network structures, Table 2 laser
//! dimension, the Scene 2 baseline). One spec file per experiment
//! (`orchestrator/config/experiments/<name>.toml`) names a train config and a list
//! of variants (each a few `--set` overrides and an episode budget); every variant
//! is trained with the `train` machinery into its own run directory, and the
//! experiment writes the paper's three curves (`crate::curves`: sliding-50 score,
//! success rate, steps per episode, and ε where it explores ε-greedily) as
//! `curves.csv` and `score.svg`, `success.svg`, `steps.svg` (`epsilon.svg`), and
//! `summary.json` (first episode reaching each threshold, the share of later
//! episodes staying at or above it, final success rate, the peak of the steps curve).

use crate::curves;
use crate::plot::{PlotOptions, Series, line_plot};
use anyhow::{Context, Result, bail};
use roam_config::Config;
use roam_run::RunDir;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One experiment spec file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableSpec {
    /// Plot title.
    pub title: String,
    /// The train config every variant starts from, relative to the spec file.
    pub base: String,
    /// `--set` overrides applied to every variant (after `base`).
    #[serde(default)]
    pub set: Vec<String>,
    /// Episode budget of a variant that names none.
    pub episodes: u64,
    /// Success rates (0..1) whose first episode the summary reports.
    #[serde(default)]
    pub thresholds: Vec<f64>,
    pub variant: Vec<Variant>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    pub label: String,
    #[serde(default)]
    pub set: Vec<String>,
    pub episodes: Option<u64>,
}

impl TableSpec {
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let spec: Self = toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
        if spec.variant.is_empty() {
            bail!("{}: `variant` is empty, needs at least one [[variant]]", path.display());
        }
        if spec.episodes == 0 {
            bail!("{}: `episodes` = 0, must be >= 1", path.display());
        }
        if let Some(t) = spec.thresholds.iter().find(|t| !(0.0..=1.0).contains(*t)) {
            bail!("{}: `thresholds` contains {t}, each must be in [0, 1]", path.display());
        }
        Ok(spec)
    }
}

/// Command-line overrides of a table run.
#[derive(Debug, Clone, Default)]
pub struct TableOverrides {
    pub episodes: Option<u64>,
    pub seed: Option<u64>,
    /// Applied to every variant, last.
    pub set: Vec<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct VariantResult {
    pub label: String,
    pub episodes: u64,
    pub env_steps: u64,
    pub wall_seconds: f64,
    pub final_success_rate_50: f64,
    pub max_success_rate_50: f64,
    /// Per threshold: `(threshold, first episode reaching it, its env step)`.
    pub first_reached: Vec<(f64, Option<u64>, Option<u64>)>,
    /// Per threshold: the share of the episodes after the first one reaching it
    /// whose sliding rate stays at or above it (`None`: never reached).
    pub share_staying: Vec<(f64, Option<f64>)>,
    pub final_score_50: f64,
    pub final_steps_50: f64,
    /// `(episode, sliding-50 steps)` where the steps curve peaks.
    pub steps_peak: Option<(u64, f64)>,
    pub run_dir: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct TableReport {
    pub title: String,
    pub seed: u64,
    pub variants: Vec<VariantResult>,
    pub out: String,
}

/// `(episode, env_step, success_rate_50)` rows of a run's `episodes.csv` (read as
/// the run directory's typed rows).
pub fn read_success_curve(path: &Path) -> Result<Vec<(u64, u64, f64)>> {
    let rows: Vec<roam_run::EpisodeRow> = roam_run::read_rows(path)?;
    Ok(rows.iter().map(|r| (r.episode, r.env_step, r.success_rate_50)).collect())
}

/// The sliding window counts as reaching a rate only once it holds 50 episodes
/// (a 1-episode window at 100 % is not a 90 % success rate).
pub fn first_reaching(curve: &[(u64, u64, f64)], threshold: f64) -> Option<(u64, u64)> {
    curve.iter().find(|(ep, _, r)| *ep >= 50 && *r >= threshold - 1e-9).map(|(e, s, _)| (*e, *s))
}

/// Trains every variant of `spec` and writes the curves, plot and summary into `out`.
pub fn run(spec_path: &Path, spec: &TableSpec, ov: &TableOverrides, out: &Path) -> Result<TableReport> {
    let base = spec_path.parent().unwrap_or(Path::new(".")).join(&spec.base);
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut csv = curves::COLUMNS.join(",") + "\n";
    let mut plots = CurvePlots::default();
    let mut results = Vec::new();
    let mut seed = 0;
    for (i, v) in spec.variant.iter().enumerate() {
        let episodes = ov.episodes.or(v.episodes).unwrap_or(spec.episodes);
        let mut sets = spec.set.clone();
        sets.extend(v.set.iter().cloned());
        sets.push(format!("run.episodes={episodes}"));
        if let Some(s) = ov.seed {
            sets.push(format!("run.seed={s}"));
        }
        sets.extend(ov.set.iter().cloned());
        let cfg = Config::load(Some(&base), &sets).with_context(|| format!("variant `{}`", v.label))?;
        seed = cfg.run.seed;
        let dir = RunDir::create_or_open(&out.join(format!("variant{i}")))?;
        dir.write_config(&cfg.to_toml()?)?;
        tracing::info!("variant {i} `{}`: {} for {episodes} episodes", v.label, cfg.algo.kind.as_str());
        let (summary, _agent) = crate::train::train_config_run(&cfg, &dir)?;
        let rows: Vec<roam_run::EpisodeRow> = roam_run::read_rows(&dir.episodes_csv_path())?;
        let points = curves::curves(&rows, cfg.trainer_config().epsilon.as_ref());
        csv += &curves::csv_rows(&v.label, &points);
        plots.add(&v.label, &points);
        results.push(variant_result(&v.label, &spec.thresholds, &summary, &points, &dir));
    }
    let write = |name: &str, text: &str| super::write_file(&out.join(name), text);
    write("curves.csv", &csv)?;
    for (name, svg) in plots.render(&spec.title) {
        write(name, &svg)?;
    }
    let report =
        TableReport { title: spec.title.clone(), seed, variants: results, out: out.display().to_string() };
    write("summary.json", &serde_json::to_string_pretty(&report)?)?;
    Ok(report)
}

/// The summary of one trained variant from its curves.
fn variant_result(
    label: &str,
    thresholds: &[f64],
    summary: &roam_rl::trainer::TrainSummary,
    points: &[curves::CurvePoint],
    dir: &RunDir,
) -> VariantResult {
    let first_reached = thresholds
        .iter()
        .map(|t| {
            let f = curves::first_reaching(points, *t);
            (*t, f.map(|p| p.episode), f.map(|p| p.env_step))
        })
        .collect();
    VariantResult {
        label: label.to_string(),
        episodes: summary.episodes,
        env_steps: summary.env_steps,
        wall_seconds: summary.wall_seconds,
        final_success_rate_50: points.last().map_or(0.0, |p| p.success_rate_50),
        max_success_rate_50: points
            .iter()
            .skip(curves::WINDOW - 1)
            .map(|p| p.success_rate_50)
            .fold(0.0, f64::max),
        first_reached,
        share_staying: thresholds.iter().map(|t| (*t, curves::share_staying(points, *t))).collect(),
        final_score_50: points.last().map_or(0.0, |p| p.score_50),
        final_steps_50: points.last().map_or(0.0, |p| p.steps_50),
        steps_peak: curves::steps_peak(points),
        run_dir: dir.path().display().to_string(),
    }
}

/// The series of every curve, one per variant, and their SVGs.
#[derive(Default)]
struct CurvePlots {
    score: Vec<Series>,
    success: Vec<Series>,
    steps: Vec<Series>,
    epsilon: Vec<Series>,
}

impl CurvePlots {
    fn add(&mut self, label: &str, points: &[curves::CurvePoint]) {
        let series = |f: &dyn Fn(&curves::CurvePoint) -> f64| {
            Series::new(label, points.iter().map(|p| (p.episode as f64, f(p))).collect())
        };
        self.score.push(series(&|p| p.score_50));
        self.success.push(series(&|p| p.success_rate_50));
        self.steps.push(series(&|p| p.steps_50));
        if points.iter().any(|p| p.epsilon.is_some()) {
            self.epsilon.push(series(&|p| p.epsilon.unwrap_or(0.0)));
        }
    }

    /// `(file name, SVG)` of each curve (ε only when a variant explores ε-greedily).
    fn render(&self, title: &str) -> Vec<(&'static str, String)> {
        let plot = |series: &[Series], y: &str, range: Option<(f64, f64)>| {
            let mut o = PlotOptions::new(title, "episode", y);
            o.y_range = range;
            line_plot(series, &o)
        };
        let mut out = vec![
            ("score.svg", plot(&self.score, "average score per episode (sliding 50)", None)),
            ("success.svg", plot(&self.success, "success rate (sliding 50 episodes)", Some((0.0, 1.0)))),
            ("steps.svg", plot(&self.steps, "average steps per episode (sliding 50)", None)),
        ];
        if !self.epsilon.is_empty() {
            out.push(("epsilon.svg", plot(&self.epsilon, "epsilon", Some((0.0, 1.0)))));
        }
        out
    }
}

pub fn format_table(r: &TableReport) -> String {
    let mut s = format!("{} (seed {})\n", r.title, r.seed);
    for v in &r.variants {
        s += &format!(
            "{:<28} episodes {:>5}  steps {:>8}  final {:>5.1}%  max {:>5.1}%  {:>7.1} s",
            v.label,
            v.episodes,
            v.env_steps,
            100.0 * v.final_success_rate_50,
            100.0 * v.max_success_rate_50,
            v.wall_seconds
        );
        for ((t, ep, st), (_, share)) in v.first_reached.iter().zip(&v.share_staying) {
            match (ep, st) {
                (Some(e), Some(st)) => s += &format!("  {:.0}% at episode {e} (step {st})", 100.0 * t),
                _ => s += &format!("  {:.0}% not reached", 100.0 * t),
            }
            if let Some(sh) = share {
                s += &format!(", then >= {:.0}% for {:.1}% of the rest", 100.0 * t, 100.0 * sh);
            }
        }
        if let Some((e, n)) = v.steps_peak {
            s += &format!("  steps peak {n:.0} at episode {e}");
        }
        s.push('\n');
    }
    s
}

/// Resolves `orchestrator/config/experiments/<name>.toml` (or `--config`).
pub fn spec_path(name: &str, explicit: Option<&Path>) -> PathBuf {
    explicit.map_or_else(
        || Path::new(crate::CONFIG_DIR).join("experiments").join(format!("{name}.toml")),
        Path::to_path_buf,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn threshold_needs_a_full_window() {
        let c = vec![(1, 10, 1.0), (50, 500, 0.88), (51, 510, 0.9), (52, 520, 0.92)];
        assert_eq!(first_reaching(&c, 0.9), Some((51, 510)));
        assert_eq!(first_reaching(&c, 0.95), None);
    }
}
