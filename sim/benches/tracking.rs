//! Steps per second of the trajectory-tracking env (default config: circle,
//! default disturbance, 10 RK4 sub-steps per 0.1 s step), alone and with the PD
//! controller in the loop. `cargo bench -p roam-sim --bench tracking`.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use roam_sim::Env;
use roam_sim::tracking::{PdController, PdGains, TrackingConfig, TrackingController, TrackingEnv};
use std::hint::black_box;
use std::time::Duration;

const STEPS: u64 = 10_000;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("tracking_env");
    g.throughput(Throughput::Elements(STEPS));
    g.measurement_time(Duration::from_secs(3)).sample_size(20).warm_up_time(Duration::from_secs(1));

    let cfg = TrackingConfig::default();
    let mut env = TrackingEnv::new(cfg.clone()).unwrap();
    let mut obs = [0f32; 10];
    env.reset(Some(0), &mut obs);
    g.bench_function("step", |b| {
        b.iter(|| {
            for k in 0..STEPS {
                let a = [0.4 + 0.1 * ((k % 7) as f32 - 3.0) * 0.1, 0.05];
                let s = env.step(black_box(&a), &mut obs);
                if s.done() {
                    env.reset(None, &mut obs);
                }
            }
            black_box(obs[0])
        })
    });

    let mut env = TrackingEnv::new(cfg.clone()).unwrap();
    env.reset(Some(0), &mut obs);
    let mut pd = PdController::new(PdGains::default(), &cfg.robot);
    g.bench_function("step_with_pd", |b| {
        b.iter(|| {
            for _ in 0..STEPS {
                let a = pd.control(env.state(), env.reference(), cfg.control_period);
                let s = env.step(&a, &mut obs);
                if s.done() {
                    env.reset(None, &mut obs);
                    pd.reset();
                }
            }
            black_box(obs[0])
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
