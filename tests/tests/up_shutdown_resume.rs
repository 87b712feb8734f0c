//! A real `orchestrator up` (real learner, inference server and one actor over
//! gRPC, Scene 1, a small network) stopped and crashed the ways an operator's tools
//! do it, checking that nothing of the run is lost:
//!
//! - SIGTERM to the whole process group and then to `up` again (what coreutils
//!   `timeout` does: it signals the child and then its group): the repeats are one
//!   request, `up` exits 0, and the learner writes its final checkpoint (at the last
//!   version it published) and its replay;
//! - kill -9 of the learner after some checkpoints: the restarted learner rebuilds
//!   exactly the replay of the checkpoint it resumes (as many transitions as the
//!   checkpoint had ingested), and `learner.csv` / `episodes.csv` stay monotonic
//!   with no duplicate rows, and so do the TensorBoard events (read back by
//!   TensorBoard's own reader, the tests' Python).
//!
//! The runs are heavy for 2 cores, so the tests of this binary take turns (`HEAVY`).

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::Duration;

use roam_tests::{Reaper, Scratch, alive, http_get, orchestrator_bin, scratch, signal, wait_until};

static HEAVY: Mutex<()> = Mutex::new(());
const LIMIT: Duration = Duration::from_secs(120);

/// `up --actors 1` on a fresh run directory in a process group of its own (so a
/// test can signal the group as `timeout` does), every port chosen by `up`.
struct Run {
    up: Child,
    port: u16,
    run_dir: Scratch,
    log: PathBuf,
    reaper: Reaper,
}

fn start(name: &str, extra: &[&str]) -> Run {
    let run_dir = scratch(name);
    let log = run_dir.with_extension("log");
    let port = roam_tests::free_port();
    let mut cmd = Command::new(orchestrator_bin());
    cmd.args(["up", "--actors", "1", "--transport", "grpc", "--run-dir"]).arg(&run_dir);
    let sets = [
        "env.scene=1".to_string(),
        "run.seed=3".into(),
        "run.steps=100000000".into(),
        "network.hidden=[32,32]".into(),
        "replay.min_size=200".into(),
        "learner.checkpoint_every=100".into(),
        "learner.log_every=25".into(),
        format!("metrics.addr=127.0.0.1:{port}"),
        "metrics.learner_addr=127.0.0.1:0".into(),
        "metrics.inference_addr=127.0.0.1:0".into(),
        "metrics.actor_base_port=0".into(),
        "transport.learner_addr=127.0.0.1:0".into(),
        "transport.inference_addr=127.0.0.1:0".into(),
        "up.restart_backoff_ms=100".into(),
        "up.stop_timeout_ms=30000".into(),
    ];
    for s in sets.iter().map(String::as_str).chain(extra.iter().copied()) {
        cmd.args(["--set", s]);
    }
    cmd.env_remove("ROAM_TOKEN").env_remove("ROAM_TOKEN_FILE");
    let up = cmd
        .process_group(0)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .expect("orchestrator up starts");
    let reaper = Reaper(vec![up.id()]);
    Run { up, port, run_dir, log, reaper }
}

