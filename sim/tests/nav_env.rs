//! The navigation env end to end: observation layout, action scaling, episode
//! rules and eq. 19 rewards, determinism, configuration errors, scenes, VecEnv.

use roam_sim::nav::diff_drive::RobotState;
use roam_sim::nav::geometry::Shape;
use roam_sim::nav::lidar::{Lidar, LidarConfig};
use roam_sim::nav::{NavConfig, NavEnv, Scene, Vec2, World};
use roam_sim::{Env, Outcome, SimError, VecEnv};
use std::f64::consts::PI;

fn env(cfg: NavConfig) -> NavEnv {
    NavEnv::new(cfg).expect("valid config")
}

/// A fixed pseudo-random action sequence (xorshift), identical on every run.
fn actions(n: usize, seed: u64) -> Vec<f32> {
    let mut x = seed.max(1);
    (0..2 * n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 40) as f32 / (1u64 << 23) as f32 - 1.0
        })
        .collect()
}

#[test]
fn default_is_scene2_with_64_dim_observation() {
    let cfg = NavConfig::default();
    assert_eq!((cfg.scene, cfg.beams, cfg.fov_deg), (2, 60, 360.0));
    let mut e = env(cfg);
    assert_eq!(e.observation_space().dim(), 64);
    assert_eq!(e.action_space().dim(), 2);
    assert_eq!(e.scene_name(), "Scene 2");
    let mut obs = vec![0.0; 64];
    e.reset(Some(3), &mut obs);
    assert!(e.observation_space().contains(&obs), "{obs:?}");
    // ρ and θ agree with the state.
    let s = e.robot_state();
    let g = e.goal();
    let rho = ((g.x - s.x).powi(2) + (g.y - s.y).powi(2)).sqrt();
    assert!((obs[60] as f64 - rho).abs() < 1e-5);
    let theta = (g.y - s.y).atan2(g.x - s.x) - s.yaw;
    let theta = (theta + PI).rem_euclid(2.0 * PI) - PI;
    assert!((obs[61] as f64 - theta).abs() < 1e-5);
    assert!(obs[61] > -PI as f32 - 1e-6 && obs[61] <= PI as f32 + 1e-6);
    assert_eq!((obs[62], obs[63]), (0.0, 0.0)); // starts at rest
    // Start and goal respect clearance and distance bounds.
    let c = e.config().clone();
    assert!(rho >= c.min_goal_distance && rho <= c.max_goal_distance);
    assert!(!e.world().disc_collides(Vec2::new(s.x, s.y), c.robot_radius + c.start_clearance));
    assert!(!e.world().disc_collides(g, c.robot_radius + c.goal_clearance));
}

#[test]
fn actions_are_scaled_by_max_velocities_and_clipped() {
    let cfg =
        NavConfig { max_linear_acceleration: 1e6, max_angular_acceleration: 1e6, ..NavConfig::default() };
    let mut e = env(cfg.clone());
    let mut obs = vec![0.0; 64];
    e.reset(Some(1), &mut obs);
    let s0 = e.robot_state();
    e.reset_to(RobotState { x: 4.0, y: 0.8, ..s0 }, Vec2::new(7.0, 0.8), &mut obs);
    e.step(&[0.5, -0.25], &mut obs);
    assert!((obs[62] - 0.5 * cfg.max_linear_velocity as f32).abs() < 1e-6);
    assert!((obs[63] + 0.25 * cfg.max_angular_velocity as f32).abs() < 1e-6);
    e.step(&[7.0, f32::NAN], &mut obs); // clipped to 1, NaN → 0
    assert!((obs[62] - cfg.max_linear_velocity as f32).abs() < 1e-6);
    assert_eq!(obs[63], 0.0);
}

