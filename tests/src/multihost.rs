//! A roam service spread over test hosts ([`crate::netns`]): the learner, the
//! inference server and each actor in its own network namespace, started as the real
//! roles (`orchestrator learner | inference | actor` through `ip netns exec`) with real
//! addresses on the bridge, and every link through a [`FaultProxy`] that the test's
//! namespace runs on the bridge's address:
//!
//! ```text
//!  actor-i ──Act──► proxy act[i] ──► inference ──Weights──► proxy weights ──► learner
//!  actor-i ──Push─► proxy push[i] ─────────────────────────────────────────► learner
//! ```
//!
//! The test is the roles' monitor: it scrapes each role's `/metrics` (with the run's
//! bearer token) and restarts an actor that exited when asked ([`Cluster::restart_actor`]).
//! Every link is mutual TLS with the bearer token on top: the test makes a throwaway
//! run CA and certificates naming the hosts and the bridge (`tls_generate`, as `up
//! --set tls.generate=true` does), the learner and inference present the server
//! certificate, actors the client one ([`Cluster::tls_sets`]), and every role gets
//! [`EVERY_ROLE_SETS`] and the caller's overrides besides.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::{Child, Stdio};
use std::time::Duration;

use crate::fault_proxy::{FaultProxy, Faults};
use crate::netns::Net;
use crate::{Samples, orchestrator_bin, scrape_with, wait_until};

/// `--set` overrides every role of a multi-host run gets, before the caller's (TLS
/// comes on top of these, from [`Cluster::tls_sets`]).
pub const EVERY_ROLE_SETS: &[&str] = &["tls.enabled=true", "tls.require_client_cert=true"];

/// The run's bearer token: every gRPC link and `/metrics` require it.
pub const TOKEN: &str = "multihost-test-token_13";

const GRPC_PORT: u16 = 50070;
const METRICS_PORT: u16 = 9100;

