//! `orchestrator bench replay`: what saving the replay with a checkpoint costs the
//! learner, for a full replay of `--capacity` transitions (default 1,000,000) with
//! `--delta` new ones between two checkpoints. Per save it times the learner
//! thread's pause (copying the new rows out of the replay: `roam_run::Segment::copy`,
//! what `learner/src/replay_saver.rs` does before handing them to its writer
//! thread) and the background write (segment, manifest, prune, each fsynced);
//! and once, for comparison, the whole-replay snapshot the learner wrote before
//! (serialise everything, then write it).

use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use roam_rl::replay::{Replay, Transition};
use roam_run::{REPLAY_MANIFEST_FORMAT, ReplayManifest, RunDir, Segment, SegmentRef};

use crate::cli::BenchReplayArgs;

pub fn run(args: BenchReplayArgs) -> Result<()> {
    if args.capacity == 0 || args.delta == 0 || args.saves == 0 || args.delta > args.capacity {
        bail!("--capacity, --delta and --saves must be >= 1, and --delta <= --capacity");
    }
    let tmp = args.dir.join(format!("bench-replay-{}", std::process::id()));
    let run =
        RunDir::create_or_open(&tmp).with_context(|| format!("scratch run directory {}", tmp.display()))?;
    let result = measure(&args, &run);
    let _ = std::fs::remove_dir_all(&tmp);
    result
}

fn measure(args: &BenchReplayArgs, run: &RunDir) -> Result<()> {
    let mut replay = Replay::new(args.capacity, args.obs, args.act, 0)?;
    let mut k = 0u64;
    fill(&mut replay, args, args.capacity, &mut k)?;
    let (mut saved_to, mut segments) = (0u64, Vec::new());
    // The first save writes the whole replay (a fresh run's first checkpoint saves
    // what it has; here the replay is already full).
    let first = save(run, &replay, 0, &mut saved_to, &mut segments)?;
    println!(
        "first save (the whole replay, {} rows): pause {:.1} ms, write {:.0} ms",
        args.capacity,
        ms(first.0),
        ms(first.1)
    );
    let (mut pauses, mut writes) = (Vec::new(), Vec::new());
    for v in 1..=args.saves as u64 {
        fill(&mut replay, args, args.delta, &mut k)?;
        let (pause, write) = save(run, &replay, v, &mut saved_to, &mut segments)?;
        pauses.push(pause);
        writes.push(write);
    }
    let t = Instant::now();
    let bytes = roam_run::replay_snapshot_bytes(&replay, 0, &run.replay_path())?;
    let serialise = t.elapsed();
    run.write_replay(&bytes)?;
    let whole = t.elapsed();
    println!(
        "incremental, {} saves of {} new rows into a full replay of {}: learner pause median {:.2} ms, max {:.2} ms; \
         background write median {:.0} ms, max {:.0} ms",
        args.saves,
        args.delta,
        args.capacity,
        ms(median(&mut pauses)),
        ms(*pauses.iter().max().unwrap()),
        ms(median(&mut writes)),
        ms(*writes.iter().max().unwrap())
    );
    println!(
        "before (whole-replay snapshot, {} MB): serialise {:.0} ms on the learner thread, + write {:.0} ms",
        bytes.len() >> 20,
        ms(serialise),
        ms(whole - serialise)
    );
    Ok(())
}

/// Pushes `n` synthetic transitions (row `k` carries `k`).
fn fill(replay: &mut Replay, args: &BenchReplayArgs, n: usize, k: &mut u64) -> Result<()> {
    let mut obs = vec![0.0f32; args.obs];
    let act = vec![0.1f32; args.act];
    for _ in 0..n {
        obs[0] = (*k % 1000) as f32;
        replay.push(Transition {
            obs: &obs,
            action: &act,
            reward: 1.0,
            next_obs: &obs,
            terminated: false,
            steps: 1,
        })?;
        *k += 1;
    }
    Ok(())
}

/// One save as the learner does it: (pause on the learner thread, background write).
fn save(
    run: &RunDir,
    replay: &Replay,
    version: u64,
    saved_to: &mut u64,
    segments: &mut Vec<SegmentRef>,
) -> Result<(Duration, Duration)> {
    let t = Instant::now();
    let end = replay.inserted();
    let start = end - replay.len() as u64;
    let from = (*saved_to).max(start);
    let segment = Segment::copy(replay, 0, from, end);
    segments.retain(|s| s.to > start);
    segments.push(SegmentRef::rows(from, end));
    *saved_to = end;
    let (obs_dim, act_dim) = (replay.state().0[0].shape[1], replay.state().0[1].shape[1]);
    let manifest = ReplayManifest {
        format: REPLAY_MANIFEST_FORMAT,
        checkpoint_version: version,
        obs_dim,
        act_dim,
        start,
        end,
        segments: segments.clone(),
    };
    let pause = t.elapsed();
    let t = Instant::now();
    run.write_segment(&segment)?;
    run.write_manifest(&manifest)?;
    // Only this version's checkpoint "exists", so pruning drops the older files.
    std::fs::write(run.checkpoint_path(version), b"")?;
    if version > 0 {
        let _ = std::fs::remove_file(run.checkpoint_path(version - 1));
    }
    run.prune_replay()?;
    Ok((pause, t.elapsed()))
}

fn median(v: &mut [Duration]) -> Duration {
    v.sort_unstable();
    v[v.len() / 2]
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}
