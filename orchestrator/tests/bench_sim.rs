//! `orchestrator bench sim` as a user runs it: the JSON last line and bad input.

use std::process::Command;

fn orchestrator(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_orchestrator")).args(args).env_remove("RUST_BACKTRACE").output().unwrap()
}

#[test]
fn json_last_line_has_the_figures() {
    for extra in [&[][..], &["--envs", "4"][..]] {
        let mut args = vec!["bench", "sim", "--scene", "1", "--beams", "20", "--seconds", "0.2", "--json"];
        args.extend_from_slice(extra);
        let out = orchestrator(&args);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let stdout = String::from_utf8(out.stdout).unwrap();
        let last = stdout.lines().last().unwrap();
        let v: serde_json::Value = serde_json::from_str(last).unwrap();
        assert!(v["steps_per_sec"].as_f64().unwrap() > 0.0);
        assert_eq!(v["beams"], 20);
        assert_eq!(v["scene"], 1);
        assert_eq!(v["envs"], if extra.is_empty() { 1 } else { 4 });
        assert_eq!(v["obs_dim"], 24);
        assert!(stdout.lines().next().unwrap().contains("steps/s"));
    }
}

#[test]
fn ros_map_world_runs() {
    let map = concat!(env!("CARGO_MANIFEST_DIR"), "/../sim/tests/data/map.yaml");
    let out = orchestrator(&["bench", "sim", "--map", map, "--seconds", "0.2", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8(out.stdout).unwrap();
    let v: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert!(v["scene"].is_null() && v["map"].as_str().unwrap().ends_with("map.yaml"));
}

#[test]
fn bad_input_is_an_error_naming_the_value() {
    for (args, want) in [
        (&["bench", "sim", "--scene", "7"][..], "scene"),
        (&["bench", "sim", "--beams", "0"][..], "beams"),
        (&["bench", "sim", "--envs", "0"][..], "--envs"),
        (&["bench", "sim", "--map", "/nonexistent/map.yaml"][..], "/nonexistent/map.yaml"),
    ] {
        let out = orchestrator(args);
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(want), "{args:?}: {err}");
    }
}
