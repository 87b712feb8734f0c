//! The configuration checked against the machine before anything big is allocated
//! or trained: the memory the replay (`replay.capacity` × row) and the networks
//! (`network.hidden`) need against the memory available, and the run directory's
//! estimated growth (checkpoints kept, replay snapshot, logs) against its free disk
//! space. `up` (before starting any child), the learner role and `train` check the
//! learning process's needs ([`check`]); each error names the key, its value, what
//! it needs and what there is.
//!
//! The estimates are pure functions beside what they estimate
//! (`roam_rl::replay::replay_bytes`, `roam_rl::build::AgentSpec::footprint`,
//! `roam_run::DiskUse`); the probes of the machine are [`available_memory`] and
//! [`free_disk`].

use std::path::Path;

use anyhow::{Result, bail};
use roam_config::Config;
use roam_rl::replay::{replay_bytes, row_bytes};
use roam_run::DiskUse;

/// Memory this process may still use: the cgroup v2 limit (`memory.max` −
/// `memory.current`) when one is set, else (and at most) `MemAvailable` of
/// /proc/meminfo; with where the figure came from. `None` when neither is readable.
pub fn available_memory() -> Option<(u64, String)> {
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok().and_then(|t| mem_available(&t));
    let cgroup = cgroup_memory();
    match (meminfo, cgroup) {
        (Some(m), Some((c, path))) if c < m => Some((c, format!("the cgroup limit {path}/memory.max"))),
        (Some(m), _) => Some((m, "MemAvailable in /proc/meminfo".into())),
        (None, Some((c, path))) => Some((c, format!("the cgroup limit {path}/memory.max"))),
        (None, None) => None,
    }
}

/// `MemAvailable` of a /proc/meminfo text, in bytes.
fn mem_available(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib.saturating_mul(1024))
}

/// The room left under this process's cgroup v2 `memory.max`, if it is not "max".
fn cgroup_memory() -> Option<(u64, String)> {
    let own = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    let rel = own.lines().find_map(|l| l.strip_prefix("0::"))?.trim();
    let dir = format!("/sys/fs/cgroup{}", if rel == "/" { "" } else { rel });
    let max = std::fs::read_to_string(format!("{dir}/memory.max")).ok()?;
    let max: u64 = max.trim().parse().ok()?; // "max": no limit
    let current = std::fs::read_to_string(format!("{dir}/memory.current"))
        .ok()
        .and_then(|c| c.trim().parse::<u64>().ok())
        .unwrap_or(0);
    Some((max.saturating_sub(current), dir))
}

/// Free bytes for an unprivileged writer on the filesystem holding `path` (statvfs).
pub fn free_disk(path: &Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(path.as_os_str().as_bytes()).ok()?;
    // SAFETY: statvfs writes only into the struct we pass; the path is NUL-terminated.
    let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(c.as_ptr(), &mut s) } != 0 {
        return None;
    }
    Some((s.f_bavail as u64).saturating_mul(s.f_frsize as u64))
}

/// Bytes as a short human figure (`1.5 GiB`).
pub fn human(bytes: u64) -> String {
    let units = ["B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    let mut x = bytes as f64;
    let mut i = 0;
    while x >= 1024.0 && i + 1 < units.len() {
        x /= 1024.0;
        i += 1;
    }
    if i == 0 { format!("{bytes} B") } else { format!("{x:.1} {}", units[i]) }
}

/// What a learning process (the learner role, `train`) holds: its replay and networks.
pub struct Need {
    pub replay: u64,
    pub networks: u64,
    pub checkpoint: u64,
}

impl Need {
    pub fn of(cfg: &Config, obs_dim: usize, act_dim: usize) -> Need {
        let f = cfg.agent_spec(obs_dim, act_dim).footprint();
        Need {
            replay: replay_bytes(cfg.replay.capacity, obs_dim, act_dim),
            networks: f.memory_bytes,
            checkpoint: f.checkpoint_bytes,
        }
    }
}

/// Memory and, with a run directory, disk: the checks of the module docs.
pub fn check(cfg: &Config, obs_dim: usize, act_dim: usize, run_dir: Option<&Path>) -> Result<()> {
    let need = Need::of(cfg, obs_dim, act_dim);
    check_memory(cfg, &need, obs_dim, act_dim)?;
    match run_dir {
        Some(dir) => check_disk(cfg, &need, dir),
        None => Ok(()),
    }
}

/// The replay and networks against the memory available.
fn check_memory(cfg: &Config, need: &Need, obs_dim: usize, act_dim: usize) -> Result<()> {
    let Some((available, source)) = available_memory() else {
        tracing::warn!("cannot read the available memory (/proc/meminfo, cgroup): not checked");
        return Ok(());
    };
    let total = need.replay.saturating_add(need.networks);
    if total <= available {
        return Ok(());
    }
    let replay = format!(
        "`replay.capacity` = {} needs {} ({} B per transition: obs and next_obs {obs_dim} f32 each, action {act_dim}, reward, terminated)",
        cfg.replay.capacity,
        human(need.replay),
        row_bytes(obs_dim, act_dim)
    );
    let nets = format!(
        "`network.hidden` = {:?} needs {} for the networks (parameters, gradients, Adam moments, targets, activations)",
        cfg.network.hidden,
        human(need.networks)
    );
    let (first, second) = if need.replay >= need.networks { (replay, nets) } else { (nets, replay) };
    bail!(
        "{first}, and {second}: {} in all, but only {} is available ({source})",
        human(total),
        human(available)
    )
}

/// The run directory's estimated growth against the free space of its filesystem.
fn check_disk(cfg: &Config, need: &Need, run_dir: &Path) -> Result<()> {
    let Some(free) = free_disk(run_dir) else {
        tracing::warn!("cannot read the free space of {} (statvfs): not checked", run_dir.display());
        return Ok(());
    };
    let l = &cfg.learner;
    let d = DiskUse::estimate(need.checkpoint, l.keep_checkpoints, need.replay, l.save_replay);
    if d.total() <= free {
        return Ok(());
    }
    bail!(
        "the run directory {} has {} free, but the run needs about {}: `learner.keep_checkpoints` = {} \
         checkpoints of {} (+1 being written) = {}, the replay snapshot (`learner.save_replay` = {}, \
         `replay.capacity` = {}) {}, logs and CSV files {}",
        run_dir.display(),
        human(free),
        human(d.total()),
        l.keep_checkpoints,
        human(need.checkpoint),
        human(d.checkpoints),
        l.save_replay,
        cfg.replay.capacity,
        human(d.replay),
        human(d.logs)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn probes_read_this_machine() {
        assert_eq!(mem_available("MemTotal: 10 kB\nMemAvailable:    2048 kB\n"), Some(2 << 20));
        assert_eq!(mem_available("MemTotal: 10 kB\n"), None);
        assert!(available_memory().is_some_and(|(b, _)| b > 0));
        assert!(free_disk(Path::new("/")).is_some());
        assert_eq!(free_disk(Path::new("/nonexistent/never")), None);
        assert_eq!(
            (human(512), human(1536), human(3 << 30)),
            ("512 B".into(), "1.5 KiB".into(), "3.0 GiB".into())
        );
    }
}
