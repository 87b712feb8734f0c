//! Private test hosts on one machine: network namespaces on a bridge, for the
//! multi-host tests ([`crate::multihost`]). Each [`Net`] is one bridge with a /24 of
//! 10.77.0.0/16 (the bridge is `.1`, in the test's own namespace, where the fault
//! proxies listen), and one namespace per host, joined to the bridge by a veth pair
//! (`eth0` inside, `.2`, `.3`, … in order). Faults on a host's link: `ip link set … down`
//! (a hard partition, [`Net::link_down`]) and a tbf bandwidth cap ([`Net::cap`]).
//!
//! Names carry the creating process's pid (`roamt-<pid>-<n>-<host>`, bridge
//! `rb<pid>-<n>`, veths `rv<pid>-<n><h>`), so parallel tests never clash and
//! [`Net::new`] first removes what killed runs left behind (their pid is gone).
//! [`Net`]'s `Drop` kills every process in its namespaces and deletes them and the
//! bridge, also when the test panics. Needs root (CI runs as root): without it
//! [`Net::new`] fails the test, it never skips.

use std::net::Ipv4Addr;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};

const NS_PREFIX: &str = "roamt-";
const BRIDGE_PREFIX: &str = "rb";
const VETH_PREFIX: &str = "rv";

static NEXT_NET: AtomicU32 = AtomicU32::new(0);

/// One test host: its namespace, the host-side end of its veth, its address.
#[derive(Debug, Clone)]
pub struct Host {
    pub name: String,
    pub ns: String,
    pub veth: String,
    pub ip: Ipv4Addr,
}

/// A bridge and its namespaces (see the module docs); removed on drop.
#[derive(Debug)]
pub struct Net {
    pub bridge: String,
    /// The bridge's address, in the test's namespace.
    pub gateway: Ipv4Addr,
    pub hosts: Vec<Host>,
}

