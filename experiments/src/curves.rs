//! The paper's three learning curves of a navigation run (§5, Figs. 3–5, 6, 8, 10):
//! average score per episode, success rate and average steps per episode, each a
//! sliding average over the last 50 episodes (fewer at the start), plus ε per
//! episode where the run explores ε-greedily (Fig. 2). Pure: rows in, rows out;
//! `table` writes them as CSV and SVG.
//!
//! ε is not logged by the trainer: it is a function of the episode alone
//! (`EpsilonConfig::epsilon_at`, one env), so it is computed from the run's config.

use roam_rl::epsilon::EpsilonConfig;
use roam_run::EpisodeRow;
use serde::Serialize;

/// The sliding window of the paper's figures.
pub const WINDOW: usize = 50;

/// Columns of `curves.csv` (one row per variant and episode).
pub const COLUMNS: &[&str] =
    &["variant", "episode", "env_step", "score_50", "success_rate_50", "steps_50", "epsilon"];

/// One episode's point on every curve.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CurvePoint {
    pub episode: u64,
    pub env_step: u64,
    /// Mean return of the last ≤ 50 episodes.
    pub score_50: f64,
    /// Successes among the last ≤ 50 episodes.
    pub success_rate_50: f64,
    /// Mean length (steps) of the last ≤ 50 episodes.
    pub steps_50: f64,
    /// ε during this episode (`None` without ε-greedy exploration).
    pub epsilon: Option<f64>,
}

/// The curves of one run's episodes, in order.
pub fn curves(rows: &[EpisodeRow], epsilon: Option<&EpsilonConfig>) -> Vec<CurvePoint> {
    let mut out = Vec::with_capacity(rows.len());
    for (i, r) in rows.iter().enumerate() {
        let w = &rows[(i + 1).saturating_sub(WINDOW)..=i];
        let n = w.len() as f64;
        out.push(CurvePoint {
            episode: r.episode,
            env_step: r.env_step,
            score_50: w.iter().map(|x| x.episode_return).sum::<f64>() / n,
            success_rate_50: w.iter().filter(|x| x.outcome == "success").count() as f64 / n,
            steps_50: w.iter().map(|x| x.length as f64).sum::<f64>() / n,
            epsilon: epsilon.map(|e| e.epsilon_at(i as u64)),
        });
    }
    out
}

/// `curves.csv` rows of one variant (label commas become `;`).
pub fn csv_rows(label: &str, points: &[CurvePoint]) -> String {
    let label = label.replace(',', ";");
    let mut s = String::new();
    for p in points {
        let eps = p.epsilon.map_or(String::new(), |e| format!("{e:.6}"));
        s += &format!(
            "{label},{},{},{:.4},{:.4},{:.2},{eps}\n",
            p.episode, p.env_step, p.score_50, p.success_rate_50, p.steps_50
        );
    }
    s
}

/// The first full-window episode whose success rate is ≥ `threshold`.
pub fn first_reaching(points: &[CurvePoint], threshold: f64) -> Option<&CurvePoint> {
    points.iter().skip(WINDOW - 1).find(|p| p.success_rate_50 >= threshold - 1e-9)
}

/// The share of the episodes after the first one at ≥ `threshold` whose sliding
/// success rate stays ≥ `threshold` (the paper: "stays above 80 %"); `None` when
/// the threshold is never reached or nothing follows it.
pub fn share_staying(points: &[CurvePoint], threshold: f64) -> Option<f64> {
    let first = first_reaching(points, threshold)?.episode;
    let after: Vec<_> = points.iter().filter(|p| p.episode > first).collect();
    if after.is_empty() {
        return None;
    }
    let kept = after.iter().filter(|p| p.success_rate_50 >= threshold - 1e-9).count();
    Some(kept as f64 / after.len() as f64)
}

/// The episode with the largest sliding mean length, and that mean (the paper:
/// steps rise then fall, peaking near episode 200).
pub fn steps_peak(points: &[CurvePoint]) -> Option<(u64, f64)> {
    points
        .iter()
        .skip(WINDOW - 1)
        .max_by(|a, b| a.steps_50.total_cmp(&b.steps_50))
        .map(|p| (p.episode, p.steps_50))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(episode: u64, ret: f64, length: u32, outcome: &str) -> EpisodeRow {
        EpisodeRow {
            env_step: episode * 10,
            actor: 0,
            episode,
            episode_return: ret,
            length,
            outcome: outcome.into(),
            success_rate_50: 0.0,
            policy_version: 0,
            wall_time_s: 0.0,
        }
    }

    #[test]
    fn sliding_means_threshold_and_share() {
        // 60 failures, then successes: the window fills with successes from episode 61.
        let rows: Vec<_> = (1..=200)
            .map(|e| if e <= 60 { row(e, -100.0, 300, "timeout") } else { row(e, 50.0, 100, "success") })
            .collect();
        let eps = EpsilonConfig::default();
        let c = curves(&rows, Some(&eps));
        assert_eq!((c[0].score_50, c[0].steps_50, c[0].success_rate_50), (-100.0, 300.0, 0.0));
        assert_eq!(c[0].epsilon, Some(1.0));
        assert!((c[1].epsilon.unwrap() - 0.96).abs() < 1e-6);
        // Episode 100: window 51..=100 holds 10 failures and 40 successes.
        let p = &c[99];
        assert!((p.success_rate_50 - 0.8).abs() < 1e-12);
        assert!((p.score_50 - (10.0 * -100.0 + 40.0 * 50.0) / 50.0).abs() < 1e-9);
        assert!((p.steps_50 - (10.0 * 300.0 + 40.0 * 100.0) / 50.0).abs() < 1e-9);
        assert_eq!(first_reaching(&c, 0.8).unwrap().episode, 100);
        assert_eq!(share_staying(&c, 0.8), Some(1.0));
        assert_eq!(share_staying(&c, 1.01), None);
        assert_eq!(steps_peak(&c).unwrap(), (60, 300.0));
        let text = csv_rows("a,b", &c[..1]);
        assert_eq!(text, "a;b,1,10,-100.0000,0.0000,300.00,1.000000\n");
        assert_eq!(text.trim_end().split(',').count(), COLUMNS.len());
        assert!(curves(&rows, None)[0].epsilon.is_none());
    }
}
