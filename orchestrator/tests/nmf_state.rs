//! `env.reduction = "nmf"` end to end: `orchestrator train` fits the basis, writes
//! `nmf_basis.safetensors` and the same basis into its checkpoint with the
//! encoder's settings; `orchestrator eval` runs the checkpoint behind that basis;
//! `orchestrator export` writes it with the encoder in the graph; a run directory whose basis
//! file does not fit the configuration is refused naming the file.

use roam_rl::checkpoint::Checkpoint;
use roam_rl::nmf::NmfBasis;
use roam_tests::{orchestrator, scratch};

const SETS: [&str; 12] = [
    "env.reduction=\"nmf\"",
    "env.laser_bins=8",
    "env.nav.beams=24",
    "env.nmf.scans=300",
    "env.nmf.fit_iters=50",
    "network.hidden=[16,16]",
    "replay.min_size=100",
    "run.random_steps=100",
    "run.eval_episodes=1",
    "run.eval_every=200",
    "algo.td3.batch_size=32",
    "env.scene=1",
];

fn train(run: &str, extra: &[&str]) -> std::process::Output {
    let mut args =
        vec!["train", "--env", "nav", "--algo", "td3", "--steps", "300", "--seed", "2", "--run-dir", run];
    for s in SETS.iter().chain(extra) {
        args.extend(["--set", s]);
    }
    orchestrator(&args)
}

#[test]
fn train_with_nmf_state_writes_the_basis_and_eval_runs_it() {
    let dir = scratch("nmf-train");
    let run = dir.join("run");
    let out = train(run.to_str().unwrap(), &[]);
    assert!(out.status.success(), "train: {}", String::from_utf8_lossy(&out.stderr));
    let file = Checkpoint::load(&run.join("nmf_basis.safetensors")).unwrap();
    let saved = NmfBasis::from_checkpoint(&file).unwrap().expect("the basis tensor");
    assert_eq!((saved.beams(), saved.rank()), (24, 8));
    let latest = std::fs::read_to_string(run.join("checkpoints/latest")).unwrap();
    let ck = Checkpoint::load(&run.join("checkpoints").join(latest.trim())).unwrap();
    let carried = NmfBasis::from_checkpoint(&ck).unwrap().expect("the checkpoint carries the basis");
    assert_eq!(carried.w(), saved.w());
    let meta: serde_json::Value = serde_json::from_str(&ck.meta["roam.checkpoint"]).unwrap();
    let obs = &meta["observation"];
    assert_eq!((obs["reduction"].as_str(), obs["obs_dim"].as_u64()), (Some("nmf"), Some(8 + 4)), "{obs}");
    assert_eq!(obs["nmf_encoder"]["iters"], 20, "{obs}");

    let r = run.to_str().unwrap();
    let out = orchestrator(&["eval", "--json", "--checkpoint", r, "--episodes", "3", "--seed", "1"]);
    assert!(out.status.success(), "eval: {}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["per_episode"].as_array().map(|a| a.len()), Some(3), "{v}");

    // The export folds the encoder in (python/tests/test_policy.py runs it against roam).
    let onnx = dir.join("p.onnx");
    let out = orchestrator(&["export", "--checkpoint", r, "--onnx", onnx.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success() && err.contains("inputs scan, state"), "export: {err}");
    let model = std::fs::read(&onnx).unwrap();
    let has = |s: &str| model.windows(s.len()).any(|w| w == s.as_bytes());
    assert!(has("nmf_basis") && has("CumSum") && !has("ReduceMin"), "the model encodes, it does not pool");

    // The same folder with another laser dimension: the saved basis does not fit.
    let out = train(run.to_str().unwrap(), &["env.laser_bins=6"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("nmf_basis.safetensors"), "{err}");
    assert!(err.contains("24 beams × 8 features") && err.contains("24 × 6"), "{err}");
}
