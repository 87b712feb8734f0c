//! `orchestrator bench sim` as a user runs it: the JSON last line and bad input.

use roam_tests::{assert_fails_with, last_json, orchestrator};

#[test]
fn json_last_line_has_the_figures() {
    for extra in [&[][..], &["--envs", "4"][..]] {
        let mut args = vec!["bench", "sim", "--scene", "1", "--beams", "20", "--seconds", "0.2", "--json"];
        args.extend_from_slice(extra);
        let out = orchestrator(&args);
        let first = String::from_utf8_lossy(&out.stdout).lines().next().unwrap_or_default().to_string();
        let v = last_json("bench sim", out);
        assert!(v["steps_per_sec"].as_f64().unwrap() > 0.0);
        assert_eq!(v["beams"], 20);
        assert_eq!(v["scene"], 1);
        assert_eq!(v["envs"], if extra.is_empty() { 1 } else { 4 });
        assert_eq!(v["obs_dim"], 24);
        assert!(first.contains("steps/s"), "{first}");
    }
}

#[test]
fn ros_map_world_runs() {
    let map = concat!(env!("CARGO_MANIFEST_DIR"), "/../sim/tests/data/map.yaml");
    let v = last_json(
        "bench sim --map",
        orchestrator(&["bench", "sim", "--map", map, "--seconds", "0.2", "--json"]),
    );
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
        assert_fails_with(&orchestrator(args), want);
    }
}
