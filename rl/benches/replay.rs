//! Replay sampling on the learner's hot path (criterion): one minibatch of 256 rows
//! (the 256 × 256 experiments' batch; 24-dim states, 2-dim actions) from a full
//! replay of 1,000,000 transitions, drawn uniformly and by priority
//! (`replay.priority.alpha = 0.6`: the sum-tree draw and the importance weights,
//! `rl/src/priority.rs`), the sum-tree draw alone, and the priority update that
//! follows each prioritized update (256 sum-tree writes).
//!
//! Run: `cargo bench -p roam-rl --bench replay`.

use criterion::{Criterion, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use roam_rl::priority::{Priorities, PriorityConfig};
use roam_rl::replay::{Batch, Replay, Transition};
use std::hint::black_box;

const CAPACITY: usize = 1_000_000;
const OBS: usize = 24;
const ACT: usize = 2;
const BATCH: usize = 256;

fn full(priority: PriorityConfig) -> Replay {
    let mut r = Replay::new(CAPACITY, OBS, ACT, 0).unwrap().with_priorities(priority);
    let mut obs = [0.5f32; OBS];
    for k in 0..CAPACITY {
        obs[0] = (k % 1000) as f32;
        let t = Transition {
            obs: &obs,
            action: &[0.1; ACT],
            reward: 1.0,
            next_obs: &obs,
            terminated: false,
            steps: 1,
        };
        r.push(t).unwrap();
    }
    r
}

fn replay(c: &mut Criterion) {
    let mut g = c.benchmark_group("replay_sample_256_of_1m");
    let mut batch = Batch::new(BATCH, OBS, ACT);
    let mut uniform = full(PriorityConfig::default());
    g.bench_function("uniform", |b| b.iter(|| uniform.sample(black_box(&mut batch)).unwrap()));
    drop(uniform);
    let mut prio = full(PriorityConfig { alpha: 0.6, ..PriorityConfig::default() });
    // Spread priorities as a learner's TD errors would (|δ| from 0 to 10).
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut td = vec![0.0f32; BATCH];
    for start in (0..CAPACITY).step_by(BATCH) {
        for (i, (s, d)) in batch.slot.iter_mut().zip(td.iter_mut()).enumerate() {
            (*s, *d) = ((start + i) % CAPACITY, rng.random_range(0.0..10.0));
        }
        prio.update_priorities(&batch, &td);
    }
    g.bench_function("prioritized", |b| b.iter(|| prio.sample(black_box(&mut batch)).unwrap()));
    g.bench_function("prioritized_update", |b| {
        b.iter(|| {
            td.iter_mut().for_each(|d| *d = rng.random_range(0.0..10.0));
            prio.update_priorities(black_box(&batch), &td)
        })
    });
    // The sum-tree draw alone (slots and weights, no row copies), all leaves equal.
    let cfg = PriorityConfig { alpha: 0.6, ..PriorityConfig::default() };
    let mut tree = Priorities::new(CAPACITY, cfg);
    (0..CAPACITY).for_each(|i| tree.on_insert(i));
    let (mut slots, mut weights) = (vec![0usize; BATCH], vec![0.0f32; BATCH]);
    g.bench_function("prioritized_draw_only", |b| {
        b.iter(|| tree.draw(&mut rng, CAPACITY, black_box(&mut slots), &mut weights))
    });
    g.finish();
}

criterion_group!(benches, replay);
criterion_main!(benches);
