//! A child's log file: its stdout and stderr are copied there, appended over
//! restarts, while the supervisor stays able to report how it ended. The children
//! are plain `/bin/sh` scripts (no health check), so this needs no stand-in role.

use std::time::Duration;

use roam_supervise::backoff::{Backoff, RestartPolicy};
use roam_supervise::child::ChildSpec;
use roam_supervise::supervisor::{StopReason, Supervisor, SupervisorConfig};
use roam_telemetry::{CancellationToken, SupervisorMetrics};
use roam_tests::scratch as tmp;

fn sh(name: &str, script: &str) -> ChildSpec {
    ChildSpec::new(name, "job", "/bin/sh").args(["-c", script])
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn output_goes_to_the_log_file_over_restarts() {
    let dir = tmp("log");
    let log = dir.join("logs/job.log");
    // Fails twice (exit 3), then succeeds: three starts, each in the file in turn.
    let counter = dir.join("starts");
    let script = format!(
        "echo start >> {c}; n=$(wc -l < {c}); echo \"out $n\"; echo \"err $n\" >&2; [ $n -ge 3 ] || exit 3",
        c = counter.display()
    );
    std::fs::create_dir_all(&dir).unwrap();
    let fast =
        Backoff { initial: Duration::from_millis(10), max: Duration::from_millis(50), ..Backoff::default() };
    let spec = sh("job", &script).restart(RestartPolicy::on_failure().with_backoff(fast)).log_file(&log);
    let supervisor = Supervisor::new(SupervisorConfig::default(), SupervisorMetrics::default());
    let report = supervisor.run(vec![spec], CancellationToken::new()).await.unwrap();
    assert_eq!(report.reason, StopReason::AllExited);
    assert_eq!(report.children[0].restarts, 2);
    assert_eq!(report.children[0].last_exit.as_deref(), Some("exit code 0"));
    let text = std::fs::read_to_string(&log).unwrap();
    for n in 1..=3 {
        assert!(text.contains(&format!("out {n}\n")) && text.contains(&format!("err {n}\n")), "{text}");
    }
    assert!(text.find("out 1").unwrap() < text.find("out 2").unwrap(), "appended in order: {text}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_log_file_that_cannot_be_opened_names_the_child_and_the_file() {
    let dir = tmp("badlog");
    std::fs::create_dir_all(&dir).unwrap();
    // A file where the log folder should be.
    std::fs::write(dir.join("logs"), "").unwrap();
    let spec = sh("job", "exit 0").log_file(dir.join("logs/job.log"));
    let supervisor = Supervisor::new(SupervisorConfig::default(), SupervisorMetrics::default());
    let err = supervisor.run(vec![spec], CancellationToken::new()).await.unwrap_err().to_string();
    assert!(err.contains("\"job\"") && err.contains("logs/job.log"), "{err}");
}