#[test]
fn reward_and_outcome_at_success_collision_timeout() {
    let cfg = NavConfig::default();
    let mut e = env(cfg.clone());
    let mut obs = vec![0.0; 64];
    // Success: goal 0.305 m ahead in open space; one step at full throttle from
    // rest reaches 0.1 m/s (acceleration limit 1 m/s²) and moves 0.01 m, leaving
    // 0.295 m < goal radius 0.3 m.
    let start = RobotState { x: 4.0, y: 0.8, yaw: 0.0, v: 0.0, w: 0.0 };
    e.reset_to(start, Vec2::new(4.305, 0.8), &mut obs);
    let s = e.step(&[1.0, 0.0], &mut obs);
    assert_eq!(s.outcome, Outcome::Success);
    assert!(s.terminated && !s.truncated);
    assert_eq!(s.reward, cfg.reward_success as f32);

    // Collision: 0.005 m from touching Scene 2's circle at (4.1, 1.5), r 0.35,
    // driving at it (0.01 m in the step).
    let start = RobotState { x: 4.1 - 0.35 - 0.2 - 0.005, y: 1.5, yaw: 0.0, v: 0.0, w: 0.0 };
    e.reset_to(start, Vec2::new(7.0, 1.0), &mut obs);
    let s = e.step(&[1.0, 0.0], &mut obs);
    assert_eq!(s.outcome, Outcome::Collision);
    assert!(s.terminated && !s.truncated);
    assert_eq!(s.reward, cfg.reward_failure as f32);
    // The beams next to straight ahead (29 and 30, at ∓3°) read ~0.195 m.
    let ahead = obs[29].min(obs[30]) as f64 * cfg.max_range;
    assert!((ahead - 0.195).abs() < 0.01, "{ahead}");

    // Timeout: standing still for max_steps; every step pays R_m·ρ.
    let mut e = env(NavConfig { max_steps: 5, ..cfg.clone() });
    let start = RobotState { x: 4.0, y: 0.8, yaw: 0.0, v: 0.0, w: 0.0 };
    e.reset_to(start, Vec2::new(7.0, 0.8), &mut obs);
    for i in 1..=5 {
        let s = e.step(&[0.0, 0.0], &mut obs);
        assert!((s.reward - (cfg.reward_move * 3.0) as f32).abs() < 1e-6);
        assert_eq!(s.truncated, i == 5);
        assert!(!s.terminated);
        assert_eq!(s.outcome, if i == 5 { Outcome::Timeout } else { Outcome::Running });
    }
}

#[test]
fn same_seed_gives_bit_identical_episodes() {
    for cfg in [
        NavConfig::default(),
        NavConfig { scene: 4, range_noise_std: 0.03, beams: 20, ..NavConfig::default() },
        NavConfig { scene: 1, substeps: 3, fov_deg: 270.0, ..NavConfig::default() },
    ] {
        let run = || {
            let mut e = env(cfg.clone());
            let mut obs = vec![0.0f32; cfg.obs_dim()];
            let mut trace: Vec<u32> = Vec::new();
            e.reset(Some(42), &mut obs);
            let acts = actions(3000, 9);
            let mut episodes = 0;
            for a in acts.chunks(2) {
                let s = e.step(a, &mut obs);
                trace.extend(obs.iter().map(|v| v.to_bits()));
                trace.push(s.reward.to_bits());
                if s.done() {
                    episodes += 1;
                    e.reset(None, &mut obs);
                    trace.extend(obs.iter().map(|v| v.to_bits()));
                }
            }
            (trace, episodes)
        };
        let (a, na) = run();
        let (b, nb) = run();
        assert!(na >= 5, "too few episodes to test resets: {na}");
        assert_eq!(na, nb);
        assert!(a == b, "episodes differ for {cfg:?}");
        // A different seed gives a different episode.
        let mut e = env(cfg.clone());
        let mut o1 = vec![0.0f32; cfg.obs_dim()];
        let mut o2 = o1.clone();
        e.reset(Some(42), &mut o1);
        e.reset(Some(43), &mut o2);
        assert_ne!(o1, o2);
    }
}

