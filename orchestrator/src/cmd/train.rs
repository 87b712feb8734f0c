//! `orchestrator train`: the single-process trainer of [`roam_experiments::train`]
//! with a run directory (the resolved `config.toml` written first), and with
//! `--json` one object with the final figures on stdout.

use crate::cli::TrainArgs;
use anyhow::Result;
use roam_config::{Config, EnvKind};
use roam_experiments::train::{run_dir, train_config_run};

/// `--env`, `--scene`, `--algo`, `--steps`, `--seed` as `--set` overrides, after
/// the user's own.
fn overrides(args: &TrainArgs) -> Vec<String> {
    let mut sets = args.set.clone();
    if let Some(e) = args.env {
        sets.push(format!("env.kind=\"{}\"", e.as_str()));
    }
    if let Some(s) = args.scene {
        sets.push(format!("env.scene={s}"));
    }
    if let Some(a) = args.algo {
        sets.push(format!("algo.kind=\"{}\"", a.as_str()));
    }
    if let Some(s) = args.steps {
        sets.push(format!("run.steps={s}"));
    }
    if let Some(s) = args.seed {
        sets.push(format!("run.seed={s}"));
    }
    sets
}

pub fn run(args: TrainArgs) -> Result<()> {
    let cfg = Config::load(args.config.as_deref(), &overrides(&args))?;
    // The service's environments have their dimensions here; the tracking env
    // (train only) is small by construction and not estimated.
    let dims = (cfg.env.kind != EnvKind::Tracking).then(|| super::roles::sizes(&cfg)).transpose()?;
    if let Some(d) = &dims {
        crate::resources::check(&cfg, d.obs, d.act, None)?;
    }
    let dir = run_dir(&cfg, args.run_dir.as_deref())?;
    if let Some(d) = &dims {
        crate::resources::check(&cfg, d.obs, d.act, Some(dir.path()))?;
    }
    dir.write_config(&cfg.to_toml()?)?;
    tracing::info!(
        "training {} on {} for {} steps (seed {}), run directory {}",
        cfg.algo.kind.as_str(),
        cfg.env.kind.as_str(),
        cfg.run.steps,
        cfg.run.seed,
        dir.path().display()
    );

    let (summary, _agent) = train_config_run(&cfg, &dir)?;
    let navigation = cfg.env.kind == EnvKind::Nav;
    let fe = &summary.final_eval;
    tracing::info!(
        "done: final eval return {:.1} ± {:.1} over {} episodes, {} env steps, {} updates, {:.1} s",
        fe.mean_return,
        fe.std_return,
        cfg.run.eval_episodes,
        summary.env_steps,
        summary.updates,
        summary.wall_seconds
    );
    if args.json {
        let out = serde_json::json!({
            "env": cfg.env.kind.as_str(),
            "algo": cfg.algo.kind.as_str(),
            "seed": cfg.run.seed,
            "final_eval_return": fe.mean_return,
            "final_eval_std": fe.std_return,
            "success_rate": if navigation { Some(summary.success_rate_50) } else { None },
            "wall_seconds": summary.wall_seconds,
            "env_steps": summary.env_steps,
            "updates": summary.updates,
            "episodes": summary.episodes,
            "run_dir": dir.path().display().to_string(),
        });
        println!("{out}");
    }
    Ok(())
}
