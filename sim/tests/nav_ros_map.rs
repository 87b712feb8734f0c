//! ROS `map_server` maps: YAML + PGM (P2 and P5) loading, thresholds, negate,
//! bad-file errors, and a NavEnv running on a map.

use roam_sim::nav::grid::Cell;
use roam_sim::nav::ros_map::{load_ros_map, parse_map_yaml, parse_pgm};
use roam_sim::nav::{NavConfig, NavEnv, Scene, Vec2};
use roam_sim::{Env, SimError};
use std::path::{Path, PathBuf};

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)
}

#[test]
fn p2_map_thresholds_and_orientation() {
    // tiny.pgm rows (top first): [0 254 205 128] [254 254 254 50] [254 254 0 254].
    // p = (255 − v)/255: 0 → 1 (occupied), 254 → 0.004 (free), 205 → 0.196 and
    // 128 → 0.50 (unknown), 50 → 0.80 (occupied). Grid row 0 is the bottom row.
    let g = load_ros_map(&data("tiny.yaml")).unwrap();
    assert_eq!((g.width(), g.height(), g.resolution()), (4, 3, 0.5));
    use Cell::*;
    let want =
        [[Free, Free, Occupied, Free], [Free, Free, Free, Occupied], [Occupied, Free, Unknown, Unknown]];
    for (j, row) in want.iter().enumerate() {
        for (i, c) in row.iter().enumerate() {
            assert_eq!(g.cell(i, j), *c, "cell ({i}, {j})");
        }
    }
    // Origin [1, 2, 0]: cell (2, 0) spans x ∈ [2, 2.5), y ∈ [2, 2.5).
    assert_eq!(g.cell_center(2, 0), Vec2::new(2.25, 2.25));
    // A ray from (1.25, 2.25) along +x enters the occupied cell (2, 0) at x = 2.
    assert!((g.ray_cast(Vec2::new(1.25, 2.25), Vec2::new(1.0, 0.0), 10.0) - 0.75).abs() < 1e-12);
}

#[test]
fn negate_inverts_the_occupancy() {
    // Negated, p = v/255: 0 → free, 254 and 205 → occupied, 128 and 50 → unknown.
    let g = load_ros_map(&data("tiny_negate.yaml")).unwrap();
    use Cell::*;
    let want = [
        [Occupied, Occupied, Free, Occupied],
        [Occupied, Occupied, Occupied, Unknown],
        [Free, Occupied, Occupied, Unknown],
    ];
    for (j, row) in want.iter().enumerate() {
        for (i, c) in row.iter().enumerate() {
            assert_eq!(g.cell(i, j), *c, "cell ({i}, {j})");
        }
    }
}

#[test]
fn p5_map_loads_and_matches_its_drawing() {
    let g = load_ros_map(&data("map.yaml")).unwrap();
    assert_eq!((g.width(), g.height(), g.resolution()), (160, 160, 0.05));
    assert_eq!(g.origin(), (Vec2::new(-4.0, -4.0), 0.0));
    // Border walls (3 cells), the block of cells [30, 50) × [30, 46), the grey
    // corner [140, 157) × [3, 20) is unknown, the middle of the room is free.
    assert_eq!(g.cell(0, 80), Cell::Occupied);
    assert_eq!(g.cell(159, 80), Cell::Occupied);
    assert_eq!(g.cell(40, 40), Cell::Occupied);
    assert_eq!(g.cell(29, 40), Cell::Free);
    assert_eq!(g.cell(150, 10), Cell::Unknown);
    assert_eq!(g.cell(80, 80), Cell::Free);
    // From the room centre (cell 80, 80 → world (0.025, 0.025)) along −x the first
    // blocking cell on row 80 is the left wall's inner face at column 3, i.e.
    // world x = −4 + 3·0.05 = −3.85.
    let o = g.cell_center(80, 80);
    let t = g.ray_cast(o, Vec2::new(-1.0, 0.0), 10.0);
    assert!((t - (o.x + 3.85)).abs() < 1e-9, "{t}");
}

#[test]
fn p2_and_p5_of_the_same_image_agree() {
    let p = Path::new("x.pgm");
    let p2 = parse_pgm(b"P2\n# c\n3 2\n255\n0 128 255\n10 20 30\n", p).unwrap();
    let mut p5 = b"P5\n3 2\n255\n".to_vec();
    p5.extend_from_slice(&[0, 128, 255, 10, 20, 30]);
    let p5 = parse_pgm(&p5, p).unwrap();
    assert_eq!(p2, p5);
    // 16-bit P5 (maxval > 255): big-endian samples.
    let mut w = b"P5 1 2 1000 ".to_vec();
    w.extend_from_slice(&[0x03, 0xe8, 0x00, 0x05]);
    assert_eq!(parse_pgm(&w, p).unwrap().pixels, vec![1000, 5]);
}