/// Runs `ip`/`tc` and fails with its stderr.
pub fn sh(prog: &str, args: &[&str]) -> Result<String, String> {
    let out = Command::new(prog)
        .args(args)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("{prog} {}: {e}", args.join(" ")))?;
    if !out.status.success() {
        return Err(format!(
            "{prog} {} failed: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// The pid a name made by this module carries (`roamt-<pid>-…`, `rb<pid>-…`, `rv<pid>-…`).
fn owner_pid(name: &str, prefix: &str) -> Option<u32> {
    name.strip_prefix(prefix)?.split('-').next()?.parse().ok()
}

/// Removes namespaces and links that runs whose process is gone left behind.
pub fn remove_leftovers() {
    let dead = |pid: Option<u32>| pid.is_some_and(|p| !crate::alive(p));
    for line in sh("ip", &["netns", "list"]).unwrap_or_default().lines() {
        let ns = line.split_whitespace().next().unwrap_or("");
        if dead(owner_pid(ns, NS_PREFIX)) {
            kill_all_in(ns);
            let _ = sh("ip", &["netns", "del", ns]);
        }
    }
    for line in sh("ip", &["-o", "link", "show"]).unwrap_or_default().lines() {
        // "12: rb1234-0: <…" or "13: rv1234-0a@if2: <…"
        let Some(name) = line.split(": ").nth(1).map(|n| n.split('@').next().unwrap_or(n)) else { continue };
        if dead(owner_pid(name, BRIDGE_PREFIX)) || dead(owner_pid(name, VETH_PREFIX)) {
            let _ = sh("ip", &["link", "del", name]);
        }
    }
}

/// SIGKILLs every process in namespace `ns` (only processes this test kit started live there).
fn kill_all_in(ns: &str) {
    for pid in sh("ip", &["netns", "pids", ns]).unwrap_or_default().split_whitespace() {
        if let Ok(pid) = pid.parse::<i32>() {
            // SAFETY: plain kill(2) of a pid inside our own test namespace.
            unsafe { libc::kill(pid, libc::SIGKILL) };
        }
    }
}

/// A third octet of 10.77.x.0/24 that no interface of this namespace uses yet.
fn free_subnet(n: u32) -> Result<u8, String> {
    let used = sh("ip", &["-4", "-o", "addr", "show"])?;
    let start = std::process::id().wrapping_mul(31).wrapping_add(n.wrapping_mul(17));
    (0..254u32)
        .map(|i| ((start.wrapping_add(i)) % 254 + 1) as u8)
        .find(|o| !used.contains(&format!("10.77.{o}.")))
        .ok_or_else(|| "every 10.77.x.0/24 is in use".to_string())
}

impl Net {
    /// A bridge and one namespace per name in `hosts` (at most 26), addresses in order.
    pub fn new(hosts: &[&str]) -> Result<Net, String> {
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            return Err("the multi-host tests need root (ip netns, veth, bridges); CI runs as root".into());
        }
        remove_leftovers();
        let n = NEXT_NET.fetch_add(1, Ordering::Relaxed);
        let pid = std::process::id();
        let octet = free_subnet(n)?;
        let bridge = format!("{BRIDGE_PREFIX}{pid}-{n}");
        let gateway = Ipv4Addr::new(10, 77, octet, 1);
        let mut net = Net { bridge: bridge.clone(), gateway, hosts: Vec::new() };
        sh("ip", &["link", "add", &bridge, "type", "bridge"])?;
        sh("ip", &["addr", "add", &format!("{gateway}/24"), "dev", &bridge])?;
        sh("ip", &["link", "set", &bridge, "up"])?;
        for (j, name) in hosts.iter().enumerate() {
            let letter = (b'a' + j as u8) as char;
            let host = Host {
                name: name.to_string(),
                ns: format!("{NS_PREFIX}{pid}-{n}-{name}"),
                veth: format!("{VETH_PREFIX}{pid}-{n}{letter}"),
                ip: Ipv4Addr::new(10, 77, octet, 2 + j as u8),
            };
            net.hosts.push(host.clone());
            net.add_host(&host)?;
        }
        Ok(net)
    }

    fn add_host(&self, h: &Host) -> Result<(), String> {
        sh("ip", &["netns", "add", &h.ns])?;
        sh("ip", &["link", "add", &h.veth, "type", "veth", "peer", "name", "eth0", "netns", &h.ns])?;
        sh("ip", &["link", "set", &h.veth, "master", &self.bridge])?;
        sh("ip", &["link", "set", &h.veth, "up"])?;
        sh("ip", &["-n", &h.ns, "addr", "add", &format!("{}/24", h.ip), "dev", "eth0"])?;
        sh("ip", &["-n", &h.ns, "link", "set", "eth0", "up"])?;
        sh("ip", &["-n", &h.ns, "link", "set", "lo", "up"])?;
        Ok(())
    }

    /// The host named `name`.
    pub fn host(&self, name: &str) -> &Host {
        self.hosts.iter().find(|h| h.name == name).unwrap_or_else(|| panic!("no test host {name:?}"))
    }

    /// `program args…` to be run inside host `name`'s namespace.
    pub fn command(&self, name: &str, program: &std::path::Path) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.host(name).ns]).arg(program);
        c
    }

    /// A hard partition of host `name`: its link goes down (`up` heals it).
    pub fn link_down(&self, name: &str) -> Result<(), String> {
        sh("ip", &["link", "set", &self.host(name).veth, "down"]).map(drop)
    }

    pub fn link_up(&self, name: &str) -> Result<(), String> {
        sh("ip", &["link", "set", &self.host(name).veth, "up"]).map(drop)
    }

    /// Caps host `name`'s link at `mbit` Mbit/s both ways (tbf on both veth ends).
    pub fn cap(&self, name: &str, mbit: u32) -> Result<(), String> {
        let h = self.host(name);
        let rate = format!("{mbit}mbit");
        let tbf = ["root", "tbf", "rate", &rate, "burst", "64kb", "latency", "50ms"];
        let mut outside = vec!["qdisc", "replace", "dev", h.veth.as_str()];
        outside.extend(tbf);
        sh("tc", &outside)?;
        let mut inside = vec!["-n", h.ns.as_str(), "qdisc", "replace", "dev", "eth0"];
        inside.extend(tbf);
        sh("tc", &inside).map(drop)
    }
}

impl Drop for Net {
    fn drop(&mut self) {
        for h in &self.hosts {
            kill_all_in(&h.ns);
        }
        for h in &self.hosts {
            // Deleting the namespace deletes its veth end, and with it the pair.
            let _ = sh("ip", &["netns", "del", &h.ns]);
            let _ = sh("ip", &["link", "del", &h.veth]);
        }
        let _ = sh("ip", &["link", "del", &self.bridge]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_carry_their_owner() {
        assert_eq!(owner_pid("roamt-1234-0-learner", NS_PREFIX), Some(1234));
        assert_eq!(owner_pid("rb99-3", BRIDGE_PREFIX), Some(99));
        assert_eq!(owner_pid("rv99-3a", VETH_PREFIX), Some(99));
        assert_eq!(owner_pid("eth0", VETH_PREFIX), None);
        assert_eq!(owner_pid("rbx-1", BRIDGE_PREFIX), None);
    }
}
