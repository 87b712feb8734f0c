//! Reading a run's TensorBoard event file back with TensorBoard's own readers
//! (`tests/python/read_events.py`, the tests' Python) and holding it to the run's
//! CSV files: every `episodes.csv` row is one point of each episode tag at its
//! `env_step`, every `learner.csv` row one point of each learner tag at its
//! `updates`, in order, nothing more (so a resumed run shows no point twice), and
//! TensorBoard's accumulator shows exactly what was written.

use std::collections::BTreeMap;
use std::path::Path;

use crate::python::{python, python_command, workspace_root};

/// `tag → [(step, value, wall_time)]` in file order.
pub type Scalars = BTreeMap<String, Vec<(i64, f64, f64)>>;

/// The run's scalars as TensorBoard's `EventFileLoader` reads them, and as its
/// `EventAccumulator` would show them (`tag → [(step, value)]`).
pub fn tensorboard_scalars(run_dir: &Path) -> (Scalars, BTreeMap<String, Vec<(i64, f64)>>) {
    let script = workspace_root().join("tests/python/read_events.py");
    let o = python_command()
        .arg(&script)
        .arg(run_dir)
        .output()
        .unwrap_or_else(|e| panic!("starting {}: {e}", python().display()));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success(),
        "{} {} failed ({}):\n{stderr}",
        script.display(),
        run_dir.display(),
        o.status
    );
    let json: serde_json::Value = serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("read_events.py printed no JSON ({e}):\n{stderr}"));
    let num = |v: &serde_json::Value| v.as_f64().expect("a number");
    let mut raw = Scalars::new();
    for (tag, points) in json["raw"].as_object().expect("raw") {
        let p = points.as_array().unwrap().iter().map(|p| (num(&p[0]) as i64, num(&p[1]), num(&p[2])));
        raw.insert(tag.clone(), p.collect());
    }
    let mut shown = BTreeMap::new();
    for (tag, points) in json["shown"].as_object().expect("shown") {
        let p = points.as_array().unwrap().iter().map(|p| (num(&p[0]) as i64, num(&p[1])));
        shown.insert(tag.clone(), p.collect::<Vec<_>>());
    }
    (raw, shown)
}

/// A CSV file of the run as `column → values` (empty strings kept).
fn columns(path: &Path) -> BTreeMap<String, Vec<String>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    let mut cols: BTreeMap<String, Vec<String>> = header.iter().map(|h| (h.to_string(), vec![])).collect();
    for line in lines {
        for (h, v) in header.iter().zip(line.split(',')) {
            cols.get_mut(*h).unwrap().push(v.to_owned());
        }
    }
    cols
}

/// Asserts that `points` are `(step, value)` of the rows, in order, values equal
/// after rounding to f32 (within `tol` where the CSV rounds its text).
fn assert_points(tag: &str, points: &[(i64, f64, f64)], steps: &[String], values: &[String], tol: f64) {
    let expected: Vec<(i64, f64)> = steps
        .iter()
        .zip(values)
        .filter(|(_, v)| !v.is_empty())
        .map(|(s, v)| (s.parse().unwrap(), f64::from(v.parse::<f64>().unwrap() as f32)))
        .collect();
    // The event holds an f32; JSON carries it as a decimal, so compare as f32 again.
    let got: Vec<(i64, f64)> = points.iter().map(|p| (p.0, f64::from(p.1 as f32))).collect();
    assert_eq!(got.len(), expected.len(), "{tag}: {} points, the CSV has {} rows", got.len(), expected.len());
    for (i, (g, e)) in got.iter().zip(&expected).enumerate() {
        assert!(g.0 == e.0 && (g.1 - e.1).abs() <= tol, "{tag} point {i}: {g:?}, the CSV row says {e:?}");
    }
}

/// Holds the run's event file to its `episodes.csv` and `learner.csv`; returns the
/// number of episode and learner points checked.
pub fn check_tensorboard_against_csvs(run_dir: &Path) -> (usize, usize) {
    let (raw, shown) = tensorboard_scalars(run_dir);
    let none = Vec::new();
    let get = |tag: &str| raw.get(tag).unwrap_or(&none);
    let ep = columns(&run_dir.join("episodes.csv"));
    let step = &ep["env_step"];
    assert_points("episode/return", get("episode/return"), step, &ep["return"], 0.0);
    assert_points("episode/length", get("episode/length"), step, &ep["length"], 0.0);
    // success_rate_50 is written with 4 decimals.
    assert_points(
        "episode/success_rate_50",
        get("episode/success_rate_50"),
        step,
        &ep["success_rate_50"],
        6e-5,
    );
    let le = columns(&run_dir.join("learner.csv"));
    let step = &le["updates"];
    assert_points("learner/critic_loss", get("learner/critic_loss"), step, &le["critic_loss"], 0.0);
    assert_points("learner/actor_loss", get("learner/actor_loss"), step, &le["actor_loss"], 0.0);
    assert_points("learner/q_mean", get("learner/q_mean"), step, &le["q_mean"], 0.0);
    // updates_per_s is written with 1 decimal.
    assert_points("learner/updates_per_s", get("learner/updates_per_s"), step, &le["updates_per_s"], 0.051);
    assert_points("learner/replay_size", get("learner/replay_size"), step, &le["replay_size"], 0.0);
    assert_points("learner/env_steps", get("learner/env_steps"), step, &le["env_step"], 0.0);
    let lag = get("learner/policy_lag");
    assert_eq!(lag.len(), step.len(), "one policy_lag per learner.csv row: {lag:?}");
    assert!(lag.iter().all(|p| p.1.is_finite() && p.1 >= 0.0), "policy lag: {lag:?}");
    check_env_steps_per_s(get("learner/env_steps"), get("learner/env_steps_per_s"));
    let mut tags: Vec<&str> = raw.keys().map(String::as_str).collect();
    tags.retain(|t| !t.starts_with("episode/") && !t.starts_with("learner/"));
    assert!(tags.is_empty(), "unexpected tags {tags:?}");
    for (tag, points) in &raw {
        let written: Vec<(i64, f64)> = points.iter().map(|p| (p.0, p.1)).collect();
        assert_eq!(shown.get(tag), Some(&written), "{tag}: TensorBoard shows other points than were written");
    }
    (ep["episode"].len(), le["updates"].len())
}

/// `env_steps_per_s` at a learner step is Δenv steps / Δwall time since the learner
/// point before it (absent at a process's first point).
fn check_env_steps_per_s(env_steps: &[(i64, f64, f64)], rates: &[(i64, f64, f64)]) {
    assert!(
        env_steps.len() < 2 || !rates.is_empty(),
        "no learner/env_steps_per_s among {} points",
        env_steps.len()
    );
    for r in rates {
        let i = env_steps.iter().position(|p| p.0 == r.0).expect("a rate at a learner step");
        assert!(i > 0, "a rate at the first learner point {r:?}");
        let (a, b) = (env_steps[i - 1], env_steps[i]);
        let expected = (b.1 - a.1) / (b.2 - a.2);
        assert!(
            (r.1 - expected).abs() <= 1e-3 * expected.abs().max(1.0),
            "env_steps_per_s {r:?}, expected {expected}"
        );
    }
}
