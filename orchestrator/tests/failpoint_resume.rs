//! A crash at the worst moment of a checkpoint write, end to end: the real learner
//! role (`orchestrator learner`, gRPC on 127.0.0.1, no actors needed) runs with
//! `ROAM_FAILPOINT=atomic-write-before-rename`, so the run directory's atomic writer
//! aborts the process after syncing the new checkpoint's temp file and before
//! renaming it. The previous checkpoint must stay the one `latest` names, the temp
//! file must never be taken for a checkpoint, and the real `learner --resume` must
//! restore the previous version and clear the temp file.

use std::os::unix::process::ExitStatusExt;
use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

fn learner(dir: &Path, sets: &[String], resume: bool, failpoint: bool) -> Child {
    let mut c = roam_tests::orchestrator_command();
    c.args(["learner", "--run-dir", dir.to_str().unwrap()]);
    if resume {
        c.arg("--resume");
    }
    for s in sets {
        c.args(["--set", s]);
    }
    c.env_remove(roam_run::FAILPOINT_ENV);
    if failpoint {
        c.env(roam_run::FAILPOINT_ENV, roam_run::BEFORE_RENAME);
    }
    c.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap()
}

/// Waits for the learner's gRPC port, stops it with SIGTERM (it then writes its
/// final checkpoint), and returns its exit status and log.
fn stop_after_start(mut child: Child, addr: &str) -> (std::process::ExitStatus, String) {
    let t = Instant::now();
    while std::net::TcpStream::connect(addr).is_err() {
        if t.elapsed() > Duration::from_secs(20) || child.try_wait().unwrap().is_some() {
            let _ = child.kill();
            panic!(
                "{addr} never opened: {}",
                String::from_utf8_lossy(&child.wait_with_output().unwrap().stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let out = child.wait_with_output().unwrap();
    (out.status, String::from_utf8_lossy(&out.stderr).into_owned())
}

fn checkpoint_files(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir.join("checkpoints"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    names
}

fn latest(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("checkpoints/latest")).unwrap().trim().to_owned()
}

#[test]
fn a_checkpoint_write_killed_before_its_rename_resumes_the_previous_version() {
    let pid = std::process::id();
    let base = 20000 + (pid % 20000) as u16 + 40;
    let dir = roam_tests::scratch("failpoint");
    let addr = format!("127.0.0.1:{}", base + 1);
    let sets: Vec<String> = vec![
        "env.scene=1".into(),
        "network.hidden=[16,16]".into(),
        format!("transport.inference_addr=127.0.0.1:{base}"),
        format!("transport.learner_addr={addr}"),
        format!("metrics.learner_addr=127.0.0.1:{}", base + 2),
    ];

    // 1. A clean start and stop: the initial weights are version 1, checkpointed.
    let (st, log) = stop_after_start(learner(&dir, &sets, false, false), &addr);
    assert!(st.success(), "{st:?}\n{log}");
    assert_eq!(latest(&dir), "1.safetensors", "{log}");

    // 2. Resume (version 2), stop: the checkpoint write of version 2 aborts.
    let (st, log) = stop_after_start(learner(&dir, &sets, true, true), &addr);
    assert_eq!(st.signal(), Some(libc::SIGABRT), "the failpoint aborts: {st:?}\n{log}");
    assert!(log.contains("aborting before renaming"), "{log}");
    assert_eq!(latest(&dir), "1.safetensors", "latest still names the previous version");
    let files = checkpoint_files(&dir);
    assert!(!files.contains(&"2.safetensors".to_string()), "{files:?}");
    let temp: Vec<&String> = files.iter().filter(|f| roam_run::is_temp_file(f)).collect();
    assert!(temp.len() == 1 && temp[0].starts_with(".2.safetensors"), "the synced temp file: {files:?}");

    // 3. The real `learner --resume` restores version 1 and clears the temp file.
    let (st, log) = stop_after_start(learner(&dir, &sets, true, false), &addr);
    assert!(st.success(), "{st:?}\n{log}");
    assert!(log.contains("resuming from checkpoint version 1"), "{log}");
    let done = log.lines().find(|l| l.contains("learner done")).unwrap_or_else(|| panic!("{log}"));
    assert!(done.contains("version 2"), "resumed at 1, published as 2: {done}");
    assert_eq!(latest(&dir), "2.safetensors");
    let files = checkpoint_files(&dir);
    assert!(files.iter().all(|f| !roam_run::is_temp_file(f)), "no temp file left: {files:?}");
}
