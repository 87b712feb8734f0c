//! `orchestrator train` writes TensorBoard scalars that TensorBoard itself reads
//! back as the run's CSV files say: one point per `episodes.csv` row for each
//! episode tag, one per `learner.csv` row for each learner tag, and TensorBoard's
//! accumulator shows exactly those (the tests' Python: `requirements-test.txt`).
//! The resumed `up` case is in `up_shutdown_resume.rs` (kill -9 of the learner).

use roam_tests::{check_tensorboard_against_csvs, orchestrator, scratch, tensorboard_scalars};

#[test]
fn train_writes_the_csv_rows_as_tensorboard_scalars() {
    let dir = scratch("tensorboard-train");
    let run = dir.join("nav");
    let run_s = run.to_str().unwrap();
    let args = [
        "train",
        "--env",
        "nav",
        "--algo",
        "td3",
        "--steps",
        "3000",
        "--seed",
        "5",
        "--run-dir",
        run_s,
        "--set",
        "env.scene=1",
        "--set",
        "network.hidden=[16,16]",
        "--set",
        "replay.min_size=200",
        "--set",
        "run.random_steps=200",
        "--set",
        "run.eval_every=0",
        "--set",
        "run.eval_episodes=1",
        "--set",
        "run.learner_log_every=100",
    ];
    let out = orchestrator(&args);
    assert!(out.status.success(), "train: {}", String::from_utf8_lossy(&out.stderr));
    assert!(run.join("events.out.tfevents.roam").is_file(), "no event file in {}", run.display());
    let (episodes, learner_rows) = check_tensorboard_against_csvs(&run);
    assert!(episodes >= 5, "only {episodes} episodes in 3000 steps");
    assert!(learner_rows >= 20, "only {learner_rows} learner.csv rows");
    let (raw, _) = tensorboard_scalars(&run);
    // TD3 updates its actor every other update: the interval means have one.
    assert_eq!(raw["learner/actor_loss"].len(), learner_rows);
    assert!(raw["learner/policy_lag"].iter().all(|p| p.1 == 0.0), "train acts with its newest policy");
    assert!(raw["learner/env_steps_per_s"].iter().all(|p| p.1 > 0.0));
}

/// The last TFRecord of an event file, as bytes (length, its CRC, payload, CRC).
fn last_record(bytes: &[u8]) -> &[u8] {
    let (mut at, mut last) = (0, 0..0);
    while at + 12 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap()) as usize;
        last = at..at + 16 + len;
        at = last.end;
    }
    &bytes[last]
}

#[test]
fn a_point_written_twice_fails_the_check() {
    let dir = scratch("tensorboard-duplicate");
    let run = dir.join("pendulum");
    let args = [
        "train",
        "--env",
        "pendulum",
        "--algo",
        "td3",
        "--steps",
        "600",
        "--seed",
        "2",
        "--run-dir",
        run.to_str().unwrap(),
        "--set",
        "network.hidden=[16,16]",
        "--set",
        "replay.min_size=100",
        "--set",
        "run.random_steps=100",
        "--set",
        "run.eval_every=0",
        "--set",
        "run.eval_episodes=1",
        "--set",
        "run.learner_log_every=100",
    ];
    let out = orchestrator(&args);
    assert!(out.status.success(), "train: {}", String::from_utf8_lossy(&out.stderr));
    let (episodes, learner_rows) = check_tensorboard_against_csvs(&run);
    assert_eq!(episodes, 3, "three 200-step episodes");
    assert!(learner_rows >= 3, "{learner_rows} learner.csv rows");
    // The last event again, as a resume that kept it would write it.
    let path = run.join("events.out.tfevents.roam");
    let mut bytes = std::fs::read(&path).unwrap();
    let again = last_record(&bytes).to_vec();
    bytes.extend_from_slice(&again);
    std::fs::write(&path, bytes).unwrap();
    let check = std::panic::catch_unwind(|| check_tensorboard_against_csvs(&run));
    assert!(check.is_err(), "a duplicated point went unnoticed");
}
