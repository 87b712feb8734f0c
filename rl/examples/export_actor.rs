//! Writes a probe for `bench/load_actor.py`: loads the served network of a roam
//! checkpoint (TD3/DDPG `actor.*`, Double DQN `q.*`) with the activations its
//! `roam.checkpoint` metadata names (ReLU hidden, tanh output for files without
//! it), runs it on fixed inputs and writes `{"inputs": [[..]], "outputs": [[..]]}`.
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
    let prefix = if ck.meta_str("algo")? == "ddqn" { "q" } else { "actor" };
    // Layer widths from the weight shapes actor.0.weight, actor.2.weight, …
    let mut dims = Vec::new();
    let mut l = 0;
    while let Some((shape, _)) = ck.tensors.get(&format!("{prefix}.{}.weight", 2 * l)) {
        if l == 0 {
            dims.push(shape[1]);
        }
        dims.push(shape[0]);
        l += 1;
    }
    if dims.is_empty() {
        return Err(format!("checkpoint has no {prefix}.0.weight").into());
    }
    let acts = activations(&ck, dims.len() - 1)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut actor = Mlp::with_activations(&dims, &acts, &mut rng)?;
    ck.load_mlp(prefix, &mut actor)?;
    let n = 8;
    let inputs: Vec<f32> = (0..n * dims[0]).map(|i| ((i as f32) * 0.731).sin() * 1.5).collect();
    let outputs = actor.forward(&inputs, n).to_vec();
    let rows = |v: &[f32], w: usize| v.chunks(w).map(|r| r.to_vec()).collect::<Vec<_>>();
    let json = format!(
        "{{\"dims\": {:?}, \"activations\": {:?}, \"inputs\": {:?}, \"outputs\": {:?}}}",
        dims,
        acts.iter().map(|a| a.as_str()).collect::<Vec<_>>(),
        rows(&inputs, dims[0]),
        rows(&outputs, *dims.last().unwrap())
    );
    std::fs::write(&args[2], json)?;
    println!("actor {dims:?}: wrote {n} probe rows to {}", args[2]);
    Ok(())
}

/// One activation per layer from the metadata's `network.activations`; ReLU
/// hidden and tanh output (the actor's) where the file has no metadata.
fn activations(ck: &Checkpoint, layers: usize) -> Result<Vec<Activation>, Box<dyn std::error::Error>> {
    let Some(json) = ck.meta.get("roam.checkpoint") else {
        let mut acts = vec![Activation::Relu; layers];
        acts[layers - 1] = Activation::Tanh;
        return Ok(acts);
    };
    let meta: serde_json::Value = serde_json::from_str(json)?;
    let acts: Vec<Activation> = serde_json::from_value(meta["network"]["activations"].clone())?;
    if acts.len() != layers {
        return Err(format!("{} activations for {layers} layers", acts.len()).into());
    }
    Ok(acts)
}
