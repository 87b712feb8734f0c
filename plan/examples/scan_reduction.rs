//! NMF vs min-pooling reconstruction error on NavEnv scans (docs/paper.md §4), for
//! 5, 10 and 20 features and three seeds, in Scenes 1, 2 and 3.
//!
//! `cargo run --release -p roam-plan --example scan_reduction`

use roam_plan::scan_reduction::{compare_reductions, record_scans};
use roam_sim::nav::{NavConfig, NavEnv, Scene};

fn main() -> anyhow::Result<()> {
    println!("| scene | features | seed | NMF rel. error | min-pool rel. error |");
    println!("|---|---|---|---|---|");
    for scene in [1, 2, 3, 4] {
        let env = NavEnv::with_scene(NavConfig::default(), Scene::builtin(scene)?)?;
        for seed in [0u64, 1, 2] {
            let train = record_scans(&env, 300, seed * 100_000, 5);
            let test = record_scans(&env, 100, seed * 100_000 + 50_000, 5);
            for features in [5, 10, 20] {
                let c = compare_reductions(&train, &test, features, 150)?;
                println!("| {scene} | {features} | {seed} | {:.3} | {:.3} |", c.nmf_error, c.min_pool_error);
            }
        }
    }
    Ok(())
}