#[test]
fn bad_map_files_are_explained() {
    let p = Path::new("m.pgm");
    let err = |bytes: &[u8]| parse_pgm(bytes, p).unwrap_err().to_string();
    assert!(err(b"P6\n1 1\n255\n\0\0\0").contains("P2, P5"));
    assert!(err(b"").contains("magic"));
    assert!(err(b"P2\n2 2\n255\n1 2 3\n").contains("needs 4"));
    assert!(err(b"P2\n1 1\n255\n300\n").contains("[0, 255]"));
    assert!(err(b"P5\n4 4\n255\n\0\0").contains("needs 16"));
    assert!(err(b"P2\n0 4\n255\n").contains("width"));
    assert!(err(b"P2\n2 2\n").contains("maxval"));
    assert!(err(b"P5\n65536 65536\n255\n\0").contains("too large"));
    assert!(err(b"P5\n9000 9000\n255\n\0").contains("needs 81000000"));
    let e = err(b"P2\nx 2\n255\n");
    assert!(e.contains("m.pgm") && e.contains("width") && e.contains("`x`"), "{e}");

    let y = Path::new("map.yaml");
    let yerr = |text: &str| parse_map_yaml(text, y).unwrap_err().to_string();
    let ok = "image: a.pgm\nresolution: 0.05\norigin: [0, 0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.2\n";
    assert!(parse_map_yaml(ok, y).is_ok());
    let e = yerr(&ok.replace("0.05", "-1"));
    assert!(e.contains("map.yaml") && e.contains("resolution") && e.contains("> 0"), "{e}");
    assert!(yerr(&ok.replace("[0, 0, 0]", "[0, 0]")).contains("[x, y, yaw]"));
    assert!(yerr(&ok.replace("0.65", "1.5")).contains("occupied_thresh"));
    assert!(yerr(&ok.replace("free_thresh: 0.2", "free_thresh: 0.9")).contains("free_thresh"));
    assert!(yerr(&format!("{ok}mode: raw\n")).contains("trinary, scale"));
    assert!(yerr(&format!("{ok}negate: maybe\n")).contains("negate"));
    assert!(yerr(&format!("{ok}colour: red\n")).contains("colour"));
    assert!(yerr(&ok.replace("image: a.pgm\n", "")).contains("image"));
    assert!(yerr(&format!("{ok}just text\n")).contains("line 6"));
    // Quoted values and comments are fine.
    let q = "image: \"a b.pgm\"  # the image\nresolution: 0.1\norigin: [1.5, -2, 0.3]\noccupied_thresh: 0.65\nfree_thresh: 0.196\nnegate: 1\nmode: scale\n";
    let m = parse_map_yaml(q, y).unwrap();
    assert_eq!(m.image, PathBuf::from("a b.pgm"));
    assert_eq!(m.origin, [1.5, -2.0, 0.3]);
    assert!(m.negate);

    // Unreadable files name the path.
    match load_ros_map(Path::new("/nonexistent/map.yaml")) {
        Err(SimError::Io { path, .. }) => assert!(path.ends_with("map.yaml")),
        other => panic!("{other:?}"),
    }
    let dir = roam_tests::tempdir("sim-badmap");
    let dir = dir.path();
    std::fs::write(dir.join("map.yaml"), ok.replace("a.pgm", "missing.pgm")).unwrap();
    let e = load_ros_map(&dir.join("map.yaml")).unwrap_err().to_string();
    assert!(e.contains("missing.pgm"), "{e}");
}

#[test]
fn nav_env_runs_on_a_ros_map() {
    let cfg = NavConfig { map: Some(data("map.yaml")), ..NavConfig::default() };
    let mut e = NavEnv::new(cfg.clone()).unwrap();
    let mut obs = vec![0.0f32; 64];
    e.reset(Some(5), &mut obs);
    assert!(e.observation_space().contains(&obs), "{obs:?}");
    let s = e.robot_state();
    assert!(!e.world().disc_collides(Vec2::new(s.x, s.y), 0.4));
    // The lidar's grid ranges agree with the world's reference ray cast.
    let (c, sn) = (s.yaw.cos(), s.yaw.sin());
    for (i, o) in obs[..60].iter().enumerate() {
        let d = e.lidar().beam_dir(i, c, sn);
        let want = e.world().ray_cast(Vec2::new(s.x, s.y), d, 3.5).max(0.12);
        assert!((*o as f64 * 3.5 - want).abs() < 1e-5, "beam {i}");
    }
    // Episodes run to an end and reset.
    let mut ends = 0;
    for k in 0..3000 {
        let a = [((k as f32) * 0.37).sin(), ((k as f32) * 0.11).cos()];
        if e.step(&a, &mut obs).done() {
            ends += 1;
            e.reset(None, &mut obs);
        }
    }
    assert!(ends >= 3);
    // A scene file can name the map too (relative to the scene file).
    let scene_path = data("map_scene.toml");
    let s = Scene::load(&scene_path).unwrap();
    assert!(s.world.grid().is_some() && s.world.static_shapes().len() == 1);
    let cfg = NavConfig { scene_file: Some(scene_path), ..NavConfig::default() };
    let mut e = NavEnv::new(cfg).unwrap();
    e.reset(Some(1), &mut obs);
    assert_eq!(e.scene_name(), "ROS map room");
    assert!(e.observation_space().contains(&obs));
}
