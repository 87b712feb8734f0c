//! Faults of the run's resources with the real roles: a full disk under
//! `checkpoints/` (a 64 KiB tmpfs, as root: no checkpoint fits) must end `up` with a
//! non-zero exit and an error naming the path within a bounded time, never a hang
//! (issue 10: the learner failed, its actors saw "peer finished" and exited 0, the
//! restarted learner had no actors and `up` waited for ever). On the way, the
//! actors of the failed learner fail too (they are restarted with it), and no temp
//! file of a checkpoint or replay write is left behind.

use std::process::{Command, Stdio};
use std::time::Duration;

use roam_tests::{Reaper, Tmpfs, alive, free_port, orchestrator_bin, scratch, signal, wait_until};

const LIMIT: Duration = Duration::from_secs(150);

#[test]
fn a_full_disk_ends_up_with_an_error_naming_the_path_not_a_hang() {
    let run_dir = scratch("fulldisk");
    let checkpoints = run_dir.join("checkpoints");
    std::fs::create_dir_all(&checkpoints).unwrap();
    let _disk = Tmpfs::mount(&checkpoints, 64 * 1024);
    let log = run_dir.with_extension("log");
    let port = free_port();
    let mut cmd = Command::new(orchestrator_bin());
    cmd.args(["up", "--actors", "2", "--run-dir"]).arg(&*run_dir);
    for s in [
        "env.scene=1",
        "run.steps=100000000",
        "replay.min_size=300",
        "learner.checkpoint_every=50",
        "metrics.learner_addr=127.0.0.1:0",
        "metrics.inference_addr=127.0.0.1:0",
        "metrics.actor_base_port=0",
        "transport.learner_addr=127.0.0.1:0",
        "transport.inference_addr=127.0.0.1:0",
        "up.restart_backoff_ms=100",
        &format!("metrics.addr=127.0.0.1:{port}"),
    ] {
        cmd.args(["--set", s]);
    }
    let mut up = cmd
        .env_remove("ROAM_TOKEN")
        .env_remove("ROAM_TOKEN_FILE")
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .expect("orchestrator up starts");
    let _reaper = Reaper(vec![up.id()]);
    let read = |p: &std::path::Path| std::fs::read_to_string(p).unwrap_or_default();

    let ended = wait_until(LIMIT, || !alive(up.id()));
    if !ended {
        signal(up.id(), libc::SIGKILL);
    }
    let text = read(&log);
    assert!(ended, "up ends by itself when the disk is full (it hung for {LIMIT:?})\n{text}");
    let status = up.wait().unwrap();
    assert!(!status.success(), "a full disk is a failed run: {status}\n{text}");
    assert!(
        text.contains("No space left on device") && text.contains(&*checkpoints.to_string_lossy()),
        "the error names the full disk and the path\n{text}"
    );
    // The actors of the failed learner failed with it (and were restarted), instead
    // of stopping as if the run were over.
    let actor = read(&run_dir.join("logs/actor-0.log"));
    assert!(actor.contains("the learner went away without ending the run"), "actor-0 failed loudly\n{actor}");
    assert!(!actor.contains("ended the run:"), "actor-0 never saw the run's end\n{actor}");
    let left: Vec<String> = std::fs::read_dir(&checkpoints)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| roam_run_temp(n))
        .collect();
    assert!(left.is_empty(), "no temp file left in checkpoints/: {left:?}");
}

/// `.name.tmp-<pid>-<n>`: the temp files of the run directory's atomic writer.
fn roam_run_temp(name: &str) -> bool {
    name.starts_with('.') && name.contains(".tmp")
}