#[test]
fn config_validation_names_key_and_range() {
    let bad = |cfg: NavConfig, key: &str| match NavEnv::new(cfg) {
        Err(SimError::Config { key: k, allowed, .. }) => {
            assert_eq!(k, key);
            assert!(!allowed.is_empty());
        }
        other => panic!("expected a config error on `{key}`, got {other:?}"),
    };
    let d = NavConfig::default;
    bad(NavConfig { beams: 0, ..d() }, "beams");
    bad(NavConfig { goal_radius: 0.0, ..d() }, "goal_radius");
    bad(NavConfig { goal_radius: -1.0, ..d() }, "goal_radius");
    bad(NavConfig { scene: 5, ..d() }, "scene");
    bad(NavConfig { fov_deg: 400.0, ..d() }, "fov_deg");
    bad(NavConfig { min_range: 4.0, ..d() }, "min_range");
    bad(NavConfig { dt: f64::NAN, ..d() }, "dt");
    bad(NavConfig { max_goal_distance: 1.0, ..d() }, "max_goal_distance");
    bad(NavConfig { substeps: 0, ..d() }, "substeps");
    bad(NavConfig { reward_move: f64::INFINITY, ..d() }, "reward_move");
    let msg = NavEnv::new(NavConfig { beams: 0, ..d() }).unwrap_err().to_string();
    assert!(msg.contains("beams") && msg.contains("1 ..= 4096"), "{msg}");

    // TOML: unknown keys are errors naming the key; partial sections take defaults.
    let err = NavConfig::from_toml_str("beams = 20\nbeems = 3\n").unwrap_err().to_string();
    assert!(err.contains("beems"), "{err}");
    let cfg = NavConfig::from_toml_str("beams = 20\nscene = 1\nreward_move = -0.2\n").unwrap();
    assert_eq!((cfg.beams, cfg.scene, cfg.reward_move, cfg.goal_radius), (20, 1, -0.2, 0.3));
    assert!(NavConfig::from_toml_str("beams = 0").unwrap_err().to_string().contains("beams"));

    // Impossible sampling bounds are reported, not looped on.
    match NavEnv::new(NavConfig { min_goal_distance: 50.0, max_goal_distance: 60.0, ..d() }) {
        Err(SimError::Sampling(m)) => {
            assert!(m.contains("max_goal_distance") || m.contains("[50, 60]"), "{m}")
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn scene_files_load_and_bad_ones_are_explained() {
    for n in 1..=4 {
        let s = Scene::builtin(n).unwrap();
        assert_eq!(s.name, format!("Scene {n}"));
        let (lo, hi) = s.world.extent();
        assert_eq!((lo, hi), (Vec2::new(0.0, 0.0), Vec2::new(8.0, 8.0)));
    }
    // The paper's Scenes 1 and 3 have no small obstacle (every shape is at least
    // 0.5 m in bounding radius) and nothing moving; Scene 4 has both.
    for n in [1, 3] {
        let w = Scene::builtin(n).unwrap().world;
        let small = w.static_shapes().iter().filter(|sh| sh.bounding_circle().1 < 0.5).count();
        assert_eq!((small, w.has_moving()), (0, false), "scene {n}");
    }
    assert!(Scene::builtin(4).unwrap().world.has_moving());
    assert!(matches!(Scene::builtin(5), Err(SimError::Config { .. })));
    assert!(matches!(Scene::builtin(0), Err(SimError::Config { .. })));

    let p = std::path::Path::new("bad.toml");
    let err = |text: &str| Scene::from_toml_str(text, p, None).unwrap_err().to_string();
    let arena = "name = \"x\"\narena = { width = 8.0, height = 8.0 }\n";
    let e = err(&format!("{arena}[[obstacles]]\nkind = \"circle\"\ncenter = [1.0, 1.0]\nradius = -0.5\n"));
    assert!(e.contains("bad.toml") && e.contains("obstacles[0].radius") && e.contains("(0, 1000]"), "{e}");
    let e = err(&format!(
        "{arena}[[obstacles]]\nkind = \"circle\"\ncenter = [1.0, 1.0]\nradius = 0.5\ncolour = 1\n"
    ));
    assert!(e.contains("colour"), "{e}");
    let e = err(&format!("{arena}[[obstacles]]\nkind = \"star\"\n"));
    assert!(e.contains("star"), "{e}");
    let e = err("name = \"x\"\n");
    assert!(e.contains("arena"), "{e}");
    let e = err("name = \"x\"\narena = { width = 0.0, height = 8.0 }\n");
    assert!(e.contains("arena.width"), "{e}");
    let e = err(&format!("{arena}[[obstacles]]\nkind = \"polygon\"\npoints = [[0.0, 0.0], [1.0, 0.0]]\n"));
    assert!(e.contains("obstacles[0].points") && e.contains("at least 3"), "{e}");
    let e = err("name = \"x\"\narena = { width = 8.0, height = 8.0 }\nsize = 3\n");
    assert!(e.contains("size") && e.contains("line 3"), "{e}");
    match Scene::load(std::path::Path::new("/nonexistent/scene.toml")) {
        Err(SimError::Io { path, .. }) => assert!(path.ends_with("scene.toml")),
        other => panic!("{other:?}"),
    }
}

/// Flood fill over a 5 cm lattice of robot positions: every free position of a
/// scene's static layout is reachable from every other, so any sampled goal is
/// reachable (the scenes are trainable, not mazes).
#[test]
fn builtin_scenes_free_space_is_connected() {
    for n in 1..=4 {
        let scene = Scene::builtin(n).unwrap();
        let w = World::new(scene.world.arena(), scene.world.static_shapes().to_vec(), vec![], None);
        let (res, m) = (0.05, 160usize);
        let r = 0.2 + 0.02;
        let free: Vec<bool> = (0..m * m)
            .map(|k| {
                !w.disc_collides(
                    Vec2::new((k % m) as f64 * res + res / 2.0, (k / m) as f64 * res + res / 2.0),
                    r,
                )
            })
            .collect();
        let total = free.iter().filter(|f| **f).count();
        let first = free.iter().position(|f| *f).unwrap();
        let mut seen = vec![false; m * m];
        let mut stack = vec![first];
        seen[first] = true;
        let mut reached = 0;
        while let Some(k) = stack.pop() {
            reached += 1;
            let (i, j) = ((k % m) as i64, (k / m) as i64);
            for (di, dj) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
                let (a, b) = (i + di, j + dj);
                if a >= 0 && b >= 0 && (a as usize) < m && (b as usize) < m {
                    let q = b as usize * m + a as usize;
                    if free[q] && !seen[q] {
                        seen[q] = true;
                        stack.push(q);
                    }
                }
            }
        }
        assert_eq!(reached, total, "scene {n}: {reached} of {total} free cells connected");
        assert!(total as f64 / (m * m) as f64 > 0.5, "scene {n} is mostly blocked");
    }
}

#[test]
fn scene4_thin_post_missed_by_5_beams_seen_by_60() {
    let scene = Scene::builtin(4).unwrap();
    let w = &scene.world;
    // The post at (5.3, 3.2), r 0.08, seen from 1.5 m away at a bearing of 39°
    // off the heading: between the 5-beam laser's beams (0°, ±72°, ±144°) but on
    // a beam of the 60-beam laser (−177° + 36·6° = 39°).
    let (post, r_post) = (Vec2::new(5.3, 3.2), 0.08);
    assert!(w.static_shapes().contains(&Shape::Circle { center: post, radius: r_post }));
    let p = Vec2::new(5.3 - 1.5, 3.2);
    let yaw = -39f64.to_radians();
    let (s, c) = yaw.sin_cos();
    let without: Vec<Shape> =
        w.static_shapes().iter().filter(|sh| sh.bounding_circle().0 != post).cloned().collect();
    let w_without = World::new(w.arena(), without, vec![], None);
    assert!(!w.disc_collides(p, 0.2));
    let cfg = |beams| LidarConfig { beams, fov: 2.0 * PI, min_range: 0.12, max_range: 3.5, noise_std: 0.0 };
    let mut l5 = Lidar::new(cfg(5));
    let mut l60 = Lidar::new(cfg(60));
    let with5 = l5.scan(w, p, c, s).to_vec();
    let without5 = l5.scan(&w_without, p, c, s).to_vec();
    assert_eq!(with5, without5, "the 5-beam laser should miss the post");
    let with60 = l60.scan(w, p, c, s).to_vec();
    let without60 = l60.scan(&w_without, p, c, s).to_vec();
    assert!((with60[36] - (1.5 - r_post)).abs() < 0.01, "beam 36 reads {}", with60[36]);
    assert!(without60[36] > 2.0);
    // Over random poses in Scene 4, the 60-beam laser sees the thin posts far more
    // often than the 5-beam one (measured with this fixed stream: 1509 against 398
    // poses of ~2000).
    let posts: Vec<Shape> =
        w.static_shapes().iter().filter(|sh| sh.bounding_circle().1 <= 0.08).cloned().collect();
    assert_eq!(posts.len(), 8);
    let others: Vec<Shape> =
        w.static_shapes().iter().filter(|sh| sh.bounding_circle().1 > 0.08).cloned().collect();
    let w_no_posts = World::new(w.arena(), others, vec![], None);
    let (mut seen5, mut seen60) = (0, 0);
    let mut x = 12345u64;
    let mut rnd = || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 11) as f64 / (1u64 << 53) as f64
    };
    for _ in 0..2000 {
        let p = Vec2::new(0.3 + 7.4 * rnd(), 0.3 + 7.4 * rnd());
        if w.disc_collides(p, 0.2) {
            continue;
        }
        let (s, c) = (2.0 * PI * rnd()).sin_cos();
        seen5 += (l5.scan(w, p, c, s).to_vec() != l5.scan(&w_no_posts, p, c, s)) as u32;
        seen60 += (l60.scan(w, p, c, s).to_vec() != l60.scan(&w_no_posts, p, c, s)) as u32;
    }
    assert!(seen60 > 3 * seen5, "posts detected: 5 beams {seen5}, 60 beams {seen60}");
}

