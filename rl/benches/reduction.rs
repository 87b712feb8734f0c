//! The laser reductions on the hot path (criterion): one observation of Scene 2's
//! 60-beam lidar reduced to 20 numbers by min-pooling and by the NMF encoder
//! (`env.nmf.encode_iters` / `encode_tol` defaults and a few other settings), on
//! scans recorded from random-action rollouts, cycling through 512 of them; and the
//! basis fit itself with the default `[env.nmf]` (2,000 scans, 200 sweeps).
//!
//! Run: `cargo bench -p roam-rl --bench reduction`. Before the benches it prints
//! the mean encoder sweeps per scan and the relative reconstruction error for each
//! setting, so the time per call and the quality sit side by side.

use criterion::{Criterion, criterion_group, criterion_main};
use roam_rl::nmf::{EncodeParams, NmfConfig, NmfReducer, encode};
use roam_rl::reducer::{ReductionKind, ReductionSpec};
use roam_rl::reduction::{MinPool, StateReducer};
use roam_sim::nav::{NavConfig, NavEnv};
use roam_sim::{Env, nav::Scene};
use std::hint::black_box;
use std::sync::Arc;
use std::time::Duration;

const SETTINGS: [(usize, f64); 6] = [(100, 1e-4), (50, 1e-3), (10, 0.0), (20, 0.0), (30, 0.0), (200, 0.0)];

fn quality(basis: &roam_rl::nmf::NmfBasis, scans: &[f32], p: EncodeParams) -> (f64, f64) {
    let (n, r) = (basis.beams(), basis.rank());
    let (mut h, mut s) = (vec![0.0f32; r], vec![0.0f32; 2 * r]);
    let (mut sweeps, mut err, mut norm) = (0usize, 0.0f64, 0.0f64);
    for v in scans.chunks(n) {
        sweeps += encode(basis.w(), basis.gram(), v, p, &mut h, &mut s);
        for (row, &x) in basis.w().chunks(r).zip(v) {
            let rec: f32 = row.iter().zip(&h).map(|(w, h)| w * h).sum();
            err += f64::from(rec - x).powi(2);
            norm += f64::from(x).powi(2);
        }
    }
    (sweeps as f64 / (scans.len() / n) as f64, (err / norm).sqrt())
}

fn reduction(c: &mut Criterion) {
    let cfg = NavConfig { beams: 60, scene: 2, ..NavConfig::default() };
    let mut env = NavEnv::with_scene(cfg.clone(), Scene::builtin(2).unwrap()).unwrap();
    let raw = env.observation_space().dim();
    let spec = ReductionSpec { kind: ReductionKind::Nmf, beams: 60, bins: 20, nmf: NmfConfig::default() };
    let t = std::time::Instant::now();
    let basis = Arc::new(spec.fit_basis(&mut env).unwrap());
    eprintln!("fit, default [env.nmf] (2000 scans, 200 sweeps): {:.2} s", t.elapsed().as_secs_f64());
    let held_out = roam_rl::nmf::record_scans(&mut env, 60, 512, 12_345, 4);
    let obs: Vec<Vec<f32>> = held_out
        .chunks(60)
        .map(|v| {
            let mut o = vec![0.5f32; raw];
            o[..60].copy_from_slice(v);
            o
        })
        .collect();
    let mut g = c.benchmark_group("reduction");
    let pool = MinPool::new(raw, 60, 20).unwrap();
    let mut out = vec![0.0f32; pool.out_dim()];
    let mut k = 0;
    g.bench_function("minpool_60_to_20", |b| {
        b.iter(|| {
            k = (k + 1) % obs.len();
            pool.reduce(black_box(&obs[k]), &mut out);
            out[0]
        })
    });
    for (iters, tol) in SETTINGS {
        let p = EncodeParams { iters, tol };
        let (sweeps, err) = quality(&basis, &held_out, p);
        eprintln!("nmf iters {iters} tol {tol}: {sweeps:.1} sweeps per scan, relative error {err:.4}");
        let r = NmfReducer::new(raw, basis.clone(), p).unwrap();
        g.bench_function(format!("nmf_60_to_20_iters{iters}_tol{tol}"), |b| {
            b.iter(|| {
                k = (k + 1) % obs.len();
                r.reduce(black_box(&obs[k]), &mut out);
                out[0]
            })
        });
    }
    g.finish();
    let scans = roam_rl::nmf::record_scans(&mut env, 60, 2000, 0, 4);
    let mut g = c.benchmark_group("nmf_fit");
    g.sample_size(10);
    g.bench_function("fit_60x2000_r20_x200", |b| {
        b.iter(|| roam_rl::nmf::fit_basis(black_box(&scans), 60, 20, 200, 0).unwrap())
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(3));
    targets = reduction
}
criterion_main!(benches);
