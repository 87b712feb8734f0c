//! `orchestrator bench sim`: steps per second of the navigation simulator.
//!
//! Runs `--envs` navigation envs (one plain env, or a `VecEnv` when more than one)
//! on uniform random actions for `--seconds`, auto-resetting finished episodes,
//! on one thread. Actions come from a precomputed table so the figure is the
//! simulator's, not the random generator's. Prints one human line, and with
//! `--json` one JSON object as the last line.
//!
//! Besides wall-clock steps/s it reports steps per second of CPU time the
//! benchmark thread actually got (Linux `/proc/thread-self/schedstat`), which
//! stays meaningful on a machine shared with other work.

use crate::cli::BenchSimArgs;
use anyhow::{Context, bail};
use roam_sim::nav::{NavConfig, NavEnv};
use roam_sim::{Env, Outcome, VecEnv};
use std::time::{Duration, Instant};

/// Actions in the table (per env), cycled through.
const TABLE_STEPS: usize = 4096;
/// Steps between clock reads.
const CHUNK: u64 = 1024;

/// Episode ends by outcome.
#[derive(Debug, Default)]
struct Outcomes {
    success: u64,
    collision: u64,
    timeout: u64,
}

impl Outcomes {
    fn count(&mut self, o: Outcome) {
        match o {
            Outcome::Success => self.success += 1,
            Outcome::Collision => self.collision += 1,
            Outcome::Timeout => self.timeout += 1,
            Outcome::Running => {}
        }
    }

    fn episodes(&self) -> u64 {
        self.success + self.collision + self.timeout
    }
}

/// What one measurement gave.
struct Measured {
    steps: u64,
    secs: f64,
    /// CPU seconds the thread got, where the kernel says.
    cpu: Option<f64>,
    outcomes: Outcomes,
}

pub fn run(args: BenchSimArgs) -> anyhow::Result<()> {
    if args.envs == 0 || args.envs > 65_536 {
        bail!("--envs {} out of range; allowed: 1 ..= 65536", args.envs);
    }
    if !(args.seconds.is_finite() && args.seconds > 0.0 && args.seconds <= 86_400.0) {
        bail!("--seconds {} out of range; allowed: (0, 86400]", args.seconds);
    }
    let cfg =
        NavConfig { scene: args.scene, beams: args.beams, map: args.map.clone(), ..NavConfig::default() };
    let first = NavEnv::new(cfg).context("building the navigation env")?;
    let scene_name = first.scene_name().to_string();
    let obs_dim = first.observation_space().dim();
    let table = action_table(TABLE_STEPS * args.envs * 2);
    tracing::info!(scene = %scene_name, beams = args.beams, envs = args.envs, "bench sim starting");
    let budget = Duration::from_secs_f64(args.seconds);
    let measured = if args.envs == 1 {
        step_one(first, obs_dim, &table, budget)
    } else {
        // Clones share the (possibly large) map grid; VecEnv::reset seeds each
        // env with its own seed.
        step_vec(VecEnv::new(vec![first; args.envs])?, &table, budget)?
    };
    print_report(&args, &scene_name, obs_dim, &measured);
    Ok(())
}

/// One plain env stepped until `budget` has passed.
fn step_one(mut env: NavEnv, obs_dim: usize, table: &[f32], budget: Duration) -> Measured {
    let mut outcomes = Outcomes::default();
    let mut obs = vec![0.0f32; obs_dim];
    env.reset(Some(0), &mut obs);
    let (mut k, mut steps) = (0usize, 0u64);
    let t0 = Instant::now();
    let cpu0 = thread_cpu_seconds();
    loop {
        for _ in 0..CHUNK {
            let s = env.step(&table[2 * k..2 * k + 2], &mut obs);
            k = (k + 1) % TABLE_STEPS;
            if s.done() {
                outcomes.count(s.outcome);
                env.reset(None, &mut obs);
            }
        }
        steps += CHUNK;
        if t0.elapsed() >= budget {
            return measured(steps, t0, cpu0, outcomes);
        }
    }
}

/// A `VecEnv` stepped until `budget` has passed.
fn step_vec(mut venv: VecEnv<NavEnv>, table: &[f32], budget: Duration) -> anyhow::Result<Measured> {
    let n = venv.num_envs();
    let mut outcomes = Outcomes::default();
    venv.reset(Some(0));
    let row = 2 * n;
    let (mut k, mut steps) = (0usize, 0u64);
    let t0 = Instant::now();
    let cpu0 = thread_cpu_seconds();
    loop {
        for _ in 0..CHUNK.div_ceil(n as u64) {
            venv.step(&table[k * row..(k + 1) * row])?;
            k = (k + 1) % TABLE_STEPS;
            for (i, o) in venv.outcomes().iter().enumerate() {
                if venv.done(i) {
                    outcomes.count(*o);
                }
            }
            steps += n as u64;
        }
        if t0.elapsed() >= budget {
            return Ok(measured(steps, t0, cpu0, outcomes));
        }
    }
}

fn measured(steps: u64, t0: Instant, cpu0: Option<f64>, outcomes: Outcomes) -> Measured {
    let secs = t0.elapsed().as_secs_f64();
    let cpu = thread_cpu_seconds().zip(cpu0).map(|(b, a)| b - a).filter(|c| *c > 0.0);
    Measured { steps, secs, cpu, outcomes }
}

/// The human line, and with `--json` the JSON object as the last line.
fn print_report(args: &BenchSimArgs, scene_name: &str, obs_dim: usize, m: &Measured) {
    let Measured { steps, secs, cpu, ref outcomes } = *m;
    let sps = steps as f64 / secs;
    let cpu_sps = cpu.map(|c| steps as f64 / c);
    let episodes = outcomes.episodes();
    let cpu_note = match (cpu, cpu_sps) {
        (Some(c), Some(r)) => format!(", {r:.0} steps per CPU-second ({c:.2} s on CPU)"),
        _ => String::new(),
    };
    println!(
        "bench sim: {scene_name}, {} beams, {} env(s): {sps:.0} steps/s{cpu_note} ({steps} steps in {secs:.2} s; \
         {episodes} episodes: {} success, {} collision, {} timeout; one thread)",
        args.beams, args.envs, outcomes.success, outcomes.collision, outcomes.timeout
    );
    if !args.json {
        return;
    }
    let scene = if args.map.is_some() { serde_json::Value::Null } else { args.scene.into() };
    let json = serde_json::json!({
        "steps_per_sec": sps,
        "steps_per_cpu_sec": cpu_sps,
        "cpu_seconds": cpu,
        "beams": args.beams,
        "scene": scene,
        "scene_name": scene_name,
        "map": args.map.as_ref().map(|p| p.display().to_string()),
        "envs": args.envs,
        "obs_dim": obs_dim,
        "steps": steps,
        "seconds": secs,
        "episodes": episodes,
        "successes": outcomes.success,
        "collisions": outcomes.collision,
        "timeouts": outcomes.timeout,
    });
    println!("{json}");
}

/// Uniform actions in [−1, 1] from a fixed splitmix64 stream.
fn action_table(n: usize) -> Vec<f32> {
    let mut x = 0x9e37_79b9_7f4a_7c15u64;
    (0..n)
        .map(|_| {
            x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = x;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^= z >> 31;
            (z >> 40) as f32 / (1u64 << 23) as f32 - 1.0
        })
        .collect()
}

/// CPU time this thread has run, in seconds (Linux; `None` elsewhere).
fn thread_cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: u64 = s.split_whitespace().next()?.parse().ok()?;
    Some(ns as f64 * 1e-9)
}
