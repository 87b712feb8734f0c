//! `orchestrator train` and `orchestrator bench learner` as a user runs them: the
//! run directory, the final JSON, the checkpoint, and bad configuration.

use roam_tests::{orchestrator, scratch};

const TINY: [&str; 14] = [
    "--set",
    "network.hidden=[16,16]",
    "--set",
    "replay.samples_per_insert=1.0",
    "--set",
    "replay.min_size=100",
    "--set",
    "run.random_steps=100",
    "--set",
    "run.eval_episodes=1",
    "--set",
    "run.eval_every=200",
    "--set",
    "algo.td3.batch_size=32",
];

#[test]
fn run_directory_and_json() {
    let dir = scratch("train");
    let d = dir.to_str().unwrap();
    for (algo, extra) in [
        ("td3", vec![]),
        ("ddqn", vec!["--set", "algo.ddqn.batch_size=16"]),
        ("ddpg", vec!["--set", "algo.ddpg.batch_size=16"]),
    ] {
        let run = format!("{d}/{algo}");
        let mut args = vec![
            "train",
            "--env",
            "pendulum",
            "--algo",
            algo,
            "--steps",
            "400",
            "--seed",
            "3",
            "--run-dir",
            &run,
            "--json",
        ];
        args.extend_from_slice(&TINY);
        args.extend_from_slice(&extra);
        let out = orchestrator(&args);
        assert!(out.status.success(), "{algo}: {}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value =
            serde_json::from_str(String::from_utf8(out.stdout).unwrap().trim()).unwrap();
        assert_eq!((v["env_steps"].as_u64(), v["algo"].as_str()), (Some(400), Some(algo)));
        assert_eq!(
            v["updates"].as_u64(),
            Some(400 - 100 + 100),
            "{algo}: updates = steps − min_size + error_buffer"
        );
        assert!(v["final_eval_return"].as_f64().unwrap() < 0.0);
        assert!(v["success_rate"].is_null(), "pendulum has no success rate");
        assert!(v["wall_seconds"].as_f64().unwrap() > 0.0);
        let run = std::path::Path::new(&run);
        let episodes = std::fs::read_to_string(run.join("episodes.csv")).unwrap();
        assert_eq!(episodes.lines().count(), 1 + 2, "header + two 200-step episodes");
        assert!(episodes.lines().nth(1).unwrap().contains(",200,timeout,0.0000,"), "{episodes}");
        assert!(episodes.starts_with("env_step,actor,episode,return,length,outcome,success_rate_50,"));
        let eval = std::fs::read_to_string(run.join("eval.csv")).unwrap();
        assert_eq!(eval.lines().count(), 1 + 2, "evaluations at 200 and 400");
        assert!(std::fs::read_to_string(run.join("learner.csv")).unwrap().starts_with("env_step,updates,"));
        let cfg = std::fs::read_to_string(run.join("config.toml")).unwrap();
        assert!(cfg.contains("steps = 400") && cfg.contains(&format!("kind = \"{algo}\"")));
        let latest = std::fs::read_to_string(run.join("checkpoints/latest")).unwrap();
        assert!(run.join("checkpoints").join(latest.trim()).exists());
    }
}

#[test]
fn bad_configuration_is_a_clear_error() {
    for (set, expect) in [
        ("algo.td3.gama=0.9", "algo.td3.gama"),
        ("replay.samples_per_insert=0", "samples_per_insert"),
        ("network.hidden=[]", "network.hidden"),
        ("algo.ddqn.bins=1", "algo.ddqn.bins"),
    ] {
        let out = orchestrator(&["train", "--steps", "10", "--set", set, "--run-dir", "/nonexistent/never"]);
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(expect), "{set}: {err}");
        assert!(!err.contains("panicked"), "{set}: {err}");
    }
}

#[test]
fn bench_learner_json() {
    let out = orchestrator(&[
        "bench",
        "learner",
        "--hidden",
        "16,16",
        "--batch",
        "32",
        "--seconds",
        "0.2",
        "--json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_str(String::from_utf8(out.stdout).unwrap().trim()).unwrap();
    assert!(v["updates_per_sec"].as_f64().unwrap() > 0.0);
    assert!(v["peak_gflops"].as_f64().unwrap() > 0.0);
    assert_eq!(v["actor"], "24→16→16→2");
    assert_eq!(v["critic"], "26→16→16→1");
}