#[test]
fn vec_env_auto_resets_and_keeps_final_observation() {
    let cfg = NavConfig { max_steps: 10, ..NavConfig::default() };
    let k = 3;
    let mut venv = VecEnv::new((0..k).map(|_| env(cfg.clone())).collect()).unwrap();
    assert_eq!((venv.num_envs(), venv.obs_dim(), venv.act_dim()), (3, 64, 2));
    venv.reset(Some(100));
    // Reference: env i seeded 100 + i, stepped alone with the same actions.
    let mut refs: Vec<NavEnv> = (0..k).map(|_| env(cfg.clone())).collect();
    let mut ref_obs = vec![vec![0.0f32; 64]; k];
    for (i, (e, o)) in refs.iter_mut().zip(&mut ref_obs).enumerate() {
        e.reset(Some(100 + i as u64), o);
        assert_eq!(&venv.obs()[i * 64..(i + 1) * 64], &o[..]);
    }
    let acts = [0.0f32; 6];
    for step in 1..=10 {
        venv.step(&acts).unwrap();
        for i in 0..k {
            let s = refs[i].step(&acts[..2], &mut ref_obs[i]);
            assert_eq!(venv.rewards()[i], s.reward);
            assert_eq!(venv.truncated()[i], step == 10);
            assert_eq!(venv.outcomes()[i], s.outcome);
            assert_eq!(&venv.next_obs()[i * 64..(i + 1) * 64], &ref_obs[i][..]);
            if step < 10 {
                assert!(venv.final_obs(i).is_none());
                assert_eq!(venv.obs()[i * 64..(i + 1) * 64], venv.next_obs()[i * 64..(i + 1) * 64]);
            }
        }
    }
    for i in 0..k {
        // Final observation of the finished episode, then the new episode's first.
        assert_eq!(venv.final_obs(i).unwrap(), &ref_obs[i][..]);
        let (ret, len) = venv.finished_episode(i).unwrap();
        assert_eq!(len, 10);
        assert!(ret < 0.0);
        refs[i].reset(None, &mut ref_obs[i]);
        assert_eq!(&venv.obs()[i * 64..(i + 1) * 64], &ref_obs[i][..]);
        assert_ne!(venv.obs()[i * 64 + 60], venv.next_obs()[i * 64 + 60]);
    }
    assert!(matches!(venv.step(&[0.0; 4]), Err(SimError::Shape { expected: 6, got: 4, .. })));
    assert!(VecEnv::<NavEnv>::new(vec![]).is_err());
    let mixed = vec![env(NavConfig::default()), env(NavConfig { beams: 20, ..NavConfig::default() })];
    assert!(matches!(VecEnv::new(mixed), Err(SimError::Shape { .. })));
}

