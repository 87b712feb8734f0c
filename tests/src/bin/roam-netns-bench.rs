//! `roam-netns-bench`: env steps per second of actors over test hosts
//! (`roam_tests::multihost`), with and without a link delay, for several
//! `actor.inflight_groups`: the measurement behind docs/benchmarks.md, "Pipelined
//! inference". The learner only ingests (its replay never reaches `min_size`, and the
//! bench fails a configuration whose learner updated), so the actors are the
//! bottleneck. Needs root. `--loopback` measures the baseline instead: the same
//! settings under `orchestrator up` on this host. One JSON object per configuration
//! on stdout.
//!
//! `cargo build --release -p roam-orchestrator --bins && cargo run --release -p roam-tests
//!  --bin roam-netns-bench -- --envs 32 --groups 1,2,4 --delay-us 2500 --jitter-us 1000`

use std::time::Duration;

use clap::Parser;
use roam_telemetry::metrics::names;
use roam_tests::fault_proxy::Faults;
use roam_tests::multihost::Cluster;
use roam_tests::wait_until;

/// The learner's `replay.min_size` (and capacity): never reached in a run.
const MIN_SIZE: u64 = 40_000_000;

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
    /// Windows per configuration, without and with the delay in turn (single
    /// windows on a shared 2-core machine vary by up to 2x); medians are reported.
    #[arg(long, default_value_t = 1)]
    repeats: usize,
    /// Measure the loopback baseline instead: the same settings under `orchestrator
    /// up` on this host (no namespaces, no proxies, no root needed).
    #[arg(long)]
    loopback: bool,
}

/// `once()`, retried on a failed scrape (a zero would spoil the window).
fn retrying(once: impl Fn() -> Result<f64, String>) -> f64 {
    (0..20)
        .find_map(|_| {
            once().ok().or_else(|| {
                std::thread::sleep(Duration::from_millis(200));
                None
            })
        })
        .unwrap_or(f64::NAN)
}

/// Σ actors' env steps of a multi-host run.
fn steps(c: &Cluster) -> f64 {
    retrying(|| {
        (0..c.actors)
            .map(|i| c.scrape(&format!("actor{i}")).map(|m| m.sum(names::ENV_STEPS_TOTAL, &[])))
            .sum()
    })
}

/// What every role of a measured run gets: the learner only ingests, the actors run
/// `a.envs` envs in `groups` groups (then the caller's `--set`s).
fn bench_sets(a: &Args, groups: usize) -> Vec<String> {
    [
        "env.scene=1".to_string(),
        "run.steps=100000000".into(),
        "run.random_steps=0".into(),
        // More than a run of this bench inserts (~500k env steps/s at most on
        // 2 cores): once the replay reaches `min_size` the learner starts updating
        // and its rate limiter holds the actors back, which is not what is measured.
        // The replay's buffers are zeroed lazily, so only what is inserted is touched.
        format!("replay.capacity={MIN_SIZE}"),
        format!("replay.min_size={MIN_SIZE}"),
        "learner.save_replay=false".into(),
        "learner.checkpoint_every=0".into(),
        // A Push stream carries at most window / round trip: the default 128 KiB caps
        // an actor near 60k transitions/s at a 10 ms round trip, below what 1024 envs
        // step (docs/benchmarks.md, "Pipelined inference"). Both runs get the same.
        "transport.push_window_kib=1024".into(),
        format!("actor.envs={}", a.envs),
        format!("actor.inflight_groups={groups}"),
    ]
    .into_iter()
    .chain(a.set.iter().cloned())
    .collect()
}

/// Env steps per second of all actors with `groups` and `faults` on every link.
fn measure(a: &Args, groups: usize, faults: Faults) -> f64 {
    let mut c = Cluster::start("netns-bench", a.actors, faults, &bench_sets(a, groups));
    let learner = |c: &Cluster| c.scrape("learner").map(|m| m.sum(names::LEARNER_UPDATES_TOTAL, &[]));
    let rate = window(a, || steps(&c), || learner(&c), || c.logs());
    c.stop();
    rate
}

