//! `roam-soak`: a long training run over test hosts (`roam_tests::multihost`: every
//! role in its own network namespace, mutual TLS and the token on every link, each
//! link through the fault proxy with a delay and stalled chunks), with every role's
//! resident memory and open file descriptors sampled from `/proc`. After the warm-up
//! it fits a least-squares line to each role's RSS (the learner's minus the replay's
//! filled rows, which are memory it is meant to take) and reports the slope per
//! 10 minutes and its descriptor counts; it exits non-zero when a slope is 1 MB per
//! 10 minutes or more, or the descriptors at the end are not those after the warm-up. Needs root. The issue's
//! soak (docs/results.md, "A long run on real links"): at least 20 minutes, an hour
//! when run by hand.
//!
//! `cargo build --release -p roam-orchestrator --bins && cargo run --release -p roam-tests
//!  --bin roam-soak -- --minutes 20 --out soak/`
//!
//! Writes `<out>/soak.csv` (one row per role and sample) and prints one JSON summary.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use clap::Parser;
use roam_tests::fault_proxy::Faults;
use roam_tests::multihost::Cluster;

#[derive(Parser)]
struct Args {
    /// Length of the run, warm-up included.
    #[arg(long, default_value_t = 20.0)]
    minutes: f64,
    /// Minutes at the start that the fit leaves out (replay fill, first checkpoints).
    #[arg(long, default_value_t = 4.0)]
    warmup_minutes: f64,
    /// Seconds between samples.
    #[arg(long, default_value_t = 10.0)]
    every_s: f64,
    #[arg(long, default_value_t = 2)]
    actors: usize,
    /// One-way delay of every link, and its jitter.
    #[arg(long, default_value_t = 2500)]
    delay_us: u64,
    #[arg(long, default_value_t = 1000)]
    jitter_us: u64,
    /// Share of chunks stalled for a retransmission timeout (stands for loss).
    #[arg(long, default_value_t = 0.01)]
    stall: f64,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Where soak.csv goes.
    #[arg(long, default_value = "soak")]
    out: PathBuf,
}

/// Replay capacity of the soak: it fills within the warm-up, so after it the
/// learner's memory should stay flat.
const REPLAY_CAPACITY: u64 = 100_000;

/// The run's settings: a real, endless training run (checkpoints and replay
/// snapshots on their default cadences) that the soak ends.
fn sets(seed: u64) -> Vec<String> {
    [
        "env.scene=1".to_string(),
        "run.steps=1000000000".into(),
        format!("replay.capacity={REPLAY_CAPACITY}"),
        "replay.min_size=1000".into(),
        "transport.timeout_ms=40000".into(),
        format!("run.seed={seed}"),
    ]
    .into()
}

/// The process a role runs in: the pid `ip netns exec` was started as (it execs the
/// role), or its one child if this `ip` forked instead.
fn role_pid(pid: u32) -> u32 {
    let exe = std::fs::read_link(format!("/proc/{pid}/exe")).unwrap_or_default();
    if exe.file_name().is_some_and(|n| n == "orchestrator") {
        return pid;
    }
    let children = std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children")).unwrap_or_default();
    children.split_whitespace().next().and_then(|c| c.parse().ok()).unwrap_or(pid)
}

/// (resident kB, open descriptors) of `pid`.
fn rss_and_fds(pid: u32) -> Option<(u64, usize)> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let rss = status.lines().find_map(|l| l.strip_prefix("VmRSS:"))?.trim().trim_end_matches(" kB");
    let fds = std::fs::read_dir(format!("/proc/{pid}/fd")).ok()?.count();
    Some((rss.trim().parse().ok()?, fds))
}

/// One sample of one role.
struct Sample {
    t_s: f64,
    role: String,
    rss_kb: u64,
    fds: usize,
    /// The learner's replay rows (0 for the other roles), for the fill correction.
    replay_rows: u64,
    env_steps: f64,
}

/// Least-squares slope of `y` over `x` (0 with fewer than two points).
fn slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    if points.len() < 2 {
        return 0.0;
    }
    let (mx, my) = (points.iter().map(|p| p.0).sum::<f64>() / n, points.iter().map(|p| p.1).sum::<f64>() / n);
    let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
    if sxx > 0.0 { sxy / sxx } else { 0.0 }
}

fn sample_all(c: &Cluster, start: Instant) -> Vec<Sample> {
    let steps: f64 = (0..c.actors)
        .filter_map(|i| c.scrape(&format!("actor{i}")).ok())
        .map(|m| m.sum("roam_env_steps_total", &[]))
        .sum();
    let replay_rows = c.scrape("learner").map(|m| m.sum("roam_replay_size", &[]) as u64).unwrap_or(0);
    let t_s = start.elapsed().as_secs_f64();
    c.roles
        .iter()
        .filter_map(|r| {
            let (rss_kb, fds) = rss_and_fds(role_pid(r.child.id()))?;
            let rows = if r.name == "learner" { replay_rows } else { 0 };
            Some(Sample { t_s, role: r.name.clone(), rss_kb, fds, replay_rows: rows, env_steps: steps })
        })
        .collect()
}

