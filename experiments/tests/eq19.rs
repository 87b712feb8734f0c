//! The curves a navigation experiment writes (`curves.csv`, the SVGs) have the
//! paper's columns and agree with the run's episodes (and its TensorBoard events
//! with its CSV files, read back by TensorBoard's own reader), on a short run of eq. 19 with
//! the baseline's constants (orchestrator/config/experiments/baseline.toml, variant 0:
//! R_s = 200, R_m = −0.3, R_f = −100, 200 steps, a timeout a failure) on Scene 1.
//!
//!
//! And eq. 19 learns Scene 1 in 20,000 steps with 5-step returns (`replay.n_step =
//! 5`), not with one-step ones. Measured on seeds 0–5 (docs/results.md, "n-step
//! returns"): final sliding-50 success 36 / 70 / 54 / 62 / 54 / 56 % with n = 5
//! against 0 / 4 / 0 / 2 / 4 / 6 % with n = 1; the test asserts >= 25 % and <= 10 %
//! on seed 0, the lowest of the six with n = 5.

use roam_experiments::curves::COLUMNS;
use roam_experiments::table::{self, TableOverrides, TableSpec};
use roam_tests::{check_tensorboard_against_csvs, scratch as tmp};
use std::path::Path;

const STEPS: u64 = 1500;

/// A one-variant spec: Scene 1, the baseline's eq. 19 variant, `STEPS` env steps.
fn spec(dir: &Path) -> std::path::PathBuf {
    let baseline = table::spec_path("baseline", None);
    let b = TableSpec::load(&baseline).unwrap();
    let eq19 = &b.variant[0];
    assert!(
        eq19.set.iter().any(|s| s == "env.nav.progress_weight=0"),
        "variant 0 is eq. 19 alone: {:?}",
        eq19.set
    );
    let base = Path::new(roam_experiments::CONFIG_DIR).join("nav_scene1.toml");
    let quoted: Vec<String> = eq19.set.iter().map(|s| format!("{s:?}")).collect();
    let text = format!(
        "title = \"eq19\"\nbase = {:?}\nset = [\"run.steps={STEPS}\", \"run.eval_every=0\", \
         \"run.eval_episodes=20\", \"run.checkpoint=false\"]\nepisodes = 100000\n\
         thresholds = [0.5]\n[[variant]]\nlabel = \"eq19\"\nset = [{}]\n",
        base.display().to_string(),
        quoted.join(", ")
    );
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join("eq19.toml");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn curves_of_eq19_on_scene1_have_the_papers_columns() {
    let dir = tmp("eq19");
    let path = spec(&dir);
    let s = TableSpec::load(&path).unwrap();
    let out = dir.join("out");
    let r = table::run(&path, &s, &TableOverrides { seed: Some(0), ..Default::default() }, &out).unwrap();
    let v = &r.variants[0];
    eprintln!("eq19 scene 1, {STEPS} steps, seed 0: {v:?}");
    // Curves: the paper's columns, one row per episode, sliding means of episodes.csv.
    let csv = std::fs::read_to_string(out.join("curves.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next().unwrap().split(',').collect::<Vec<_>>(), COLUMNS);
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len() as u64, v.episodes);
    assert!(rows.iter().all(|r| r.len() == COLUMNS.len() && r[6].is_empty()), "no ε without ε-greedy");
    for name in ["score.svg", "success.svg", "steps.svg"] {
        assert!(out.join(name).is_file(), "{name}");
    }
    let last: Vec<f64> = rows.last().unwrap()[3..6].iter().map(|x| x.parse().unwrap()).collect();
    assert!((last[1] - v.final_success_rate_50).abs() < 1e-3 && (last[0] - v.final_score_50).abs() < 1e-3);
    // Each row's steps_50 is the mean length of the last <= 50 episodes of episodes.csv.
    let eps: Vec<roam_run::EpisodeRow> =
        roam_run::read_rows(&Path::new(&v.run_dir).join("episodes.csv")).unwrap();
    let tail = &eps[eps.len().saturating_sub(50)..];
    let mean_len = tail.iter().map(|e| e.length as f64).sum::<f64>() / tail.len() as f64;
    assert!((last[2] - mean_len).abs() < 0.01, "steps_50 {} vs episodes.csv {mean_len}", last[2]);
    assert!(eps.iter().all(|e| e.length <= 200), "the 200-step limit holds");
    // The experiment's run directory has TensorBoard's view of the same rows.
    let (episodes, learner_rows) = check_tensorboard_against_csvs(Path::new(&v.run_dir));
    assert_eq!(episodes, eps.len(), "one point per episodes.csv row");
    assert!(learner_rows > 0, "learner.csv rows as TensorBoard scalars");
}

#[test]
fn eq19_learns_scene1_in_20000_steps_with_5_step_returns_and_not_with_one_step() {
    let dir = tmp("eq19-nstep");
    let path = spec(&dir);
    let s = TableSpec::load(&path).unwrap();
    let success = |n: usize| {
        let set = vec!["run.steps=20000".to_string(), format!("replay.n_step={n}")];
        let o = TableOverrides { seed: Some(0), set, ..Default::default() };
        let r = table::run(&path, &s, &o, &dir.join(format!("n{n}"))).unwrap();
        let v = &r.variants[0];
        eprintln!("eq19 scene 1, 20000 steps, seed 0, n = {n}: {v:?}");
        assert_eq!(v.env_steps, 20_000);
        v.final_success_rate_50
    };
    let (five, one) = (success(5), success(1));
    assert!(five >= 0.25, "5-step returns: sliding-50 success {five} (measured 0.36 on seed 0)");
    assert!(one <= 0.10, "one-step returns: sliding-50 success {one} (measured 0.0 on seed 0)");
}