#[test]
fn scene_pictures_in_docs_are_current() {
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../docs/scenes");
    for n in 1..=4 {
        let path = dir.join(format!("scene{n}.svg"));
        let on_disk = std::fs::read_to_string(&path).unwrap_or_default();
        let now = roam_sim::nav::picture::scene_picture(n).unwrap();
        assert!(
            on_disk == now,
            "{} is stale: run `cargo run -p roam-sim --example render_scenes`",
            path.display()
        );
        assert!(now.starts_with("<svg") && now.trim_end().ends_with("</svg>"));
    }
}

/// Every sampled episode of the built-in scenes is solvable well inside the step
/// budget: the shortest collision-free path (Dijkstra on a 5 cm, 8-connected
/// lattice of robot positions, static layout) from start to goal is at most 60 %
/// of the distance the robot can drive in `max_steps` at full speed.
#[test]
fn sampled_episodes_are_solvable_within_the_step_budget() {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    for n in 1..=4 {
        let cfg = NavConfig { scene: n, ..NavConfig::default() };
        let budget = cfg.max_steps as f64 * cfg.dt * cfg.max_linear_velocity;
        let mut e = env(cfg.clone());
        let scene = Scene::builtin(n).unwrap();
        let w = World::new(scene.world.arena(), scene.world.static_shapes().to_vec(), vec![], None);
        let (res, m) = (0.05, 160usize);
        let free: Vec<bool> = (0..m * m)
            .map(|k| {
                let p = Vec2::new((k % m) as f64 * res + res / 2.0, (k / m) as f64 * res + res / 2.0);
                !w.disc_collides(p, cfg.robot_radius + 0.01)
            })
            .collect();
        let cell = |p: Vec2| ((p.y / res) as usize).min(m - 1) * m + ((p.x / res) as usize).min(m - 1);
        let mut obs = vec![0.0f32; 64];
        let mut worst: f64 = 0.0;
        for seed in 0..40 {
            e.reset(Some(seed), &mut obs);
            let s = e.robot_state();
            let (src, dst) = (cell(Vec2::new(s.x, s.y)), cell(e.goal()));
            let mut dist = vec![f64::INFINITY; m * m];
            let mut heap = BinaryHeap::new();
            dist[src] = 0.0;
            heap.push((Reverse(0u64), src));
            while let Some((Reverse(dq), k)) = heap.pop() {
                let d = dq as f64 * 1e-6;
                if k == dst {
                    break;
                }
                if d > dist[k] + 1e-9 {
                    continue;
                }
                let (i, j) = ((k % m) as i64, (k / m) as i64);
                for (di, dj) in [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)] {
                    let (a, b) = (i + di, j + dj);
                    if a < 0 || b < 0 || a >= m as i64 || b >= m as i64 {
                        continue;
                    }
                    let q = b as usize * m + a as usize;
                    let nd = d + res * if di != 0 && dj != 0 { std::f64::consts::SQRT_2 } else { 1.0 };
                    if free[q] && nd < dist[q] {
                        dist[q] = nd;
                        heap.push((Reverse((nd * 1e6) as u64), q));
                    }
                }
            }
            assert!(dist[dst].is_finite(), "scene {n} seed {seed}: goal unreachable");
            worst = worst.max(dist[dst] / budget);
        }
        assert!(worst <= 0.6, "scene {n}: a shortest path uses {:.0} % of the step budget", worst * 100.0);
        println!("scene {n}: longest shortest path = {:.0} % of the step budget", worst * 100.0);
    }
}