/// Median of `v` (0 when empty).
fn median(mut v: Vec<usize>) -> usize {
    v.sort_unstable();
    v.get(v.len() / 2).copied().unwrap_or(0)
}

/// Per role: RSS slope in MB per 10 minutes after the warm-up (the learner's with
/// its replay rows taken out) and its descriptors: the range, and the median of the
/// first and of the last ten samples (a checkpoint or a scrape holds one for a
/// moment; a leak makes the last median higher).
fn summarise(samples: &[Sample], warmup_s: f64, row_bytes: u64) -> Vec<serde_json::Value> {
    let mut roles: Vec<&str> = samples.iter().map(|s| s.role.as_str()).collect();
    roles.dedup();
    roles.sort_unstable();
    roles.dedup();
    roles
        .into_iter()
        .map(|role| {
            let after: Vec<&Sample> =
                samples.iter().filter(|s| s.role == role && s.t_s >= warmup_s).collect();
            let mb = |s: &Sample| (s.rss_kb as f64 * 1024.0 - (s.replay_rows * row_bytes) as f64) / 1e6;
            let points: Vec<(f64, f64)> = after.iter().map(|s| (s.t_s, mb(s))).collect();
            let per_10min = slope(&points) * 600.0;
            let fds: Vec<usize> = after.iter().map(|s| s.fds).collect();
            let (fds_min, fds_max) =
                (fds.iter().copied().min().unwrap_or(0), fds.iter().copied().max().unwrap_or(0));
            let fds_first = median(fds.iter().take(10).copied().collect());
            let fds_last = median(fds.iter().rev().take(10).copied().collect());
            let rss_first = after.first().map(|s| s.rss_kb as f64 / 1024.0).unwrap_or(0.0);
            let rss_last = after.last().map(|s| s.rss_kb as f64 / 1024.0).unwrap_or(0.0);
            serde_json::json!({
                "role": role, "samples": after.len(),
                "rss_mib_first": (rss_first * 10.0).round() / 10.0,
                "rss_mib_last": (rss_last * 10.0).round() / 10.0,
                "rss_slope_mb_per_10min": (per_10min * 1000.0).round() / 1000.0,
                "fds_min": fds_min, "fds_max": fds_max,
                "fds_median_first": fds_first, "fds_median_last": fds_last,
                "ok": per_10min.abs() < 1.0 && fds_first == fds_last,
            })
        })
        .collect()
}

fn write_csv(path: &std::path::Path, samples: &[Sample]) -> std::io::Result<()> {
    let mut text = String::from("t_s,role,rss_kb,fds,replay_rows,env_steps\n");
    for s in samples {
        text.push_str(&format!(
            "{:.1},{},{},{},{},{}\n",
            s.t_s, s.role, s.rss_kb, s.fds, s.replay_rows, s.env_steps
        ));
    }
    std::fs::write(path, text)
}

fn main() {
    let a = Args::parse();
    if std::env::var_os("ROAM_ORCHESTRATOR_BIN").is_none() {
        let exe = std::env::current_exe().expect("own path");
        // SAFETY: set before any thread starts.
        unsafe { std::env::set_var("ROAM_ORCHESTRATOR_BIN", exe.with_file_name("orchestrator")) };
    }
    std::fs::create_dir_all(&a.out).expect("the --out directory");
    // Scene 1's defaults: 24 observation floats after pooling, 2 actions.
    let row_bytes = roam_rl::replay::row_bytes(24, 2);
    let faults =
        Faults::delayed(Duration::from_micros(a.delay_us), Duration::from_micros(a.jitter_us), a.stall, 1);
    let mut c = Cluster::start("soak", a.actors, faults, &sets(a.seed));
    let start = Instant::now();
    let mut samples = Vec::new();
    let end = Duration::from_secs_f64(a.minutes * 60.0);
    let mut last_print = Instant::now();
    while start.elapsed() < end {
        let now = sample_all(&c, start);
        if now.len() < c.roles.len() {
            eprintln!("a role is gone:\n{}", c.logs());
            std::process::exit(2);
        }
        if last_print.elapsed() >= Duration::from_secs(60) {
            last_print = Instant::now();
            let line: Vec<String> =
                now.iter().map(|s| format!("{} {} kB {} fds", s.role, s.rss_kb, s.fds)).collect();
            eprintln!("[{:>5.0} s] env steps {:.0}: {}", now[0].t_s, now[0].env_steps, line.join(", "));
        }
        samples.extend(now);
        std::thread::sleep(Duration::from_secs_f64(a.every_s));
    }
    c.stop();
    write_csv(&a.out.join("soak.csv"), &samples).expect("soak.csv");
    let roles = summarise(&samples, a.warmup_minutes * 60.0, row_bytes);
    let ok = roles.iter().all(|r| r["ok"] == true);
    let steps = samples.last().map(|s| s.env_steps).unwrap_or(0.0);
    let summary = serde_json::json!({
        "minutes": a.minutes, "warmup_minutes": a.warmup_minutes, "actors": a.actors,
        "rtt_ms": 2.0 * a.delay_us as f64 / 1000.0, "stall": a.stall,
        "env_steps": steps, "roles": roles, "ok": ok,
    });
    println!("{summary}");
    std::process::exit(if ok { 0 } else { 1 });
}