impl Run {
    fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
    fn learner_log(&self) -> String {
        std::fs::read_to_string(self.run_dir.join("logs/learner.log")).unwrap_or_default()
    }
    fn status(&self) -> Option<serde_json::Value> {
        let (code, body) = http_get(&format!("http://127.0.0.1:{}/status", self.port)).ok()?;
        (code == 200).then(|| serde_json::from_str(&body).expect("/status is JSON"))
    }
    /// Waits until every child runs; records their pids for the reaper.
    fn wait_healthy(&mut self) -> serde_json::Value {
        let mut s = serde_json::Value::Null;
        let ok = wait_until(LIMIT, || {
            self.status().is_some_and(|v| {
                s = v;
                ["learner", "inference", "actor"].iter().all(|r| s["roles"][r]["all_healthy"] == true)
            })
        });
        assert!(ok, "every role healthy: {s}\n{}", self.log());
        for c in s["children"].as_array().unwrap() {
            self.reaper.0.push(c["pid"].as_u64().unwrap() as u32);
        }
        s
    }
    fn pid_of(&self, s: &serde_json::Value, name: &str) -> u32 {
        s["children"].as_array().unwrap().iter().find(|c| c["name"] == name).unwrap()["pid"].as_u64().unwrap()
            as u32
    }
    /// The version `checkpoints/latest` names (0 before the first checkpoint).
    fn latest(&self) -> u64 {
        std::fs::read_to_string(self.run_dir.join("checkpoints/latest"))
            .ok()
            .and_then(|t| t.trim().strip_suffix(".safetensors")?.parse().ok())
            .unwrap_or(0)
    }
    /// Waits for `up` to exit; its exit code (None: killed by a signal).
    fn wait_exit(&mut self) -> Option<i32> {
        assert!(wait_until(LIMIT, || !alive(self.up.id())), "up exits\n{}", self.log());
        self.up.wait().unwrap().code()
    }
}

/// The value after `key=` in `line` (a tracing field), as a number.
fn field(line: &str, key: &str) -> Option<u64> {
    let rest = &line[line.find(&format!("{key}="))? + key.len() + 1..];
    rest.split(|c: char| !c.is_ascii_digit()).next()?.parse().ok()
}

#[test]
fn sigterm_to_the_group_and_again_to_up_still_writes_the_final_checkpoint_and_replay() {
    let _turn = HEAVY.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = start("sigterm2", &[]);
    run.wait_healthy();
    assert!(wait_until(LIMIT, || run.latest() >= 2), "the learner trains and checkpoints\n{}", run.log());

    // As `timeout -s TERM` does: TERM to the whole group, then to up itself. The
    // second arrives once up has begun its shutdown (so it is seen as a repeat).
    let pid = run.up.id();
    // SAFETY: kill(2) with a negative pid signals that process group; no memory is touched.
    assert_eq!(unsafe { libc::kill(-(pid as i32), libc::SIGTERM) }, 0);
    assert!(wait_until(LIMIT, || run.log().contains("shutting down")), "up saw the signal\n{}", run.log());
    signal(pid, libc::SIGTERM);

    let code = run.wait_exit();
    assert_eq!(code, Some(0), "up exits 0 after repeated SIGTERMs\n{}", run.log());
    let log = run.learner_log();
    let done = log.lines().find(|l| l.contains("learner done")).unwrap_or_else(|| {
        panic!("the learner finished its shutdown (final checkpoint written)\n{log}\nup:\n{}", run.log())
    });
    let version = done.split("version ").nth(1).and_then(|v| v.split(',').next()).unwrap();
    let version: u64 = version.trim().parse().unwrap();
    assert_eq!(run.latest(), version, "the final checkpoint is the last version published: {done}");
    assert!(log.contains("replay saved"), "the final replay was written\n{log}");
    for &p in &run.reaper.0 {
        assert!(!alive(p), "process {p} outlived up");
    }
}

/// Rows of a CSV file of the run: its header and its rows as strings.
fn csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(str::to_owned).collect();
    (header, lines.map(|l| l.split(',').map(str::to_owned).collect()).collect())
}

/// Column `name` of the rows as numbers.
fn column(header: &[String], rows: &[Vec<String>], name: &str) -> Vec<u64> {
    let i = header.iter().position(|c| c == name).unwrap_or_else(|| panic!("no column {name}"));
    rows.iter().map(|r| r[i].parse().unwrap_or_else(|e| panic!("{name} = {:?}: {e}", r[i]))).collect()
}

fn assert_increasing(what: &str, v: &[u64], strictly: bool) {
    for w in v.windows(2) {
        let ok = if strictly { w[0] < w[1] } else { w[0] <= w[1] };
        assert!(ok, "{what} goes {} -> {} (duplicate or non-monotonic rows): {v:?}", w[0], w[1]);
    }
}

