//! Processes a test started: whether one still lives, its children (read from
//! `/proc`), signals, and a guard that kills what is left when a test fails.

/// Whether `pid` exists and is not a zombie.
pub fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => stat.rsplit_once(')').and_then(|(_, rest)| rest.split_whitespace().next()) != Some("Z"),
        Err(_) => false,
    }
}

/// Live processes whose parent is `parent`.
pub fn children_of(parent: u32) -> Vec<u32> {
    let Ok(dir) = std::fs::read_dir("/proc") else { return Vec::new() };
    dir.flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .filter(|&pid| {
            std::fs::read_to_string(format!("/proc/{pid}/stat")).ok().is_some_and(|stat| {
                // Fields after the parenthesised command name: state, ppid, …
                let mut rest = stat.rsplit_once(')').map(|(_, r)| r.split_whitespace()).into_iter().flatten();
                let _state = rest.next();
                rest.next().and_then(|p| p.parse::<u32>().ok()) == Some(parent)
            })
        })
        .filter(|&pid| alive(pid))
        .collect()
}

/// SIGKILLs every listed process still alive when dropped, so a failed assertion
/// leaves no orphan behind (one would hold the harness's output pipe open).
#[derive(Debug, Default)]
pub struct Reaper(pub Vec<u32>);

impl Drop for Reaper {
    fn drop(&mut self) {
        for &pid in &self.0 {
            if alive(pid) {
                signal(pid, libc::SIGKILL);
            }
        }
    }
}

/// Sends `sig` to `pid`; a process already gone is no error here (tests signal
/// processes that may have exited on their own).
pub fn signal(pid: u32, sig: i32) {
    let _ = try_signal(pid, sig);
}

/// Sends `sig` to `pid`, failing with the OS error (e.g. ESRCH: no such process).
pub fn try_signal(pid: u32, sig: i32) -> std::io::Result<()> {
    // SAFETY: kill(2) touches no memory; a stale pid only yields ESRCH.
    match unsafe { libc::kill(pid as i32, sig) } {
        0 => Ok(()),
        _ => Err(std::io::Error::last_os_error()),
    }
}
