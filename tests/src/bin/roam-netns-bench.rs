//! `roam-netns-bench`: env steps per second of actors over test hosts
//! (`roam_tests::multihost`), with and without a link delay, for several
//! `actor.inflight_groups`: the measurement behind docs/benchmarks.md, "Pipelined
//! inference". The learner only ingests (its replay never reaches `min_size`), so the
//! actors are the bottleneck. Needs root. One JSON object per configuration on stdout.
//!
//! `cargo build --release -p roam-orchestrator --bins && cargo run --release -p roam-tests
//!  --bin roam-netns-bench -- --envs 32 --groups 1,2,4 --delay-us 2500 --jitter-us 1000`

use std::time::Duration;

use clap::Parser;
use roam_tests::fault_proxy::Faults;
use roam_tests::multihost::Cluster;
use roam_tests::wait_until;

#[derive(Parser)]
struct Args {
    /// Envs per actor.
    #[arg(long, default_value_t = 32)]
    envs: usize,
    /// Values of actor.inflight_groups to measure, comma-separated.
    #[arg(long, default_value = "1,2,4", value_delimiter = ',')]
    groups: Vec<usize>,
    /// One-way delay of every link (each way, so the round trip is twice this).
    #[arg(long, default_value_t = 2500)]
    delay_us: u64,
    #[arg(long, default_value_t = 1000)]
    jitter_us: u64,
    /// Seconds measured per configuration (after the warm-up).
    #[arg(long, default_value_t = 15.0)]
    seconds: f64,
    #[arg(long, default_value_t = 2)]
    actors: usize,
    /// More `--set section.key=value` for every role (after the bench's own).
    #[arg(long)]
    set: Vec<String>,
}

/// Σ actors' env steps; a failed scrape is retried (a zero would spoil the window).
fn steps(c: &Cluster) -> f64 {
    let once = || -> Result<f64, String> {
        (0..c.actors)
            .map(|i| c.scrape(&format!("actor{i}")).map(|m| m.sum("roam_env_steps_total", &[])))
            .sum()
    };
    (0..20)
        .find_map(|_| {
            once().ok().or_else(|| {
                std::thread::sleep(Duration::from_millis(200));
                None
            })
        })
        .unwrap_or(f64::NAN)
}

/// Env steps per second of all actors with `groups` and `faults` on every link.
fn measure(a: &Args, groups: usize, faults: Faults) -> f64 {
    let sets: Vec<String> = [
        "env.scene=1".to_string(),
        "run.steps=100000000".into(),
        "run.random_steps=0".into(),
        "replay.capacity=1000000".into(),
        "replay.min_size=1000000".into(),
        "learner.save_replay=false".into(),
        "learner.checkpoint_every=0".into(),
        format!("actor.envs={}", a.envs),
        format!("actor.inflight_groups={groups}"),
    ]
    .into_iter()
    .chain(a.set.iter().cloned())
    .collect();
    let mut c = Cluster::start("netns-bench", a.actors, faults, &sets);
    assert!(wait_until(Duration::from_secs(60), || steps(&c) > 0.0), "the actors step\n{}", c.logs());
    std::thread::sleep(Duration::from_secs(3));
    let t0 = (std::time::Instant::now(), steps(&c));
    std::thread::sleep(Duration::from_secs_f64(a.seconds));
    let rate = (steps(&c) - t0.1) / t0.0.elapsed().as_secs_f64();
    c.stop();
    rate
}

fn main() {
    let a = Args::parse();
    if std::env::var_os("ROAM_ORCHESTRATOR_BIN").is_none() {
        let exe = std::env::current_exe().expect("own path");
        // SAFETY: set before any thread starts.
        unsafe { std::env::set_var("ROAM_ORCHESTRATOR_BIN", exe.with_file_name("orchestrator")) };
    }
    let delayed =
        Faults::delayed(Duration::from_micros(a.delay_us), Duration::from_micros(a.jitter_us), 0.0, 1);
    for &g in &a.groups {
        let open = measure(&a, g, Faults::none());
        let slow = measure(&a, g, delayed);
        let line = serde_json::json!({
            "envs": a.envs, "actors": a.actors, "inflight_groups": g,
            "rtt_ms": 2.0 * a.delay_us as f64 / 1000.0,
            "steps_per_s_no_delay": open.round(), "steps_per_s_delay": slow.round(),
            "ratio": (slow / open * 100.0).round() / 100.0,
        });
        println!("{line}");
    }
}
