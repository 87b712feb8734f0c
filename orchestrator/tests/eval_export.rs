//! `orchestrator eval` and `orchestrator export` on checkpoints `train` writes:
//! evaluation is deterministic and its rates add up, `--render` animates the
//! chosen episodes, an env the policy does not fit is refused naming the
//! difference, and (with the tests' Python, `.venv` of requirements-test.txt)
//! the numpy forward of `python/roam/policy.py` and the exported ONNX model under
//! onnxruntime give roam's actions to 1e-5, behind min-pooling and behind the NMF
//! encoder (`python/tests/test_policy.py`).

use roam_tests::{orchestrator, python_command, scratch, workspace_root};
use std::path::{Path, PathBuf};

/// Trains a tiny TD3 navigator in scene 1 (seeded) into `dir`; returns the run.
fn tiny_nav_run(dir: &Path) -> PathBuf {
    let run = dir.join("run");
    let r = run.to_str().unwrap();
    let sets = [
        "network.hidden=[16,16]",
        "replay.samples_per_insert=1.0",
        "replay.min_size=100",
        "run.random_steps=100",
        "run.eval_episodes=1",
        "run.eval_every=200",
        "algo.td3.batch_size=32",
        "env.scene=1",
    ];
    let mut args =
        vec!["train", "--env", "nav", "--algo", "td3", "--steps", "300", "--seed", "2", "--run-dir", r];
    for s in &sets {
        args.extend(["--set", s]);
    }
    let out = orchestrator(&args);
    assert!(out.status.success(), "train: {}", String::from_utf8_lossy(&out.stderr));
    run
}

fn eval_json(args: &[&str]) -> serde_json::Value {
    let mut all = vec!["eval", "--json"];
    all.extend_from_slice(args);
    let out = orchestrator(&all);
    assert!(out.status.success(), "eval {args:?}: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("eval --json: {e}: {}", String::from_utf8_lossy(&out.stdout)))
}

#[test]
fn eval_is_deterministic_counts_every_episode_and_renders() {
    let dir = scratch("eval");
    let run = tiny_nav_run(&dir);
    let r = run.to_str().unwrap();
    let svgs = dir.join("svg");
    let a = eval_json(&[
        "--checkpoint",
        r,
        "--episodes",
        "12",
        "--seed",
        "7",
        "--render",
        svgs.to_str().unwrap(),
        "--render-episodes",
        "0,3",
    ]);
    let latest = std::fs::read_to_string(run.join("checkpoints/latest")).unwrap();
    let file = run.join("checkpoints").join(latest.trim());
    let b = eval_json(&["--checkpoint", file.to_str().unwrap(), "--episodes", "12", "--seed", "7"]);
    assert_eq!(a["per_episode"], b["per_episode"], "same checkpoint and seed, different episodes");
    let eps = a["per_episode"].as_array().unwrap();
    assert_eq!(eps.len(), 12);
    assert_eq!(eps[3]["seed"], 10);
    let count = |k: &str| a[k]["count"].as_u64().unwrap();
    assert_eq!(count("success") + count("collision") + count("timeout"), 12, "{a}");
    for k in ["success", "collision", "timeout"] {
        let (lo, p, hi) = (
            a[k]["ci_low"].as_f64().unwrap(),
            a[k]["rate"].as_f64().unwrap(),
            a[k]["ci_high"].as_f64().unwrap(),
        );
        assert!(0.0 <= lo && lo <= p && p <= hi && hi <= 1.0, "{k}: {lo} {p} {hi}");
    }
    assert!(a["mean_path_length"].as_f64().unwrap() > 0.0, "{a}");
    // Another seed, other episodes.
    let c = eval_json(&["--checkpoint", r, "--episodes", "12", "--seed", "8"]);
    assert_ne!(a["per_episode"], c["per_episode"]);
    for i in [0, 3] {
        let svg = std::fs::read_to_string(svgs.join(format!("episode-{i}.svg"))).unwrap();
        let steps = eps[i]["steps"].as_u64().unwrap() as usize;
        // One frame per state: after the reset and after every step.
        assert_eq!(svg.matches("<animate ").count(), steps + 1, "episode {i}");
        assert!(svg.contains("<polyline"), "episode {i} draws its path");
    }
    assert!(!svgs.join("episode-1.svg").exists());
}

#[test]
fn eval_refuses_an_env_the_policy_does_not_fit_and_accepts_another_scene() {
    let dir = scratch("eval-mismatch");
    let run = tiny_nav_run(&dir);
    let r = run.to_str().unwrap();
    let cfg = dir.join("beams.toml");
    std::fs::write(&cfg, "[env]\nkind = \"nav\"\nlaser_bins = 20\n[env.nav]\nbeams = 30\n").unwrap();
    let out =
        orchestrator(&["eval", "--checkpoint", r, "--config", cfg.to_str().unwrap(), "--episodes", "1"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("env.nav.beams = 60") && err.contains("env.nav.beams = 30"), "{err}");
    let cfg2 = dir.join("range.toml");
    std::fs::write(&cfg2, "[env]\nkind = \"nav\"\n[env.nav]\nmax_range = 5.0\n").unwrap();
    let out =
        orchestrator(&["eval", "--checkpoint", r, "--config", cfg2.to_str().unwrap(), "--episodes", "1"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("env.nav.max_range = 3.5") && err.contains("env.nav.max_range = 5.0"), "{err}");
    let other = eval_json(&["--checkpoint", r, "--scene", "2", "--episodes", "2"]);
    assert!(other["env"].as_str().unwrap().starts_with("nav"), "{other}");
}

#[test]
fn python_numpy_forward_and_onnx_export_match_roam() {
    let out = python_command()
        .current_dir(workspace_root())
        .args(["-m", "pytest", "-q", "-p", "no:cacheprovider", "python/tests/test_policy.py"])
        .env("ROAM_ORCHESTRATOR", env!("CARGO_BIN_EXE_orchestrator"))
        .output()
        .expect("starting the tests' Python");
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "python/tests/test_policy.py:\n{text}");
    // Four checkpoints (one behind NMF) × five tests, none skipped.
    assert!(text.contains("20 passed") && !text.contains("skipped"), "{text}");
}
