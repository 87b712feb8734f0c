//! Cost of the global planner's hot parts (criterion): one eq. 27 evaluation
//! (m = 8 headings: 8 lidar probes + batched policy/critic) with the hand-written
//! stand-ins, building a Scene 2 roadmap (150 points, k = 10) with value linkage
//! and with straight-line checks, a roadmap query, NMF transform of a scan, and one
//! POMDP belief update on the 64-cell corridor (128 states): plain, pruned (eqs.
//! 14–17; dense and sparse) and compressed (lossless VDC, 64 dimensions).
//!
//! Run: `cargo bench -p roam-plan --bench prm`.

use criterion::{Criterion, criterion_group, criterion_main};
use roam_plan::nmf::{NmfConfig, fit};
use roam_plan::policy::{ClearanceCritic, GoToGoal};
use roam_plan::pomdp::belief::{PrunedUpdater, SparseBelief, update_exact, update_pruned};
use roam_plan::pomdp::compression::vdc_lossless;
use roam_plan::prm::{PrmConfig, Roadmap, StraightLineCheck, ValueLinkage, ValueLinkageConfig};
use roam_plan::scan_reduction::record_scans;
use roam_sim::nav::{NavConfig, NavEnv, Scene, Vec2};
use std::hint::black_box;
use std::time::Duration;

fn env() -> NavEnv {
    NavEnv::with_scene(NavConfig::default(), Scene::builtin(2).expect("scene 2")).expect("default config")
}

fn bench(c: &mut Criterion) {
    let env = env();
    let critic = ClearanceCritic::for_env(&env);
    let mut g = c.benchmark_group("prm");
    g.sample_size(10).measurement_time(Duration::from_secs(3)).warm_up_time(Duration::from_millis(500));

    let mut vl =
        ValueLinkage::new(env.clone(), GoToGoal::default(), critic.clone(), ValueLinkageConfig::default())
            .unwrap();
    g.bench_function("eq27_weight_m8", |b| {
        b.iter(|| black_box(vl.weight(black_box(Vec2::new(1.0, 1.0)), black_box(Vec2::new(2.5, 1.2)))))
    });

    let cfg = PrmConfig::default();
    g.bench_function("build_value_linkage_150", |b| {
        b.iter(|| Roadmap::build(env.world(), &cfg, &mut vl).unwrap().edge_count())
    });
    let mut sl = StraightLineCheck::new(env.world().clone(), cfg.robot_radius, 0.05);
    g.bench_function("build_straight_line_150", |b| {
        b.iter(|| Roadmap::build(env.world(), &cfg, &mut sl).unwrap().edge_count())
    });
    let mut map = Roadmap::build(env.world(), &cfg, &mut sl).unwrap();
    g.bench_function("query_straight_line", |b| {
        b.iter(|| map.query(Vec2::new(0.6, 0.6), Vec2::new(7.3, 7.3), &mut sl).unwrap().map(|p| p.length))
    });

    let scans = record_scans(&env, 300, 0, 5);
    let model = fit(&scans, &NmfConfig { rank: 20, iters: 150, ..Default::default() }).unwrap().model;
    let v: Vec<f64> = scans.column(0).iter().copied().collect();
    let (mut h, mut scratch) = (vec![0.0; 20], vec![0.0; 40]);
    g.bench_function("nmf_transform_60_to_20_x200", |b| {
        b.iter(|| {
            model.transform_into(black_box(&v), 200, &mut h, &mut scratch);
            h[0]
        })
    });

    // A belief a few steps into an episode from cell 0 (support: a few cells).
    let p = roam_plan::pomdp::corridor::corridor(64).flatten().unwrap();
    let mut belief = vec![0.0; p.n_states];
    belief[p.state_index(&[0, 0])] = 0.5;
    belief[p.state_index(&[0, 1])] = 0.5;
    for z in [62, 61, 60] {
        belief = update_exact(&p, &belief, 1, z).unwrap().0;
    }
    g.bench_function("belief_update_plain_128", |b| b.iter(|| update_exact(&p, black_box(&belief), 1, 59)));
    g.bench_function("belief_update_pruned_128", |b| b.iter(|| update_pruned(&p, black_box(&belief), 1, 59)));
    let sparse = SparseBelief::from_dense(&belief);
    let (mut updater, mut next) = (PrunedUpdater::new(&p), SparseBelief::default());
    g.bench_function("belief_update_pruned_sparse_128", |b| {
        b.iter(|| updater.update(&p, black_box(&sparse), 1, 59, &mut next))
    });
    let vdc = vdc_lossless(&p).unwrap();
    let compressed = vdc.compress(&belief);
    g.bench_function("belief_update_vdc_64", |b| b.iter(|| vdc.update(black_box(&compressed), 1, 59)));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
