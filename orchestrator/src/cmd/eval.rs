//! `orchestrator eval`: parses the flags into `roam_experiments::eval::EvalOptions`,
//! runs the evaluation there, writes the renders and the recording, and prints the
//! report (a table, or with `--json` one object).

use crate::cli::EvalArgs;
use anyhow::{Context, Result};
use roam_experiments::eval::{EvalOptions, EvalReport, Rate, evaluate};
use roam_experiments::policy::{CheckpointPolicy, resolve};

pub fn run(args: EvalArgs) -> Result<()> {
    let path = resolve(&args.checkpoint)?;
    let mut policy = CheckpointPolicy::load(&path)?;
    let opts = EvalOptions {
        episodes: args.episodes,
        seed: args.seed,
        scene: args.scene,
        map: args.map.clone(),
        config: args.config.clone(),
        render: if args.render.is_some() { args.render_episodes.clone() } else { Vec::new() },
        record: if args.dump_actions.is_some() { args.dump_limit } else { 0 },
    };
    let out = evaluate(&mut policy, &opts)?;
    if let Some(dir) = &args.render {
        std::fs::create_dir_all(dir).with_context(|| format!("--render {}", dir.display()))?;
        for (i, svg) in &out.renders {
            let file = dir.join(format!("episode-{i}.svg"));
            std::fs::write(&file, svg).with_context(|| format!("writing {}", file.display()))?;
            eprintln!("wrote {}", file.display());
        }
    }
    if let Some(file) = &args.dump_actions {
        let json = serde_json::json!({
            "checkpoint": path,
            "observations": out.recording.observations,
            "actions": out.recording.actions,
        });
        std::fs::write(file, serde_json::to_vec(&json)?)
            .with_context(|| format!("--dump-actions {}", file.display()))?;
    }
    if args.json {
        println!("{}", serde_json::to_string(&out.report)?);
    } else {
        print_table(&out.report);
    }
    Ok(())
}

fn print_table(r: &EvalReport) {
    println!(
        "{} ({}) on {}: {} episodes from seed {}",
        r.checkpoint.display(),
        r.algorithm,
        r.env,
        r.episodes,
        r.seed
    );
    let row = |name: &str, x: &Rate| {
        println!(
            "  {name:<10} {:>5.1} %  (95 % CI {:.1} – {:.1} %, {} episodes)",
            100.0 * x.rate,
            100.0 * x.ci_low,
            100.0 * x.ci_high,
            x.count
        );
    };
    row("success", &r.success);
    row("collision", &r.collision);
    row("timeout", &r.timeout);
    println!("  return     {:.2} (mean)", r.mean_return);
    if let Some(l) = r.mean_path_length {
        println!("  path       {l:.2} m (mean)");
    }
    if let Some(t) = r.mean_time_to_goal {
        println!("  to goal    {t:.2} s (mean over successes)");
    }
}
