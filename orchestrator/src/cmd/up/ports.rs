//! `up`'s ports: a child address with port 0 gets a free port chosen here and
//! written into the resolved config, held bound until its child starts
//! ([`PortHold`](roam_supervise::child::PortHold)), so parallel runs need not
//! coordinate and nothing takes the port in between; a fixed port is checked free up
//! front, and one in use is an error naming its key before any child starts.

use std::net::{SocketAddr, TcpListener};

use anyhow::{Context, Result};
use roam_config::Config;
use tokio::net::TcpSocket;

/// Parses `value` of config key `key` as IP:PORT; the error names both.
pub(super) fn parse_addr(key: &str, value: &str) -> Result<SocketAddr> {
    value.parse().with_context(|| format!("`{key}` = {value:?}: expected IP:PORT, e.g. 127.0.0.1:9464"))
}

/// A free port on `ip`, kept bound (see [`roam_supervise::child::PortHold`]) until the child that uses it starts.
fn reserve_port(ip: std::net::IpAddr) -> Result<(u16, TcpSocket)> {
    let socket = if ip.is_ipv4() { TcpSocket::new_v4() } else { TcpSocket::new_v6() }
        .context("finding a free port")?;
    socket.bind(SocketAddr::new(ip, 0)).context("finding a free port")?;
    Ok((socket.local_addr()?.port(), socket))
}

/// The ports [`assign_ports`] chose, held per child until it starts.
#[derive(Debug, Default)]
pub(super) struct AssignedPorts {
    /// Actor i's metrics port, when `metrics.actor_base_port` = 0.
    pub actors: Vec<u16>,
    pub learner: Vec<TcpSocket>,
    pub inference: Vec<TcpSocket>,
    pub actor_holds: Vec<TcpSocket>,
}

/// Fails with the key's name if `addr` cannot be bound now (in use, or not local).
fn check_free(key: &str, addr: SocketAddr) -> Result<()> {
    TcpListener::bind(addr).map(drop).with_context(|| {
        format!(
            "`{key}` = {addr}: the port is already in use (or the address is not local); \
             `ss -tanp | grep :{}` shows what holds it (a listener, or a closed connection's \
             TIME_WAIT for up to a minute)",
            addr.port()
        )
    })
}

/// Port 0 → a free port, held until its child starts; fixed ports → checked free.
/// Covers every address a child binds. With `metrics.actor_base_port` = 0 each actor
/// gets a free metrics port of its own (told with `--metrics-addr`).
pub(super) fn assign_ports(cfg: &mut Config) -> Result<AssignedPorts> {
    fn fix(key: &str, value: &mut String, holds: &mut Vec<TcpSocket>) -> Result<()> {
        let mut addr = parse_addr(key, value)?;
        if addr.port() == 0 {
            let (port, hold) = reserve_port(addr.ip())?;
            addr.set_port(port);
            holds.push(hold);
            *value = addr.to_string();
        } else {
            check_free(key, addr)?;
        }
        Ok(())
    }
    let mut a = AssignedPorts::default();
    fix("metrics.learner_addr", &mut cfg.metrics.learner_addr, &mut a.learner)?;
    fix("metrics.inference_addr", &mut cfg.metrics.inference_addr, &mut a.inference)?;
    fix("transport.learner_addr", &mut cfg.transport.learner_addr, &mut a.learner)?;
    fix("transport.inference_addr", &mut cfg.transport.inference_addr, &mut a.inference)?;
    let metrics: SocketAddr = parse_addr("metrics.addr", &cfg.metrics.addr)?;
    check_free("metrics.addr", metrics)?;
    if cfg.metrics.actor_base_port == 0 {
        for _ in 0..cfg.up.actors {
            let (port, hold) = reserve_port(metrics.ip())?;
            a.actors.push(port);
            a.actor_holds.push(hold);
        }
        return Ok(a);
    }
    for i in 0..cfg.up.actors {
        let port = u16::try_from(cfg.metrics.actor_base_port as usize + i).with_context(|| {
            format!("`metrics.actor_base_port` = {} + {i} actors exceeds 65535", cfg.metrics.actor_base_port)
        })?;
        let addr = SocketAddr::new(metrics.ip(), port);
        check_free(&format!("metrics.actor_base_port (+{i}, actor {i})"), addr)?;
    }
    Ok(a)
}

/// The metrics address of actor `i`: `assigned[i]` when ports were assigned, else
/// `metrics.actor_base_port + i`, on the orchestrator's metrics IP.
pub(super) fn actor_metrics_addr(cfg: &Config, assigned: &[u16], i: usize) -> String {
    let ip = cfg.metrics.addr.rsplit_once(':').map(|(ip, _)| ip).unwrap_or("127.0.0.1");
    match assigned.get(i) {
        Some(port) => format!("{ip}:{port}"),
        None => format!("{ip}:{}", cfg.metrics.actor_base_port as usize + i),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use roam_supervise::child::PortHold;

    #[test]
    fn port_zero_is_assigned_and_a_used_port_is_named() {
        let mut cfg = Config::load(
            None,
            &[
                "metrics.learner_addr=127.0.0.1:0".into(),
                "metrics.inference_addr=127.0.0.1:0".into(),
                "metrics.actor_base_port=0".into(),
                "transport.learner_addr=127.0.0.1:0".into(),
                "transport.inference_addr=127.0.0.1:0".into(),
                "metrics.addr=127.0.0.1:0".into(),
                "up.actors=3".into(),
            ],
        )
        .unwrap();
        let assigned = assign_ports(&mut cfg).unwrap();
        assert!(!cfg.metrics.learner_addr.ends_with(":0"), "{}", cfg.metrics.learner_addr);
        assert!(!cfg.transport.inference_addr.ends_with(":0"), "{}", cfg.transport.inference_addr);
        let ports = &assigned.actors;
        assert_eq!(ports.len(), 3);
        assert!(ports.iter().all(|&p| p != 0));
        assert!(actor_metrics_addr(&cfg, ports, 2).ends_with(&format!(":{}", ports[2])));
        // Held until each child starts: nobody else can bind them meanwhile.
        assert_eq!((assigned.learner.len(), assigned.inference.len(), assigned.actor_holds.len()), (2, 2, 3));
        let learner_addr: SocketAddr = cfg.transport.learner_addr.parse().unwrap();
        assert!(TcpListener::bind(learner_addr).is_err(), "the learner's port is held");
        let hold = PortHold::new(assigned.learner);
        hold.release();
        assert_eq!(hold.held(), 0);
        TcpListener::bind(learner_addr).expect("released for the learner");

        let held = TcpListener::bind("127.0.0.1:0").unwrap();
        let port = held.local_addr().unwrap().port();
        let mut cfg = Config::load(None, &[format!("metrics.learner_addr=\"127.0.0.1:{port}\"")]).unwrap();
        let e = format!("{:#}", assign_ports(&mut cfg).unwrap_err());
        assert!(e.contains("metrics.learner_addr") && e.contains("in use"), "{e}");
    }
}
