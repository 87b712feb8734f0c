use roam_rl::agent::Agent;
use roam_rl::td3::{Td3, Td3Config};
use roam_rl::replay::Batch;
use rand::{Rng, SeedableRng};
use std::time::Instant;
fn main() {
    let threads: usize = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(1);
    let mut td3 = Td3::new(24, 2, Td3Config { threads, ..Default::default() }, 0);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut b = Batch::new(256, 24, 2);
    for v in b.obs.iter_mut().chain(b.next_obs.iter_mut()).chain(b.action.iter_mut()).chain(b.reward.iter_mut()) { *v = rng.random_range(-1.0..1.0); }
    for _ in 0..20 { td3.update(&b); }
    for _ in 0..3 {
        let t = Instant::now(); let n = 300;
        for _ in 0..n { td3.update(&b); }
        let s = t.elapsed().as_secs_f64();
        println!("threads {threads}: {:.1} updates/s, {:.1} GFLOP/s", n as f64 / s, td3.flops_per_update() * n as f64 / s / 1e9);
    }
}