/// The same on loopback: `orchestrator up` with the bench's settings and the
/// multi-host kit's mutual TLS (a throwaway run CA), no namespaces, no proxies;
/// env steps from `up`'s aggregate `/metrics`.
fn measure_loopback(a: &Args, groups: usize) -> f64 {
    let dir = roam_tests::tempdir("netns-bench-loopback");
    let port = roam_tests::free_port();
    let tls = ["tls.enabled=true", "tls.require_client_cert=true", "tls.generate=true"].map(String::from);
    let mut cmd = roam_tests::orchestrator_command();
    cmd.args(["up", "--actors", &a.actors.to_string(), "--run-dir"]).arg(dir.path().join("run"));
    for s in bench_sets(a, groups).into_iter().chain(roam_tests::loopback_port_sets(port)).chain(tls) {
        cmd.args(["--set", &s]);
    }
    let log = dir.path().join("up.log");
    let out = std::fs::File::create(&log).expect("up's log");
    let mut up = cmd.stdout(out.try_clone().expect("log")).stderr(out).spawn().expect("orchestrator up");
    let url = format!("http://127.0.0.1:{port}/metrics");
    let sum = |name: &str| roam_tests::scrape(&url).map(|m| m.sum(name, &[]));
    let logs = || std::fs::read_to_string(&log).unwrap_or_default();
    let rate =
        window(a, || retrying(|| sum(names::ENV_STEPS_TOTAL)), || sum(names::LEARNER_UPDATES_TOTAL), logs);
    roam_tests::signal(up.id(), libc::SIGINT);
    let _ = up.wait();
    rate
}

/// One window: waits for the first env steps and 3 s more, then the rate over
/// `a.seconds`; fails when the learner updated by then.
fn window(
    a: &Args,
    steps: impl Fn() -> f64,
    updates: impl Fn() -> Result<f64, String>,
    logs: impl Fn() -> String,
) -> f64 {
    assert!(wait_until(Duration::from_secs(60), || steps() > 0.0), "the actors step\n{}", logs());
    std::thread::sleep(Duration::from_secs(3));
    let t0 = (std::time::Instant::now(), steps());
    std::thread::sleep(Duration::from_secs_f64(a.seconds));
    let rate = (steps() - t0.1) / t0.0.elapsed().as_secs_f64();
    assert_eq!(
        updates(),
        Ok(0.0),
        "the learner updated during the window (its replay reached min_size = {MIN_SIZE}?): \
         the actors were not the bottleneck, so the rate says nothing"
    );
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
    if a.loopback {
        for &g in &a.groups {
            let windows: Vec<f64> = (0..a.repeats.max(1)).map(|_| measure_loopback(&a, g)).collect();
            let line = serde_json::json!({
                "envs": a.envs, "actors": a.actors, "inflight_groups": g,
                "steps_per_s_loopback": median(&windows).round(),
                "windows_loopback": windows.iter().map(|r| r.round()).collect::<Vec<_>>(),
            });
            println!("{line}");
        }
        return;
    }
    for &g in &a.groups {
        let (mut open, mut slow) = (Vec::new(), Vec::new());
        for _ in 0..a.repeats.max(1) {
            open.push(measure(&a, g, Faults::none()));
            slow.push(measure(&a, g, delayed));
        }
        let (o, s) = (median(&open), median(&slow));
        let line = serde_json::json!({
            "envs": a.envs, "actors": a.actors, "inflight_groups": g,
            "rtt_ms": 2.0 * a.delay_us as f64 / 1000.0,
            "steps_per_s_no_delay": o.round(), "steps_per_s_delay": s.round(),
            "ratio": (s / o * 100.0).round() / 100.0,
            "windows_no_delay": open.iter().map(|r| r.round()).collect::<Vec<_>>(),
            "windows_delay": slow.iter().map(|r| r.round()).collect::<Vec<_>>(),
        });
        println!("{line}");
    }
}

fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { (v[n / 2 - 1] + v[n / 2]) / 2.0 }
}