/// A recorded fingerprint of one fixed run (Scene 2, seed 7, 2000 scripted
/// steps with resets): every observation and reward bit goes into an FNV-1a hash.
/// The simulator's trigonometry comes from the pure-Rust `libm`, so the value is
/// the same on every platform; it changes only when the simulator's behaviour
/// does. After an intended change, print the new value with
/// `cargo test -p roam-sim --release --test nav_env fingerprint -- --nocapture`
/// and update it here (and say why in the commit).
#[test]
fn fixed_run_fingerprint_is_stable() {
    const RECORDED: u64 = 0xba9b_6381_8577_19c5;
    let mut e = env(NavConfig::default());
    let mut obs = vec![0.0f32; 64];
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    let mut eat = |bits: u32| {
        for b in bits.to_le_bytes() {
            h = (h ^ b as u64).wrapping_mul(0x100_0000_01b3);
        }
    };
    e.reset(Some(7), &mut obs);
    obs.iter().for_each(|v| eat(v.to_bits()));
    for a in actions(2000, 3).chunks(2) {
        let s = e.step(a, &mut obs);
        obs.iter().for_each(|v| eat(v.to_bits()));
        eat(s.reward.to_bits());
        if s.done() {
            e.reset(None, &mut obs);
            obs.iter().for_each(|v| eat(v.to_bits()));
        }
    }
    println!("fingerprint = {h:#018x}");
    assert_eq!(h, RECORDED, "the fixed run changed: fingerprint {h:#018x}");
}