#[test]
fn a_learner_killed_with_sigkill_resumes_its_exact_replay_and_keeps_the_csvs_monotonic() {
    let _turn = HEAVY.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = start("kill9", &[]);
    let s = run.wait_healthy();
    assert!(wait_until(LIMIT, || run.latest() >= 3), "several checkpoints\n{}", run.log());
    let episodes_csv = run.run_dir.join("episodes.csv");
    let episodes =
        || std::fs::read_to_string(&episodes_csv).map_or(0, |t| t.lines().count().saturating_sub(1));
    assert!(wait_until(LIMIT, || episodes() >= 3), "episodes are recorded\n{}", run.log());
    // Kill it between two checkpoints, once learner.csv has rows after the last one
    // (they must not come back twice after the resume).
    let learner_csv = run.run_dir.join("learner.csv");
    let past_checkpoint = || {
        let (h, rows) = csv(&learner_csv);
        column(&h, &rows, "updates").last().is_some_and(|u| u % 100 != 0)
    };
    assert!(wait_until(LIMIT, past_checkpoint), "rows after a checkpoint\n{}", run.log());
    let victim = run.pid_of(&s, "learner");
    signal(victim, libc::SIGKILL);

    // The restarted learner resumes and says what it restored.
    let resumed = || run.learner_log().lines().any(|l| l.contains("resumed") && l.contains("env_steps="));
    assert!(wait_until(LIMIT, resumed), "the learner is restarted and resumes\n{}", run.learner_log());
    let log = run.learner_log();
    let line = log.lines().find(|l| l.contains("resumed") && l.contains("env_steps=")).unwrap();
    let env_steps = field(line, "env_steps").unwrap();
    let restored = log.lines().find(|l| l.contains("replay restored")).and_then(|l| field(l, "transitions"));
    assert_eq!(
        restored,
        Some(env_steps),
        "the replay after the resume holds the checkpoint's {env_steps} transitions\n{log}"
    );

    // Train a little more after the resume (new episodes too), then stop and check the CSVs.
    let after = (run.latest(), episodes());
    assert!(wait_until(LIMIT, || run.latest() > after.0), "training continues\n{}", run.learner_log());
    assert!(wait_until(LIMIT, || episodes() >= after.1 + 3), "new episodes\n{}", run.learner_log());
    assert!(wait_until(LIMIT, past_checkpoint), "rows after a checkpoint\n{}", run.log());
    signal(run.up.id(), libc::SIGTERM);
    assert_eq!(run.wait_exit(), Some(0), "up exits 0\n{}", run.log());
    let (h, rows) = csv(&learner_csv);
    assert_increasing("learner.csv updates", &column(&h, &rows, "updates"), true);
    assert_increasing("learner.csv env_step", &column(&h, &rows, "env_step"), false);
    let (h, rows) = csv(&run.run_dir.join("episodes.csv"));
    assert!(!rows.is_empty(), "episodes were recorded");
    assert_increasing("episodes.csv episode", &column(&h, &rows, "episode"), true);
    assert_increasing("episodes.csv env_step", &column(&h, &rows, "env_step"), false);
    // The TensorBoard events were cut back with the CSVs (the killed learner had
    // logged past its checkpoint) and read back by TensorBoard match them point for point.
    let log = run.learner_log();
    assert!(log.contains("dropped the TensorBoard events"), "no events cut on resume\n{log}");
    let (episodes, learner_rows) = roam_tests::check_tensorboard_against_csvs(&run.run_dir);
    // At least the episodes waited for above (how many more the run reached varies).
    assert!(
        episodes >= after.1 + 3 && learner_rows >= 2,
        "{episodes} episodes (waited for {}), {learner_rows} learner rows",
        after.1 + 3
    );
}
