//! Steps per second of the navigation simulator (criterion): one env in Scene 2
//! at 20, 60, 80 and 180 beams, a VecEnv of 64 envs, and a ROS-map world. Actions
//! come from a precomputed table of uniform random actions, so the bench measures
//! the simulator and not the random number generator. Episodes auto-reset.
//!
//! Run: `cargo bench -p roam-sim --bench nav`. Throughput is reported in
//! elements (= env steps) per second.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use roam_sim::nav::{NavConfig, NavEnv};
use roam_sim::{Env, VecEnv};
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Duration;

const TABLE: usize = 4096;

fn action_table() -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    (0..TABLE * 2).map(|_| rng.random_range(-1.0f32..1.0)).collect()
}

fn bench_single(c: &mut Criterion, name: &str, cfg: NavConfig) {
    let mut env = NavEnv::new(cfg).expect("bench config is valid");
    let mut obs = vec![0.0f32; env.observation_space().dim()];
    env.reset(Some(1), &mut obs);
    let table = action_table();
    let mut k = 0usize;
    let mut g = c.benchmark_group("nav_env");
    g.throughput(Throughput::Elements(1));
    g.bench_function(name, |b| {
        b.iter(|| {
            let a = &table[2 * k..2 * k + 2];
            k = (k + 1) % TABLE;
            let s = env.step(a, &mut obs);
            if s.done() {
                env.reset(None, &mut obs);
            }
            black_box(&obs);
        })
    });
    g.finish();
}

fn nav(c: &mut Criterion) {
    for beams in [20, 60, 80, 180] {
        bench_single(c, &format!("scene2_{beams}_beams"), NavConfig { beams, ..NavConfig::default() });
    }
    let map = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/map.yaml");
    bench_single(c, "ros_map_60_beams", NavConfig { map: Some(map), ..NavConfig::default() });

    let k = 64;
    let envs = (0..k).map(|_| NavEnv::new(NavConfig::default()).expect("default config is valid")).collect();
    let mut venv = VecEnv::new(envs).expect("same spaces");
    venv.reset(Some(1));
    let table = action_table();
    let mut off = 0usize;
    let mut g = c.benchmark_group("vec_env");
    g.throughput(Throughput::Elements(k as u64));
    g.bench_function("scene2_60_beams_x64", |b| {
        b.iter(|| {
            let start = (off * 2) % (TABLE * 2 - 2 * k);
            off = (off + 7) % TABLE;
            venv.step(&table[start..start + 2 * k]).expect("right length");
            black_box(venv.obs());
        })
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().measurement_time(Duration::from_secs(3)).warm_up_time(Duration::from_secs(1)).sample_size(20);
    targets = nav
}
criterion_main!(benches);