/// The settings a small, fast, endless run on 2 cores needs (the test ends it).
pub fn quick_sets(seed: u64) -> Vec<String> {
    [
        "env.scene=1",
        "run.steps=100000000",
        "replay.capacity=50000",
        "replay.min_size=500",
        "learner.save_replay=false",
        "learner.checkpoint_every=0",
        // Long enough for a 15 s partition plus the keepalive that notices it.
        "transport.timeout_ms=40000",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([format!("run.seed={seed}")])
    .collect()
}

/// One started role: its process and where it serves `/metrics`.
pub struct Role {
    pub name: String,
    pub child: Child,
    pub metrics: String,
}

/// A running multi-host service (see the module docs); stopped and removed on drop.
pub struct Cluster {
    pub actors: usize,
    sets: Vec<String>,
    pub run_dir: PathBuf,
    pub roles: Vec<Role>,
    /// inference → learner.
    pub weights: FaultProxy,
    /// actor i → inference.
    pub act: Vec<FaultProxy>,
    /// actor i → learner.
    pub push: Vec<FaultProxy>,
    token: roam_telemetry::Token,
    /// Arguments every actor gets besides its own (e.g. `--learner-may-restart`).
    actor_flags: Vec<String>,
    // Dropped last: the roles and proxies go before their namespaces and runtime,
    // and the run directory (logs, certificates, checkpoints) after everything.
    pub net: Net,
    _rt: tokio::runtime::Runtime,
    _scratch: crate::Scratch,
}

impl Cluster {
    /// Creates the hosts and proxies (every link with `faults`) and starts every role
    /// with [`EVERY_ROLE_SETS`] and `sets`; waits until every role serves `/metrics`.
    pub fn start(tag: &str, actors: usize, faults: Faults, sets: &[String]) -> Cluster {
        Self::start_with(tag, actors, faults, sets, &[])
    }

    /// [`Cluster::start`] with `actor_flags` on every actor's command line.
    pub fn start_with(
        tag: &str,
        actors: usize,
        faults: Faults,
        sets: &[String],
        actor_flags: &[&str],
    ) -> Cluster {
        let names: Vec<String> = ["learner".to_string(), "inference".to_string()]
            .into_iter()
            .chain((0..actors).map(|i| format!("actor{i}")))
            .collect();
        let net = Net::new(&names.iter().map(String::as_str).collect::<Vec<_>>()).expect("test hosts");
        let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
        let gw = SocketAddr::from((net.gateway, 0));
        let grpc = |host: &str| SocketAddr::from((net.host(host).ip, GRPC_PORT));
        let proxy = |to: SocketAddr, seed: u64| {
            FaultProxy::start(rt.handle(), gw, to, Faults { seed, ..faults }).expect("fault proxy")
        };
        let weights = proxy(grpc("learner"), 1);
        let act = (0..actors).map(|i| proxy(grpc("inference"), 10 + i as u64)).collect();
        let push = (0..actors).map(|i| proxy(grpc("learner"), 20 + i as u64)).collect();
        let scratch = crate::scratch(tag);
        let run_dir = scratch.to_path_buf();
        let token = roam_telemetry::Token::parse(TOKEN, "test").unwrap();
        let mut c = Cluster {
            actors,
            sets: EVERY_ROLE_SETS.iter().map(|s| s.to_string()).chain(sets.iter().cloned()).collect(),
            run_dir,
            roles: Vec::new(),
            weights,
            act,
            push,
            token,
            actor_flags: actor_flags.iter().map(|f| f.to_string()).collect(),
            net,
            _rt: rt,
            _scratch: scratch,
        };
        std::fs::create_dir_all(c.run_dir.join("logs")).unwrap();
        c.write_certificates();
        // In order, each once ready (as `up` does): a role connects to the one before.
        for name in names {
            let role = c.spawn(&name);
            c.roles.push(role);
            let i = c.roles.len() - 1;
            let ready = wait_until(Duration::from_secs(60), || c.ready(i));
            assert!(ready, "{} is ready (/healthz 200, /metrics)\n{}", c.roles[i].name, c.logs());
        }
        c
    }

    /// The run CA and the leaves, naming every host and the bridge (clients dial the
    /// proxies there), in `<run_dir>/tls/`.
    fn write_certificates(&self) {
        let hosts: Vec<String> = std::iter::once(self.net.gateway.to_string())
            .chain(self.roles_names().map(|n| self.net.host(&n).ip.to_string()))
            .collect();
        let c =
            roam_proto::transport::tls_generate::run_certificates("multihost", &hosts).expect("certificates");
        let dir = self.run_dir.join("tls");
        std::fs::create_dir_all(&dir).unwrap();
        for (name, pem) in [
            ("ca.pem", &c.ca_pem),
            ("server.pem", &c.server_pem),
            ("server-key.pem", &c.server_key_pem),
            ("client.pem", &c.client_pem),
            ("client-key.pem", &c.client_key_pem),
        ] {
            std::fs::write(dir.join(name), pem).unwrap();
        }
    }

    fn roles_names(&self) -> impl Iterator<Item = String> + use<> {
        ["learner".to_string(), "inference".to_string()]
            .into_iter()
            .chain((0..self.actors).map(|i| format!("actor{i}")))
    }

    /// The certificate files of role `name`: servers (learner, inference) present the
    /// server leaf, actors the client leaf; all trust the run CA.
    fn tls_sets(&self, name: &str) -> Vec<String> {
        let dir = self.run_dir.join("tls");
        let leaf = if name.starts_with("actor") { "client" } else { "server" };
        let file = |f: String| format!("{:?}", dir.join(f).display().to_string());
        vec![
            format!("tls.ca_file={}", file("ca.pem".into())),
            format!("tls.cert_file={}", file(format!("{leaf}.pem"))),
            format!("tls.key_file={}", file(format!("{leaf}-key.pem"))),
        ]
    }

    /// The role's own arguments (addresses: its own, or the proxies it connects through).
    fn role_args(&self, name: &str) -> Vec<String> {
        let ip = self.net.host(name).ip;
        let own = SocketAddr::from((ip, GRPC_PORT));
        let mut a: Vec<String> = match name {
            "learner" => vec![
                "learner".into(),
                "--run-dir".into(),
                self.run_dir.join("run").display().to_string(),
                "--set".into(),
                format!("transport.learner_addr={own}"),
            ],
            "inference" => vec![
                "inference".into(),
                "--set".into(),
                format!("transport.inference_addr={own}"),
                "--set".into(),
                format!("transport.learner_addr={}", self.weights.addr()),
            ],
            actor => {
                let i: usize = actor.trim_start_matches("actor").parse().unwrap();
                vec![
                    "actor".into(),
                    "--id".into(),
                    i.to_string(),
                    "--set".into(),
                    format!("transport.inference_addr={}", self.act[i].addr()),
                    "--set".into(),
                    format!("transport.learner_addr={}", self.push[i].addr()),
                ]
                .into_iter()
                .chain(self.actor_flags.iter().cloned())
                .collect()
            }
        };
        a.extend(["--metrics-addr".into(), format!("{ip}:{METRICS_PORT}")]);
        a.extend(["--set".into(), format!("up.actors={}", self.actors)]);
        for s in self.tls_sets(name).iter().chain(&self.sets) {
            a.extend(["--set".into(), s.clone()]);
        }
        a
    }

    fn spawn(&self, name: &str) -> Role {
        self.spawn_with(name, &[])
    }

    /// Starts role `name` with `extra` arguments after its own (`--auto-resume`).
    fn spawn_with(&self, name: &str, extra: &[&str]) -> Role {
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(self.run_dir.join("logs").join(format!("{name}.log")))
            .unwrap();
        let child = self
            .net
            .command(name, &orchestrator_bin())
            .args(self.role_args(name))
            .args(extra)
            .env("ROAM_TOKEN", TOKEN)
            .env_remove("RUST_BACKTRACE")
            .stdin(Stdio::null())
            .stdout(log.try_clone().unwrap())
            .stderr(log)
            .spawn()
            .expect("ip netns exec orchestrator starts");
        let metrics = format!("http://{}:{METRICS_PORT}/metrics", self.net.host(name).ip);
        Role { name: name.to_string(), child, metrics }
    }

    fn index(&self, name: &str) -> usize {
        self.roles.iter().position(|r| r.name == name).unwrap_or_else(|| panic!("no role {name}"))
    }

    /// Whether role `i` answers `/healthz` with 200 (its links are up) and `/metrics`.
    fn ready(&self, i: usize) -> bool {
        let health = self.roles[i].metrics.replace("/metrics", "/healthz");
        crate::http_get(&health).is_ok_and(|(code, _)| code == 200) && self.scrape_role(i).is_ok()
    }

    fn scrape_role(&self, i: usize) -> Result<Samples, String> {
        scrape_with(&self.roles[i].metrics, Some(&self.token))
    }

    /// One role's `/metrics`.
    pub fn scrape(&self, name: &str) -> Result<Samples, String> {
        self.scrape_role(self.index(name))
    }

    /// Whether the role's process has exited (reaping it), with its status.
    pub fn exited(&mut self, name: &str) -> Option<std::process::ExitStatus> {
        let i = self.index(name);
        self.roles[i].child.try_wait().ok().flatten()
    }

    /// Starts actor `i` again after it exited (as a supervisor would).
    pub fn restart_actor(&mut self, i: usize) {
        self.restart(&format!("actor{i}"), &[]);
    }

    /// Starts role `name` again with `extra` arguments (as a supervisor would: the
    /// learner with `--auto-resume`), killing its old process first if it still runs.
    pub fn restart(&mut self, name: &str, extra: &[&str]) {
        let idx = self.index(name);
        let _ = self.roles[idx].child.kill();
        let _ = self.roles[idx].child.wait();
        self.roles[idx] = self.spawn_with(name, extra);
    }

    /// kill -9 of role `name`; waits for (and reaps) the process.
    pub fn kill_9(&mut self, name: &str) {
        let idx = self.index(name);
        let _ = crate::try_signal(self.roles[idx].child.id(), libc::SIGKILL);
        let _ = self.roles[idx].child.wait();
    }

    /// The role's process id.
    pub fn pid(&self, name: &str) -> u32 {
        self.roles[self.index(name)].child.id()
    }

    /// The mutual-TLS access an actor host has (the client leaf, the run CA, the token),
    /// for a test that talks to a role itself.
    pub fn client_access(&self) -> roam_proto::transport::tls::Access {
        let dir = self.run_dir.join("tls");
        let file = |f: &str| dir.join(f).display().to_string();
        let cfg = roam_proto::transport::tls::TlsConfig {
            enabled: true,
            cert_file: file("client.pem"),
            key_file: file("client-key.pem"),
            ca_file: file("ca.pem"),
            ..Default::default()
        };
        let tls = cfg.context(roam_telemetry::TlsFailures::default()).expect("the run's client TLS").unwrap();
        roam_proto::transport::tls::Access {
            token: Some(self.token.clone()),
            tls: Some(std::sync::Arc::new(tls)),
            allow_insecure_remote: false,
        }
    }

    /// The address role `name` serves gRPC on (its own host, not a proxy).
    pub fn grpc_addr(&self, name: &str) -> SocketAddr {
        SocketAddr::from((self.net.host(name).ip, GRPC_PORT))
    }

    /// The lines of role `name`'s log that contain any of `words` (a scenario's timeline).
    pub fn log_lines(&self, name: &str, words: &[&str]) -> Vec<String> {
        let text = std::fs::read_to_string(self.run_dir.join("logs").join(format!("{name}.log")))
            .unwrap_or_default();
        text.lines().filter(|l| words.iter().any(|w| l.contains(w))).map(str::to_owned).collect()
    }

    /// Every role's log, for failure messages (the last 3000 bytes of each).
    pub fn logs(&self) -> String {
        let mut out = String::new();
        for r in &self.roles {
            let text = std::fs::read_to_string(self.run_dir.join("logs").join(format!("{}.log", r.name)))
                .unwrap_or_default();
            let mut start = text.len().saturating_sub(3000);
            while !text.is_char_boundary(start) {
                start += 1;
            }
            let tail = &text[start..];
            out.push_str(&format!("---- {}\n{tail}\n", r.name));
        }
        out
    }

    /// SIGTERMs every role (actors first, the learner last) and waits for them.
    pub fn stop(&mut self) {
        for r in self.roles.iter_mut().rev() {
            let _ = crate::try_signal(r.child.id(), libc::SIGTERM);
            let done = wait_until(Duration::from_secs(15), || r.child.try_wait().ok().flatten().is_some());
            if !done {
                let _ = r.child.kill();
                let _ = r.child.wait();
            }
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        for r in &mut self.roles {
            let _ = r.child.kill();
            let _ = r.child.wait();
        }
    }
}
