//! The three role subcommands as real processes over gRPC on 127.0.0.1: the learner
//! ends the run by itself at `run.steps` (final checkpoint, exit 0), the actors stop
//! when it goes away, the inference server stops by itself after them; then `--resume` continues
//! the version and the counters from the checkpoint.

use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

fn spawn(args: &[&str], sets: &[String]) -> Child {
    let mut c = roam_tests::orchestrator_command();
    c.args(args);
    for s in sets {
        c.args(["--set", s]);
    }
    c.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap()
}

fn wait(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let t = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        if t.elapsed() > limit {
            let _ = child.kill();
            panic!("process did not exit within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Waits until the address set by `key` accepts connections (as `up` waits on /healthz).
fn port_open(sets: &[String], key: &str) {
    let addr = sets.iter().find_map(|s| s.strip_prefix(key)).unwrap();
    let t = Instant::now();
    while std::net::TcpStream::connect(addr).is_err() {
        assert!(t.elapsed() < Duration::from_secs(20), "{addr} never opened");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn learner_log(child: Child) -> String {
    String::from_utf8_lossy(&child.wait_with_output().unwrap().stderr).into_owned()
}

/// One run of all roles, the learner with `resume` (`""`, `--resume` or
/// `--auto-resume`); returns the learner's "done" log line and its whole log.
fn run_all(dir: &str, sets: &[String], resume: &str) -> (String, String) {
    let mut largs = vec!["learner", "--run-dir", dir];
    if !resume.is_empty() {
        largs.push(resume);
    }
    let mut learner = spawn(&largs, sets);
    port_open(sets, "transport.learner_addr=");
    let mut inference = spawn(&["inference"], sets);
    port_open(sets, "transport.inference_addr=");
    let actors: Vec<Child> = (0..2).map(|i| spawn(&["actor", "--id", &i.to_string()], sets)).collect();
    let st = wait(&mut learner, Duration::from_secs(60));
    assert!(st.success(), "learner: {st:?}");
    for mut a in actors {
        let s = wait(&mut a, Duration::from_secs(10));
        if !s.success() {
            let mut err = String::new();
            std::io::Read::read_to_string(a.stderr.as_mut().unwrap(), &mut err).unwrap();
            panic!("actor: {s:?}\n{err}");
        }
    }
    unsafe { libc::kill(inference.id() as i32, libc::SIGTERM) };
    let s = wait(&mut inference, Duration::from_secs(5));
    assert!(s.success(), "inference after SIGTERM: {s:?}");
    let log = learner_log(learner);
    let done =
        log.lines().find(|l| l.contains("learner done")).unwrap_or_else(|| panic!("{log}")).to_string();
    (done, log)
}

fn field(line: &str, after: &str) -> u64 {
    let i = line.find(after).unwrap() + after.len();
    line[i..].trim_start().split(|c: char| !c.is_ascii_digit()).next().unwrap().parse().unwrap()
}

#[test]
fn roles_over_grpc_finish_and_resume() {
    finish_and_resume("td3", &["algo.td3.batch_size=32"], 0, ["", "--resume"]);
}

/// Double DQN through the same processes: the inference server answers greedy grid
/// actions (an actor exits with an error on an off-grid answer, failing `run_all`),
/// the actors explore ε-greedily, the learner trains and publishes the Q-network.
/// The learner runs with `--auto-resume` both times (as in Kubernetes): the first
/// run starts fresh, the second resumes.
#[test]
fn ddqn_roles_over_grpc_finish_and_resume() {
    let algo = ["algo.kind=\"ddqn\"", "algo.ddqn.batch_size=32", "algo.ddqn.bins=3"];
    finish_and_resume("ddqn", &algo, 20, ["--auto-resume", "--auto-resume"]);
}

/// Runs all roles to `run.steps` = 1000, then resumes to 2000 (the learner flags of
/// the two runs in `resume`); `port_offset` keeps the tests of this file (run in
/// parallel) on distinct ports.
fn finish_and_resume(name: &str, algo: &[&str], port_offset: u16, resume: [&str; 2]) {
    let pid = std::process::id();
    let base = 20000 + (pid % 20000) as u16 + port_offset;
    let dir = roam_tests::scratch(&format!("roles-{name}"));
    let d = dir.to_str().unwrap();
    let mut sets: Vec<String> = vec![
        "env.scene=1".into(),
        "network.hidden=[32,32]".into(),
        "replay.min_size=200".into(),
        "run.random_steps=200".into(),
        "learner.publish_every=10".into(),
        format!("transport.inference_addr=127.0.0.1:{base}"),
        format!("transport.learner_addr=127.0.0.1:{}", base + 1),
        format!("metrics.learner_addr=127.0.0.1:{}", base + 2),
        format!("metrics.inference_addr=127.0.0.1:{}", base + 3),
        format!("metrics.actor_base_port={}", base + 4),
    ];
    sets.extend(algo.iter().map(|s| s.to_string()));
    sets.push("run.steps=1000".into());
    let (done, log) = run_all(d, &sets, resume[0]);
    assert!(!log.contains("resuming from checkpoint"), "the first run starts fresh:\n{log}");
    let (steps, updates, version) = (field(&done, "done:"), field(&done, "steps,"), field(&done, "version"));
    assert!(steps >= 1000 && updates > 100 && version > updates / 10, "{done}");
    let latest = std::fs::read_to_string(dir.join("checkpoints/latest")).unwrap();
    assert_eq!(latest.trim(), format!("{version}.safetensors"));
    assert!(std::fs::read_to_string(dir.join("learner.csv")).unwrap().lines().count() > 1);

    *sets.last_mut().unwrap() = "run.steps=2000".into();
    let (done2, log2) = run_all(d, &sets, resume[1]);
    assert!(log2.contains("resuming from checkpoint"), "the second run resumes:\n{log2}");
    let (steps2, updates2, version2) =
        (field(&done2, "done:"), field(&done2, "steps,"), field(&done2, "version"));
    assert!(steps2 >= 2000 && updates2 > updates && version2 > version, "{done} then {done2}");
}
