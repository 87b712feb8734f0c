//! Guards on the navigation simulator's optimised hot path (lidar scan, collision
//! check, observation): the fast lidar agrees with a plain reference ray caster on
//! many random poses in every scene, and whole `VecEnv` trajectories stay bit
//! for bit what they were before the hot path was optimised (a fingerprint of
//! every observation, reward and flag, recorded with the straightforward code).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use roam_sim::VecEnv;
use roam_sim::nav::geometry::Vec2;
use roam_sim::nav::lidar::{Lidar, LidarConfig};
use roam_sim::nav::{NavConfig, NavEnv, Scene, World};
use std::f64::consts::PI;
use std::path::PathBuf;

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)
}

/// Every world the simulator ships: the four built-in scenes and the test ROS map
/// (a grid) alone and inside a scene with shapes.
fn every_scene() -> Vec<Scene> {
    let mut v: Vec<Scene> = (1..=4).map(|i| Scene::builtin(i).expect("built-in scene")).collect();
    v.push(Scene::from_ros_map(&data("map.yaml")).expect("test map"));
    v.push(Scene::load(&data("map_scene.toml")).expect("test map scene"));
    v
}

/// The straightforward reference: every beam cast on its own against every shape
/// (`World::ray_cast` tests each one), then floored at the minimum range.
fn reference_scan(l: &Lidar, w: &World, p: Vec2, c: f64, s: f64) -> Vec<f64> {
    let cfg = l.config();
    (0..l.beams()).map(|i| w.ray_cast(p, l.beam_dir(i, c, s), cfg.max_range).max(cfg.min_range)).collect()
}

#[test]
fn fast_lidar_matches_the_reference_ray_caster_in_every_scene() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let mut checked = 0usize;
    for scene in every_scene() {
        let mut w = scene.world;
        let (lo, hi) = w.extent();
        for (beams, fov_deg) in [(60, 360.0), (20, 360.0), (181, 360.0), (1, 360.0), (37, 270.0), (8, 90.0)] {
            let mut l = Lidar::new(LidarConfig {
                beams,
                fov: f64::to_radians(fov_deg),
                min_range: 0.12,
                max_range: 3.5,
                noise_std: 0.0,
            });
            for k in 0..400 {
                // Poses anywhere in the extent, also inside obstacles and on walls;
                // moving obstacles at assorted times.
                if w.has_moving() {
                    w.set_time(k as f64 * 0.37);
                }
                let p = Vec2::new(rng.random_range(lo.x..hi.x), rng.random_range(lo.y..hi.y));
                let h: f64 = rng.random_range(-PI..PI);
                let (s, c) = h.sin_cos();
                let got = l.scan(&w, p, c, s).to_vec();
                let want = reference_scan(&l, &w, p, c, s);
                for (i, (g, r)) in got.iter().zip(&want).enumerate() {
                    assert!(
                        (g - r).abs() < 1e-9,
                        "{}: beam {i}/{beams} (fov {fov_deg}°) at {p:?}, heading {h}: fast {g} vs reference {r}",
                        scene.name
                    );
                }
                checked += beams;
            }
        }
    }
    assert!(checked > 600_000, "beams checked: {checked}");
}

/// FNV-1a over the bits of every observation, reward and flag of `steps` steps of
/// 16 envs in `cfg` (seeded, fixed pseudo-random actions, auto-reset).
fn trajectory_fingerprint(cfg: NavConfig, steps: usize) -> u64 {
    let envs = (0..16).map(|_| NavEnv::new(cfg.clone()).expect("valid config")).collect();
    let mut v = VecEnv::new(envs).expect("same spaces");
    v.reset(Some(5));
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    let mut eat = |x: u64| {
        h ^= x;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    };
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut actions = vec![0.0f32; 32];
    for _ in 0..steps {
        actions.iter_mut().for_each(|a| *a = rng.random_range(-1.0f32..1.0));
        v.step(&actions).expect("right length");
        v.obs().iter().chain(v.next_obs()).for_each(|o| eat(o.to_bits() as u64));
        v.rewards().iter().for_each(|r| eat(r.to_bits() as u64));
        v.terminated().iter().zip(v.truncated()).for_each(|(a, b)| eat(*a as u64 | (*b as u64) << 1));
    }
    h
}

#[test]
fn trajectories_are_bit_identical_to_the_reference_implementation() {
    let map = NavConfig { map: Some(data("map.yaml")), ..NavConfig::default() };
    let cases = [
        ("scene 1", NavConfig { scene: 1, ..NavConfig::default() }, 0x36954d561966c1c5),
        ("scene 2 (defaults)", NavConfig::default(), 0x47de063035d80f9c),
        ("scene 3", NavConfig { scene: 3, ..NavConfig::default() }, 0x8533858a8823ffc4),
        // Scene 4 is the thin-post scene that was Scene 3 until issue 11: its
        // fingerprint is that scene's.
        ("scene 4", NavConfig { scene: 4, ..NavConfig::default() }, 0x290b4200072d5ba4),
        ("scene 2, 20 beams", NavConfig { beams: 20, ..NavConfig::default() }, 0xcff7b6e019c7553b),
        (
            "scene 2, 270°, 45 beams",
            NavConfig { beams: 45, fov_deg: 270.0, ..NavConfig::default() },
            0x3bf898f7b7bb6882,
        ),
        ("ros map", map, 0x03f8576f10b3a21b),
    ];
    let mut report = String::new();
    let mut ok = true;
    for (name, cfg, want) in cases {
        let got = trajectory_fingerprint(cfg, 3000);
        report.push_str(&format!("{name}: {got:#018x}\n"));
        ok &= got == want;
    }
    assert!(ok, "trajectory fingerprints changed:\n{report}");
}
