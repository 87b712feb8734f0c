//! The experiment commands end to end on tiny budgets (seconds): they run through
//! the real command line, and their CSV, SVG and JSON outputs exist and parse.

use clap::Parser;
use roam_experiments as experiments;
use roam_orchestrator::cli::{Cli, Command};
use roam_tests::scratch as tmp;
use std::path::Path;

fn run(args: &[&str]) {
    let cli = Cli::try_parse_from(args).unwrap();
    let Command::Experiment(a) = cli.command else { panic!("not an experiment command") };
    experiments::run(a.into_experiment()).unwrap();
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn assert_svg(path: &Path) {
    let s = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        s.starts_with("<svg") && s.trim_end().ends_with("</svg>") && s.contains("<path"),
        "{}",
        path.display()
    );
}

/// Small networks and no-wait learning so a few hundred steps do a few updates.
const TINY: [&str; 10] = [
    "--set",
    "network.hidden=[8,8]",
    "--set",
    "replay.min_size=64",
    "--set",
    "run.random_steps=64",
    "--set",
    "algo.td3.batch_size=32",
    "--set",
    "run.eval_episodes=1",
];

#[test]
fn tracking_experiment_runs_end_to_end() {
    let out = tmp("tracking");
    let o = out.to_str().unwrap();
    let mut args = vec!["orchestrator", "experiment", "tracking", "--steps", "300", "--duration", "4"];
    args.extend(["--convergence-time", "2", "--out", o, "--seed", "1"]);
    args.extend(TINY);
    run(&args);
    let s = json(&out.join("summary.json"));
    let names: Vec<&str> =
        s["results"].as_array().unwrap().iter().map(|r| r["controller"].as_str().unwrap()).collect();
    assert_eq!(names, ["TD3", "TD3-online", "TD3-online-explore", "PD", "PD-cascade", "Kanayama"]);
    for r in s["results"].as_array().unwrap() {
        assert!(r["rms_position"].as_f64().unwrap().is_finite());
        assert!(r["max_position"].as_f64().unwrap() >= r["rms_position"].as_f64().unwrap());
    }
    for c in ["td3", "td3-online", "td3-online-explore", "pd", "pd-cascade", "kanayama"] {
        let csv = std::fs::read_to_string(out.join(format!("tracking_{c}.csv"))).unwrap();
        // Header + the start sample + 40 control periods of 0.1 s.
        assert_eq!(csv.lines().count(), 1 + 1 + 40, "{c}");
        assert!(csv.lines().nth(5).unwrap().split(',').all(|f| f.parse::<f64>().is_ok()));
    }
    for f in ["trajectory", "error_x", "error_y", "wheel_left_error", "wheel_right_error"] {
        assert_svg(&out.join(format!("{f}.svg")));
    }
    assert!(out.join("train/episodes.csv").exists() || out.join("train/eval.csv").exists());
}

fn table_runs(name: &str, variants: usize) {
    let out = tmp(name);
    let o = out.to_str().unwrap();
    let mut args = vec!["orchestrator", "experiment", name, "--episodes", "2", "--out", o];
    args.extend(TINY);
    args.extend(["--set", "algo.ddpg.batch_size=32", "--set", "algo.ddqn.batch_size=32"]);
    // Table 2's NMF variants: a small basis fit (the default's takes seconds at 80 features).
    args.extend(["--set", "env.nmf.scans=200", "--set", "env.nmf.fit_iters=20"]);
    run(&args);
    let s = json(&out.join("summary.json"));
    let v = s["variants"].as_array().unwrap();
    assert_eq!(v.len(), variants);
    for r in v {
        assert_eq!(r["episodes"].as_u64(), Some(2), "{r}");
    }
    let curves = std::fs::read_to_string(out.join("curves.csv")).unwrap();
    assert_eq!(curves.lines().count(), 1 + 2 * variants);
    for l in curves.lines().skip(1) {
        let f: Vec<&str> = l.split(',').collect();
        assert!(f[1].parse::<u64>().is_ok() && f[3].parse::<f64>().is_ok(), "{l}");
    }
    assert_svg(&out.join("success.svg"));
}

#[test]
fn table1_runs_end_to_end() {
    table_runs("table1", 5);
}

#[test]
fn table2_runs_end_to_end() {
    // 80 / 20 / 5 in Scenes 1 and 3, min-pooled and NMF.
    table_runs("table2", 12);
}

#[test]
fn baseline_runs_end_to_end() {
    table_runs("baseline", 3);
}

#[test]
fn a_bad_spec_names_the_file_and_key() {
    let dir = tmp("badspec");
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("t.toml");
    std::fs::write(
        &p,
        "title = \"x\"\nbase = \"b.toml\"\nepisodes = 3\nthresholds = [1.5]\n[[variant]]\nlabel = \"a\"\n",
    )
    .unwrap();
    let e = experiments::table::TableSpec::load(&p).unwrap_err().to_string();
    assert!(e.contains("t.toml") && e.contains("thresholds") && e.contains("1.5"), "{e}");
    std::fs::write(&p, "title = \"x\"\nbase = \"b.toml\"\nepisode = 3\n").unwrap();
    let e = format!("{:#}", experiments::table::TableSpec::load(&p).unwrap_err());
    assert!(e.contains("t.toml") && e.contains("episode"), "{e}");
}

