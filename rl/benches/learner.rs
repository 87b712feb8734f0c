//! Criterion benchmarks of the learner's hot path: one TD3 update (actor
//! 24→h→h→2, twin critics 26→h→h→1, batch 256) at 256×256 on 1 and 2 threads,
//! 64×64 and 400×300, and the actor's forward pass at batch 1, 16, 64, 256 (the
//! inference role's batch sizes). Kept short (few samples, seconds each).

use criterion::{Criterion, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use roam_rl::agent::Agent;
use roam_rl::nn::{Activation, Mlp};
use roam_rl::replay::Batch;
use roam_rl::td3::{Td3, Td3Config};
use std::hint::black_box;
use std::time::Duration;

fn batch(rng: &mut ChaCha8Rng) -> Batch {
    let mut b = Batch::new(256, 24, 2);
    for v in
        b.obs.iter_mut().chain(b.next_obs.iter_mut()).chain(b.action.iter_mut()).chain(b.reward.iter_mut())
    {
        *v = rng.random_range(-1.0..1.0);
    }
    b
}

fn td3_update(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let b = batch(&mut rng);
    let mut g = c.benchmark_group("td3_update_batch256");
    g.sample_size(10).measurement_time(Duration::from_secs(4)).warm_up_time(Duration::from_secs(1));
    for (name, hidden, threads) in [
        ("256x256_1thread", vec![256, 256], 1),
        ("256x256_2threads", vec![256, 256], 2),
        ("64x64_1thread", vec![64, 64], 1),
        ("400x300_1thread", vec![400, 300], 1),
    ] {
        let mut td3 = Td3::new(24, 2, Td3Config { hidden, threads, ..Default::default() }, 0);
        g.bench_function(name, |bench| bench.iter(|| black_box(td3.update(&b))));
    }
    g.finish();
}

fn actor_forward(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut actor = Mlp::new(&[24, 256, 256, 2], Activation::Relu, Activation::Tanh, &mut rng);
    actor.reserve(256);
    let x: Vec<f32> = (0..256 * 24).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut g = c.benchmark_group("actor_forward_24x256x256x2");
    g.sample_size(20).measurement_time(Duration::from_secs(2)).warm_up_time(Duration::from_millis(500));
    for b in [1usize, 16, 64, 256] {
        g.bench_function(format!("batch{b}"), |bench| {
            bench.iter(|| black_box(actor.forward(&x[..b * 24], b)[0]))
        });
    }
    g.finish();
}

criterion_group!(benches, td3_update, actor_forward);
criterion_main!(benches);
