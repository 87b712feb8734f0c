//! Cost of plan's linear algebra (criterion, small sizes so each case runs in
//! seconds): fitting NMF to recorded laser scans (Frobenius and KL objectives) and
//! building a belief compression of the 16-cell corridor (32 states): the lossless
//! value-directed compression (Krylov basis + least squares for every `G̃^{a,z}`)
//! and VDC-NMF of rank 8 (100 NMF sweeps). These are the dense products and solves that
//! docs/benchmarks.md compares before and after the move to nalgebra.
//!
//! Run: `cargo bench -p roam-plan --bench linalg -- --warm-up-time 1 --measurement-time 3`.

use criterion::{Criterion, criterion_group, criterion_main};
use roam_plan::nmf::{NmfConfig, Objective, fit};
use roam_plan::pomdp::compression::{VdcNmfConfig, vdc_lossless, vdc_nmf};
use roam_plan::scan_reduction::record_scans;
use roam_sim::nav::{NavConfig, NavEnv, Scene};
use std::hint::black_box;
use std::time::Duration;

fn bench(c: &mut Criterion) {
    let env = NavEnv::with_scene(NavConfig::default(), Scene::builtin(2).expect("scene 2"))
        .expect("default config");
    let mut g = c.benchmark_group("linalg");
    g.sample_size(10).measurement_time(Duration::from_secs(3)).warm_up_time(Duration::from_millis(500));

    // 60 beams × 200 scans, rank 20, 20 sweeps.
    let scans = record_scans(&env, 200, 0, 5);
    for (name, objective) in [
        ("nmf_fit_frobenius_60x200_r20_x20", Objective::Frobenius),
        ("nmf_fit_kl_60x200_r20_x20", Objective::KullbackLeibler),
    ] {
        let cfg = NmfConfig { rank: 20, iters: 20, objective, seed: 0 };
        g.bench_function(name, |b| b.iter(|| fit(black_box(&scans), &cfg).unwrap().error));
    }

    let p = roam_plan::pomdp::corridor::corridor(16).flatten().unwrap();
    g.bench_function("vdc_lossless_build_32", |b| b.iter(|| vdc_lossless(black_box(&p)).unwrap().dim()));
    let cfg = VdcNmfConfig { iters: 100, ..VdcNmfConfig::new(8) };
    g.bench_function("vdc_nmf_build_32_r8_x100", |b| b.iter(|| vdc_nmf(black_box(&p), &cfg).unwrap().dim()));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
