//! The experiments called from Rust with their plain options (no command line):
//! defaults filled in by `..Default::default()`, outputs where `out` says, and a bad
//! setting an error naming it before anything is written. The command line's own
//! end-to-end runs are in `orchestrator/tests/experiments.rs`.

use roam_experiments::{Experiment, NmfOptions, PomdpOptions, run};
use roam_tests::scratch as tmp;

#[test]
fn nmf_runs_from_its_options() {
    let out = tmp("nmf");
    let options = NmfOptions {
        features: vec![5],
        train_scans: 40,
        test_scans: 10,
        iters: 20,
        out: Some(out.to_path_buf()),
        ..Default::default()
    };
    run(Experiment::Nmf(options)).unwrap();
    let csv = std::fs::read_to_string(out.join("nmf.csv")).unwrap();
    assert_eq!(csv.lines().count(), 2, "header + one feature count:\n{csv}");
    assert!(out.join("nmf.svg").is_file());
}

#[test]
fn a_bad_option_is_named() {
    let out = tmp("pomdp");
    let e = run(Experiment::Pomdp(PomdpOptions {
        plan_depth: 7,
        out: Some(out.to_path_buf()),
        ..Default::default()
    }))
    .unwrap_err()
    .to_string();
    assert!(e.contains("plan_depth") && e.contains("1..=4"), "{e}");
    assert!(!out.join("pomdp.csv").exists());
}