#[test]
fn nmf_experiment_runs_end_to_end() {
    let out = tmp("nmf");
    let o = out.to_str().unwrap();
    run(&[
        "orchestrator",
        "experiment",
        "nmf",
        "--features",
        "5,10",
        "--train-scans",
        "40",
        "--test-scans",
        "10",
        "--iters",
        "20",
        "--out",
        o,
    ]);
    let csv = std::fs::read_to_string(out.join("nmf.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3);
    for l in csv.lines().skip(1) {
        let f: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
        assert!(f[1] > 0.0 && f[1] < 1.0 && f[2] > 0.0 && f[2] < 1.0, "{l}");
    }
    assert_svg(&out.join("nmf.svg"));
}

#[test]
fn pomdp_experiment_runs_end_to_end() {
    let out = tmp("pomdp");
    let o = out.to_str().unwrap();
    let args = ["--length", "8", "--ranks", "2,8", "--plans", "2", "--steps", "10", "--nmf-iters", "300"];
    run(&[&["orchestrator", "experiment", "pomdp", "--out", o][..], &args[..]].concat());
    let csv = std::fs::read_to_string(out.join("pomdp.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 3, "lossless + two ranks:\n{csv}");
    assert_eq!((rows[0][0], rows[0][2]), ("lossless", "8"), "one dimension per cell:\n{csv}");
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let violations = header.iter().position(|h| *h == "bound_violations").unwrap();
    assert!(rows.iter().all(|r| r[violations] == "0"), "eq. 18 holds:\n{csv}");
    assert_eq!(std::fs::read_to_string(out.join("episode.csv")).unwrap().lines().count(), 11);
    let s = json(&out.join("summary.json"));
    assert_eq!(s["n_states"], 16);
    assert_svg(&out.join("pomdp.svg"));
    // A bad setting is an error naming it, before anything is written.
    let cli = Cli::try_parse_from(["orchestrator", "experiment", "pomdp", "--plan-depth", "7", "--out", o])
        .unwrap();
    let Command::Experiment(a) = cli.command else { unreachable!() };
    let e = experiments::run(a.into_experiment()).unwrap_err().to_string();
    assert!(e.contains("plan_depth") && e.contains("1..=4"), "{e}");
}

#[test]
fn prm_experiment_runs_end_to_end_with_td3s_and_ddpgs_critic() {
    for (algo, critic) in [("td3", "td3 (Q1)"), ("ddpg", "ddpg")] {
        let out = tmp("prm");
        let o = out.to_str().unwrap();
        let kind = format!("algo.kind=\"{algo}\"");
        let mut args =
            vec!["orchestrator", "experiment", "prm", "--steps", "300", "--out", o, "--set", &kind];
        args.extend(TINY);
        run(&args);
        let s = json(&out.join("summary.json"));
        assert_eq!(s["critic"].as_str(), Some(critic), "{s}");
        check_prm_results(&s);
    }
}

fn check_prm_results(s: &serde_json::Value) {
    let r = s["results"].as_array().unwrap();
    assert_eq!(r[0]["strategy"].as_str(), Some("value-linkage"));
    assert_eq!(r[1]["strategy"].as_str(), Some("straight-line"));
    for x in r {
        assert!(x["hop_successes"].as_u64() <= x["hops"].as_u64(), "{x}");
        assert!(x["queries"].as_u64() == Some(20), "{x}");
    }
}

/// Every table-like spec in orchestrator/config/experiments (baseline, table1,
/// table2, their variations) loads, and every variant's train configuration loads
/// and validates: a spec that rots (a renamed key, a bad value) fails here, not an
/// hour into a run.
#[test]
fn every_experiment_spec_and_every_variant_loads() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/experiments");
    let mut checked = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        if path.extension().is_none_or(|e| e != "toml") || !text.contains("[[variant]]") {
            continue;
        }
        let spec = roam_experiments::table::TableSpec::load(&path).unwrap_or_else(|e| panic!("{e:#}"));
        let base = dir.join(&spec.base);
        for v in &spec.variant {
            let sets: Vec<String> = spec.set.iter().chain(&v.set).cloned().collect();
            let cfg = roam_config::Config::load(Some(&base), &sets)
                .unwrap_or_else(|e| panic!("{}: variant `{}`: {e:#}", path.display(), v.label));
            cfg.validate().unwrap_or_else(|e| panic!("{}: variant `{}`: {e:#}", path.display(), v.label));
            checked += 1;
        }
    }
    assert!(checked >= 10, "only {checked} variants found in {}", dir.display());
}
