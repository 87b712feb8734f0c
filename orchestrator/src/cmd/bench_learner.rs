//! `orchestrator bench learner`: learner updates per second on a fixed synthetic
//! minibatch (default: TD3, actor 24→256→256→2, twin critics 26→256→256→1, batch
//! 256 — the paper's reduced navigation state), the achieved GFLOP/s, and the
//! machine's f32 matrix-multiply peak measured in the same command with a large
//! `gemm` call on the same number of threads, so the fraction is from one run.

use crate::cli::BenchLearnerArgs;
use anyhow::{Result, bail};
use roam_config::AlgoKind;
use roam_rl::agent::Agent;
use roam_rl::ddpg::{Ddpg, DdpgConfig};
use roam_rl::ddqn::{Ddqn, DdqnConfig};
use roam_rl::replay::Batch;
use roam_rl::td3::{Td3, Td3Config};
use std::time::Instant;

pub fn run(args: BenchLearnerArgs) -> Result<()> {
    if args.batch == 0 || args.hidden.is_empty() || args.hidden.contains(&0) || args.obs == 0 || args.act == 0
    {
        bail!("--batch, --obs, --act and every --hidden width must be >= 1");
    }
    if !(1..=64).contains(&args.threads) {
        bail!("--threads {}: must lie in 1..=64", args.threads);
    }
    if args.critic_layer_norm && args.algo == AlgoKind::Ddqn {
        bail!("--critic-layer-norm: TD3 and DDPG only (Double DQN's Q-network is the acting network)");
    }
    let (mut agent, flops) = agent(&args);
    let batch = synthetic_batch(args.batch, args.obs, args.act);
    for _ in 0..10 {
        agent.update(&batch);
    }
    let start = Instant::now();
    let mut n = 0u64;
    while start.elapsed().as_secs_f64() < args.seconds || n < 10 {
        agent.update(&batch);
        n += 1;
    }
    report(&args, flops, n, start.elapsed().as_secs_f64());
    Ok(())
}

/// The measured algorithm, and its FLOPs per update where known (TD3).
fn agent(args: &BenchLearnerArgs) -> (Box<dyn Agent>, Option<f64>) {
    let (o, a, hidden, batch_size, threads) =
        (args.obs, args.act, args.hidden.clone(), args.batch, args.threads);
    let critic_layer_norm = args.critic_layer_norm;
    match args.algo {
        AlgoKind::Td3 => {
            let cfg = Td3Config { hidden, batch_size, threads, critic_layer_norm, ..Default::default() };
            let t = Td3::new(o, a, cfg, 0);
            let flops = t.flops_per_update();
            (Box::new(t), Some(flops))
        }
        AlgoKind::Ddpg => {
            let cfg = DdpgConfig { hidden, batch_size, threads, critic_layer_norm, ..Default::default() };
            (Box::new(Ddpg::new(o, a, cfg, 0)), None)
        }
        AlgoKind::Ddqn => {
            let cfg = DdqnConfig { hidden, batch_size, threads, ..Default::default() };
            (Box::new(Ddqn::new(o, a, cfg, 0)), None)
        }
    }
}

/// A fixed, varied synthetic batch (the update's cost does not depend on values).
fn synthetic_batch(b: usize, o: usize, a: usize) -> Batch {
    let mut batch = Batch::new(b, o, a);
    let f = |i: usize, k: f32| ((i as f32 * k).sin() * 0.9).clamp(-1.0, 1.0);
    batch.obs.iter_mut().enumerate().for_each(|(i, v)| *v = f(i, 0.37));
    batch.next_obs.iter_mut().enumerate().for_each(|(i, v)| *v = f(i, 0.41));
    batch.action.iter_mut().enumerate().for_each(|(i, v)| *v = f(i, 0.53));
    batch.reward.iter_mut().enumerate().for_each(|(i, v)| *v = f(i, 0.11));
    batch
}

/// `n` updates in `secs`: the human line on stderr, with `--json` one object on stdout.
fn report(args: &BenchLearnerArgs, flops: Option<f64>, n: u64, secs: f64) {
    let (o, a, b) = (args.obs, args.act, args.batch);
    let ups = n as f64 / secs;
    let gflops = flops.map(|f| f * ups / 1e9);
    let peak = roam_rl::nn::matmul_gflops(1024, args.threads, 2.0);
    let fraction = gflops.map(|g| g / peak);
    let hidden = args.hidden.iter().map(|h| h.to_string()).collect::<Vec<_>>().join("→");
    let actor = format!("{o}→{hidden}→{a}");
    let norm = if args.critic_layer_norm { " (layer norm)" } else { "" };
    let critic = format!("{}→{hidden}→1{norm}", o + a);
    eprintln!(
        "{} update, actor {actor}, critic {critic}, batch {b}, {} thread(s): {ups:.1} updates/s{}; \
         f32 matmul peak (1024³ gemm, same threads) {peak:.1} GFLOP/s{}",
        args.algo.as_str(),
        args.threads,
        gflops.map_or(String::new(), |g| format!(", {g:.1} GFLOP/s")),
        fraction.map_or(String::new(), |f| format!(", fraction {:.0}%", 100.0 * f)),
    );
    if args.json {
        let out = serde_json::json!({
            "algo": args.algo.as_str(), "hidden": args.hidden, "batch": b, "threads": args.threads,
            "obs": o, "act": a, "actor": actor, "critic": critic, "updates": n, "seconds": secs,
            "updates_per_sec": ups, "flops_per_update": flops, "gflops": gflops, "peak_gflops": peak,
            "peak_fraction": fraction, "critic_layer_norm": args.critic_layer_norm,
        });
        println!("{out}");
    }
}
