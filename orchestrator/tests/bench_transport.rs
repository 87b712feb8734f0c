//! `orchestrator bench transport` as a user runs it: the JSON last line and bad input.

use roam_tests::{assert_fails_with, last_json, orchestrator_command};

/// `orchestrator <args>` with warnings only on stderr (the bench logs each phase).
fn orchestrator(args: &[&str]) -> std::process::Output {
    orchestrator_command().args(args).env("RUST_LOG", "warn").output().unwrap()
}

/// A 0.1 s `bench transport` over `transport` at `batch` rows (plus `extra`): its
/// JSON last line.
fn bench(transport: &str, batch: u32, extra: &[&str]) -> serde_json::Value {
    let batch = batch.to_string();
    let mut args =
        vec!["bench", "transport", "--transport", transport, "--batch", &batch, "--seconds", "0.1"];
    args.extend_from_slice(extra);
    args.push("--json");
    last_json(&args[3..].join(" "), orchestrator(&args))
}

#[test]
fn json_last_line_has_round_trip_and_broadcast_figures() {
    for transport in ["inproc", "shm", "grpc"] {
        let v = bench(transport, 4, &[]);
        let rt = &v["round_trip"][0];
        assert_eq!(rt["transport"], transport);
        assert_eq!(rt["batch"], 4);
        assert!(rt["n"].as_u64().unwrap() > 0);
        assert!(rt["p50_us"].as_f64().unwrap() > 0.0);
        assert!(rt["p99_us"].as_f64().unwrap() >= rt["p50_us"].as_f64().unwrap());
        let w = &v["weights"][0];
        // The default config's actor, 24 → 64 → 64 → 2: 24·64+64 + 64·64+64 + 64·2+2.
        assert_eq!(w["floats"], 5890);
        assert_eq!(w["n"], 30);
        assert!(v["raw_forward_rows_per_s_batch64"].as_f64().unwrap() > 0.0);
    }
}

#[test]
fn several_clients_and_a_wider_network() {
    for transport in ["shm", "grpc"] {
        let v = bench(transport, 8, &["--clients", "2", "--policy", "mlp", "--hidden", "256,256"]);
        let rt = &v["round_trip"][0];
        assert_eq!(rt["clients"], 2);
        assert!(rt["n"].as_u64().unwrap() >= 2, "both clients made round trips: {rt}");
        assert_eq!(v["weights"][0]["floats"], 72706, "24 → 256 → 256 → 2");
    }
}

/// `--token`: the gRPC round trips and the broadcast go through with the servers
/// checking a bearer token (a wrong or missing one would fail the run).
#[test]
fn grpc_with_a_token() {
    let v = bench("grpc", 4, &["--token"]);
    assert!(v["round_trip"][0]["n"].as_u64().unwrap() > 0);
    assert_eq!(v["weights"][0]["n"], 30);
}

#[test]
fn bad_arguments_are_named() {
    for (args, want) in [
        (&["--seconds", "0"][..], "--seconds 0 is not in (0, 600]"),
        (&["--batch", "1000"][..], "--batch 1000 is not in 1..=256"),
        (&["--transport", "pigeon"][..], "not one of grpc, shm, inproc"),
        (&["--policy", "cnn"][..], "allowed values are linear, mlp"),
        (&["--clients", "0"][..], "--clients 0 is not in 1..=64"),
        (&["--hidden", "64,0"][..], "every width must be >= 1"),
    ] {
        assert_fails_with(&orchestrator(&[&["bench", "transport"][..], args].concat()), want);
    }
}
