//! Writes a probe for `bench/load_actor.py`: loads the actor of a roam checkpoint
//! (TD3 or DDPG, `actor.*` tensors; ReLU hidden layers, tanh output), runs it on
//! fixed inputs and writes `{"inputs": [[..]], "outputs": [[..]]}` as JSON.
//!
//! `cargo run --release -p roam-rl --example export_actor -- CHECKPOINT PROBE.json`

use rand::SeedableRng;
use roam_rl::checkpoint::Checkpoint;
use roam_rl::nn::{Activation, Mlp};
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 3 {
        return Err("usage: export_actor CHECKPOINT PROBE.json".into());
    }
    let ck = Checkpoint::load(Path::new(&args[1]))?;
    // Layer widths from the weight shapes actor.0.weight, actor.2.weight, …
    let mut dims = Vec::new();
    let mut l = 0;
    while let Some((shape, _)) = ck.tensors.get(&format!("actor.{}.weight", 2 * l)) {
        if l == 0 {
            dims.push(shape[1]);
        }
        dims.push(shape[0]);
        l += 1;
    }
    if dims.is_empty() {
        return Err("checkpoint has no actor.0.weight".into());
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut actor = Mlp::new(&dims, Activation::Relu, Activation::Tanh, &mut rng);
    ck.load_mlp("actor", &mut actor)?;
    let n = 8;
    let inputs: Vec<f32> = (0..n * dims[0]).map(|i| ((i as f32) * 0.731).sin() * 1.5).collect();
    let outputs = actor.forward(&inputs, n).to_vec();
    let rows = |v: &[f32], w: usize| v.chunks(w).map(|r| r.to_vec()).collect::<Vec<_>>();
    let json = format!(
        "{{\"dims\": {:?}, \"inputs\": {:?}, \"outputs\": {:?}}}",
        dims,
        rows(&inputs, dims[0]),
        rows(&outputs, *dims.last().unwrap())
    );
    std::fs::write(&args[2], json)?;
    println!("actor {dims:?}: wrote {n} probe rows to {}", args[2]);
    Ok(())
}
