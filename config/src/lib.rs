//! roam's TOML configuration: the typed sections, the embedded default
//! (`config/default.toml`), layering (default ← `--config FILE` ← `--set k=v`) and
//! validation with errors that name the key and the allowed values.
//!
//! The default file is complete and doubles as the schema: a key that is not in it
//! is rejected with the list of keys its section allows. To add a section
//! (`[learner]`, `[inference]`, …) add a field to [`Config`] and the section with
//! every key to `default.toml`; layering and key checks need no change.

use anyhow::{Context, Result, bail};
use roam_rl::ddpg::DdpgConfig;
use roam_rl::ddqn::DdqnConfig;
use roam_rl::nn::Activation;
use roam_rl::td3::Td3Config;
use serde::{Deserialize, Serialize};
use std::path::Path;

pub const DEFAULT_TOML: &str = include_str!("../default.toml");

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub run: RunConfig,
    pub env: EnvConfig,
    pub algo: AlgoConfig,
    pub network: NetworkConfig,
    pub replay: ReplayConfig,
    /// `[transport]`: which transport carries each link and where (roam-proto).
    pub transport: roam_proto::transport::TransportConfig,
    /// `[inference]`: the inference server's dynamic batching (roam-inference).
    pub inference: roam_inference::InferenceConfig,
    /// `[learner]`: publish / checkpoint cadence and ingest (roam-learner).
    pub learner: roam_learner::LearnerConfig,
    /// `[actor]`: envs per actor, exploration noise, push batch (roam-actor).
    pub actor: roam_actor::ActorConfig,
    /// `[metrics]`: where each role and the orchestrator serve `/metrics`.
    pub metrics: MetricsConfig,
    /// `[up]`: `orchestrator up` (actor count, restarts, stop timeout).
    pub up: UpConfig,
    /// `[auth]`: where the run's shared bearer token comes from.
    pub auth: AuthConfig,
}

/// `[auth]`: the shared bearer token of a run — required by every gRPC link and by
/// `/metrics` and `/status` (never `/healthz`) of every role and of `up`, sent by
/// every client and by `up`'s scrapes. Read from the environment variable
/// `token_env`, else from the file named by the variable `token_file_env` (a mounted
/// Kubernetes Secret); neither set = no authentication. Never in a config file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AuthConfig {
    /// Variable holding the token itself ("" = do not look).
    pub token_env: String,
    /// Variable holding the path of a file with the token ("" = do not look).
    pub token_file_env: String,
}

impl AuthConfig {
    /// The run's token from the process environment (see [`AuthConfig`]).
    pub fn token(&self) -> Result<Option<roam_telemetry::Token>> {
        roam_telemetry::Token::from_vars(&self.token_env, &self.token_file_env, |k| std::env::var(k).ok())
            .with_context(|| {
                format!("[auth] token_env = {:?}, token_file_env = {:?}", self.token_env, self.token_file_env)
            })
    }
}

/// `[metrics]`: HTTP addresses of `/metrics`, `/healthz`, `/status`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetricsConfig {
    /// The orchestrator's aggregate endpoint.
    pub addr: String,
    pub learner_addr: String,
    pub inference_addr: String,
    /// Actor i serves on 127.0.0.1:(actor_base_port + i).
    pub actor_base_port: u16,
}

/// `[up]`: the process supervisor of `orchestrator up`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UpConfig {
    /// Actor processes (ids 0..actors-1); also the actor-id limit of learner and inference.
    pub actors: usize,
    /// First restart delay of a crashed child, ms (doubles up to `restart_max_ms`).
    pub restart_backoff_ms: u64,
    pub restart_max_ms: u64,
    /// How long a child gets after SIGTERM before SIGKILL, ms.
    pub stop_timeout_ms: u64,
    /// How long a starting child may take to answer `/healthz` with 200, ms.
    pub health_timeout_ms: u64,
    /// Interval of the progress summary line, ms.
    pub progress_every_ms: u64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    pub name: String,
    pub seed: u64,
    pub steps: u64,
    /// Stop after this many training episodes (0: only `steps` bounds the run).
    #[serde(default)]
    pub episodes: u64,
    pub random_steps: u64,
    pub eval_every: u64,
    pub eval_episodes: usize,
    pub learner_log_every: u64,
    pub checkpoint: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum EnvKind {
    Pendulum,
    Nav,
    Tracking,
}

impl EnvKind {
    pub fn as_str(self) -> &'static str {
        match self {
            EnvKind::Pendulum => "pendulum",
            EnvKind::Nav => "nav",
            EnvKind::Tracking => "tracking",
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvConfig {
    pub kind: EnvKind,
    pub scene: u32,
    pub laser_bins: usize,
    pub laser_beams: usize,
    /// `[env.nav]`: the lidar navigation environment (`roam_sim::nav`), every key
    /// optional with the simulator's documented defaults; `env.scene` sets its scene.
    #[serde(default)]
    pub nav: roam_sim::nav::NavConfig,
    /// `[env.tracking]`: the trajectory-tracking environment (`roam_sim::tracking`),
    /// every key optional with the simulator's documented defaults.
    #[serde(default)]
    pub tracking: roam_sim::tracking::TrackingConfig,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum AlgoKind {
    Td3,
    Ddpg,
    Ddqn,
}

impl AlgoKind {
    pub fn as_str(self) -> &'static str {
        match self {
            AlgoKind::Td3 => "td3",
            AlgoKind::Ddpg => "ddpg",
            AlgoKind::Ddqn => "ddqn",
        }
    }
}

/// `[algo]`: which algorithm, and each algorithm's hyperparameters. The network
/// shape comes from `[network]` and the thread count from `algo.threads`; the
/// corresponding fields of the rl structs are filled from there.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlgoConfig {
    pub kind: AlgoKind,
    pub threads: usize,
    pub td3: Td3Config,
    pub ddpg: DdpgConfig,
    pub ddqn: DdqnConfig,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkConfig {
    pub hidden: Vec<usize>,
    pub activation: Activation,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplayConfig {
    pub capacity: usize,
    pub min_size: usize,
    pub samples_per_insert: f64,
    pub error_buffer: f64,
}

/// Keys of the rl structs that `[network]` / `[algo]` own instead.
const OWNED_ELSEWHERE: [(&str, &str); 3] =
    [("hidden", "network.hidden"), ("activation", "network.activation"), ("threads", "algo.threads")];

/// Subtrees whose keys the owning crate's serde types check themselves
/// (`deny_unknown_fields` there, errors name the field and the allowed ones).
const OPEN_SUBTREES: [&str; 6] = ["env.nav", "env.tracking", "transport", "inference", "learner", "actor"];

/// Rejects keys of `user` that the default (the schema) does not have.
fn check_keys(user: &toml::Table, schema: &toml::Table, path: &str, source: &str) -> Result<()> {
    for (k, v) in user {
        let full = if path.is_empty() { k.clone() } else { format!("{path}.{k}") };
        if OPEN_SUBTREES.contains(&full.as_str()) {
            if !v.is_table() {
                bail!("{source}: `{full}` must be a table (section), got `{v}`");
            }
            continue;
        }
        if path.starts_with("algo.")
            && let Some((_, owner)) = OWNED_ELSEWHERE.iter().find(|(key, _)| key == k)
        {
            bail!("{source}: `{full}` is set through `{owner}` for every algorithm");
        }
        match schema.get(k) {
            None => {
                let allowed: Vec<&str> = schema.keys().map(|s| s.as_str()).collect();
                let section = if path.is_empty() { "top level".to_string() } else { format!("[{path}]") };
                bail!("{source}: unknown key `{full}`; {section} allows: {}", allowed.join(", "));
            }
            Some(toml::Value::Table(s)) => match v {
                toml::Value::Table(u) => check_keys(u, s, &full, source)?,
                _ => bail!("{source}: `{full}` must be a table (section), got `{v}`"),
            },
            Some(_) => {}
        }
    }
    Ok(())
}

/// Deep-merges `over` into `base`.
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// Parses `section.key=value` (value as a TOML value; a bare word is a string).
pub fn parse_set(s: &str) -> Result<toml::Table> {
    let (key, value) =
        s.split_once('=').with_context(|| format!("--set `{s}`: expected section.key=value"))?;
    let key = key.trim();
    let value = value.trim();
    let parsed: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
        Ok(mut t) => t.remove("v").unwrap(),
        Err(_) => toml::Value::String(value.to_string()),
    };
    let mut parts: Vec<&str> = key.split('.').collect();
    if parts.len() < 2 || parts.iter().any(|p| p.is_empty()) {
        bail!("--set `{s}`: the key must be section.key (e.g. algo.td3.actor_lr)");
    }
    let last = parts.pop().unwrap();
    let mut table = toml::Table::new();
    table.insert(last.to_string(), parsed);
    for p in parts.iter().rev() {
        let mut outer = toml::Table::new();
        outer.insert(p.to_string(), toml::Value::Table(table));
        table = outer;
    }
    Ok(table)
}

/// `metrics.token_env` (before `[auth]`; "" meant no authentication) becomes
/// `auth.token_env`, so the `config.toml` of an older run directory still loads for
/// `up --resume` and means what it meant.
fn migrate_metrics_token_env(user: &mut toml::Table, path: &Path) {
    let Some(toml::Value::Table(metrics)) = user.get_mut("metrics") else { return };
    let Some(old) = metrics.remove("token_env") else { return };
    let var = old.as_str().unwrap_or_default().to_owned();
    tracing::warn!(
        "{}: `metrics.token_env` is now `[auth] token_env`; read as token_env = {var:?}{}",
        path.display(),
        if var.is_empty() { ", token_file_env = \"\" (no authentication, as before)" } else { "" }
    );
    let auth = user.entry("auth").or_insert_with(|| toml::Value::Table(toml::Table::new()));
    if let toml::Value::Table(auth) = auth {
        auth.entry("token_env").or_insert(toml::Value::String(var.clone()));
        if var.is_empty() {
            auth.entry("token_file_env").or_insert(toml::Value::String(String::new()));
        }
    }
}

impl Config {
    /// Default ← `file` ← each `--set`, then typed and validated.
    pub fn load(file: Option<&Path>, sets: &[String]) -> Result<Self> {
        let mut merged: toml::Table = toml::from_str(DEFAULT_TOML).context("embedded default.toml")?;
        let schema = merged.clone();
        if let Some(path) = file {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading config {}", path.display()))?;
            let mut user: toml::Table =
                toml::from_str(&text).with_context(|| format!("parsing config {}", path.display()))?;
            migrate_metrics_token_env(&mut user, path);
            check_keys(&user, &schema, "", &path.display().to_string())?;
            merge(&mut merged, user);
        }
        for s in sets {
            let t = parse_set(s)?;
            check_keys(&t, &schema, "", &format!("--set {s}"))?;
            merge(&mut merged, t);
        }
        let text = toml::to_string(&merged)?;
        let mut cfg: Config =
            toml::from_str(&text).context("invalid configuration (defaults + file + --set)")?;
        cfg.propagate();
        cfg.validate()?;
        Ok(cfg)
    }

    /// Beams the laser reduction pools: `env.laser_beams`, or for navigation with
    /// `laser_beams = 0` the lidar's `env.nav.beams`.
    pub fn laser_beams(&self) -> usize {
        if self.env.laser_beams == 0 && self.env.kind == EnvKind::Nav {
            self.env.nav.beams
        } else {
            self.env.laser_beams
        }
    }

    /// Bins the laser is min-pooled into: `env.laser_bins`, except for an environment
    /// without a lidar (pendulum, tracking) with `laser_beams = 0`, where there is
    /// nothing to pool and the reduction is off.
    pub fn laser_bins(&self) -> usize {
        if self.env.kind != EnvKind::Nav && self.env.laser_beams == 0 { 0 } else { self.env.laser_bins }
    }

    /// Copies `[network]` and `algo.threads` into every algorithm's struct, and
    /// `env.scene` into the navigation config.
    fn propagate(&mut self) {
        self.env.nav.scene = self.env.scene;
        let (h, a, t) = (&self.network.hidden, self.network.activation, self.algo.threads);
        self.algo.td3.hidden = h.clone();
        self.algo.td3.activation = a;
        self.algo.td3.threads = t;
        self.algo.ddpg.hidden = h.clone();
        self.algo.ddpg.activation = a;
        self.algo.ddpg.threads = t;
        self.algo.ddqn.hidden = h.clone();
        self.algo.ddqn.activation = a;
        self.algo.ddqn.threads = t;
    }

    /// Range checks; each error names the key, the value and what is allowed.
    pub fn validate(&self) -> Result<()> {
        fn pos_f(key: &str, v: f32) -> Result<()> {
            if !(v.is_finite() && v > 0.0) {
                bail!("`{key}` = {v}: must be a finite number > 0");
            }
            Ok(())
        }
        fn unit(key: &str, v: f32, lo_open: bool) -> Result<()> {
            let ok = v.is_finite() && v <= 1.0 && if lo_open { v > 0.0 } else { v >= 0.0 };
            if !ok {
                let r = if lo_open { "(0, 1]" } else { "[0, 1]" };
                bail!("`{key}` = {v}: must lie in {r}");
            }
            Ok(())
        }
        fn at_least(key: &str, v: u64, min: u64) -> Result<()> {
            if v < min {
                bail!("`{key}` = {v}: must be >= {min}");
            }
            Ok(())
        }
        at_least("run.steps", self.run.steps, 1)?;
        at_least("run.eval_episodes", self.run.eval_episodes as u64, 1)?;
        at_least("run.learner_log_every", self.run.learner_log_every, 1)?;
        if !(1..=3).contains(&self.env.scene) {
            bail!("`env.scene` = {}: must be 1, 2 or 3", self.env.scene);
        }
        let beams = self.laser_beams();
        if self.laser_bins() > beams {
            bail!(
                "`env.laser_bins` = {}: must be <= the laser beams ({beams}: env.laser_beams, or env.nav.beams when 0)",
                self.env.laser_bins
            );
        }
        if self.env.kind == EnvKind::Nav {
            self.env.nav.validate().map_err(|e| anyhow::anyhow!("[env.nav] {e}"))?;
        }
        if self.env.kind == EnvKind::Tracking {
            self.env.tracking.validate().map_err(|e| anyhow::anyhow!("[env.tracking] {e}"))?;
        }
        if !(1..=64).contains(&self.algo.threads) {
            bail!("`algo.threads` = {}: must lie in 1..=64", self.algo.threads);
        }
        if self.network.hidden.is_empty() || self.network.hidden.contains(&0) {
            bail!("`network.hidden` = {:?}: needs at least one layer, every width >= 1", self.network.hidden);
        }
        let t = &self.algo.td3;
        pos_f("algo.td3.actor_lr", t.actor_lr)?;
        pos_f("algo.td3.critic_lr", t.critic_lr)?;
        at_least("algo.td3.batch_size", t.batch_size as u64, 1)?;
        unit("algo.td3.gamma", t.gamma, false)?;
        unit("algo.td3.tau", t.tau, true)?;
        if !(t.policy_noise >= 0.0 && t.noise_clip >= 0.0 && t.exploration_noise >= 0.0) {
            bail!("`algo.td3.policy_noise`, `noise_clip`, `exploration_noise` must be >= 0");
        }
        at_least("algo.td3.policy_delay", t.policy_delay as u64, 1)?;
        let d = &self.algo.ddpg;
        pos_f("algo.ddpg.actor_lr", d.actor_lr)?;
        pos_f("algo.ddpg.critic_lr", d.critic_lr)?;
        at_least("algo.ddpg.batch_size", d.batch_size as u64, 1)?;
        unit("algo.ddpg.gamma", d.gamma, false)?;
        unit("algo.ddpg.tau", d.tau, true)?;
        pos_f("algo.ddpg.ou.dt", d.ou.dt)?;
        if !(d.ou.theta >= 0.0 && d.ou.sigma >= 0.0) {
            bail!("`algo.ddpg.ou.theta` and `algo.ddpg.ou.sigma` must be >= 0");
        }
        let q = &self.algo.ddqn;
        pos_f("algo.ddqn.lr", q.lr)?;
        at_least("algo.ddqn.batch_size", q.batch_size as u64, 1)?;
        unit("algo.ddqn.gamma", q.gamma, false)?;
        unit("algo.ddqn.tau", q.tau, true)?;
        at_least("algo.ddqn.target_update_every", q.target_update_every, 1)?;
        if !(2..=64).contains(&q.bins) {
            bail!("`algo.ddqn.bins` = {}: must lie in 2..=64", q.bins);
        }
        unit("algo.ddqn.epsilon_start", q.epsilon_start, false)?;
        unit("algo.ddqn.epsilon_decay", q.epsilon_decay, false)?;
        unit("algo.ddqn.epsilon_min", q.epsilon_min, false)?;
        pos_f("algo.ddqn.huber_delta", q.huber_delta)?;
        at_least("replay.capacity", self.replay.capacity as u64, 1)?;
        roam_rl::rate_limiter::RateLimiter::new(self.rate_limiter())
            .map_err(|e| anyhow::anyhow!("[replay] {e}"))?;
        self.transport.validate().map_err(|e| anyhow::anyhow!("[transport] {e}"))?;
        self.inference.validate().map_err(|e| anyhow::anyhow!("[inference] {e}"))?;
        self.learner.validate().map_err(|e| anyhow::anyhow!("[learner] {e}"))?;
        self.actor.validate().map_err(|e| anyhow::anyhow!("[actor] {e}"))?;
        if !(1..=256).contains(&self.up.actors) {
            bail!("`up.actors` = {}: must lie in 1..=256", self.up.actors);
        }
        if self.up.restart_backoff_ms == 0 || self.up.restart_max_ms < self.up.restart_backoff_ms {
            bail!(
                "`up.restart_backoff_ms` = {} / `up.restart_max_ms` = {}: need 1 <= backoff <= max",
                self.up.restart_backoff_ms,
                self.up.restart_max_ms
            );
        }
        at_least("up.stop_timeout_ms", self.up.stop_timeout_ms, 1)?;
        at_least("up.health_timeout_ms", self.up.health_timeout_ms, 1)?;
        at_least("up.progress_every_ms", self.up.progress_every_ms, 100)?;
        for (k, a) in [
            ("metrics.addr", &self.metrics.addr),
            ("metrics.learner_addr", &self.metrics.learner_addr),
            ("metrics.inference_addr", &self.metrics.inference_addr),
        ] {
            if a.parse::<std::net::SocketAddr>().is_err() {
                bail!("`{k}` = {a:?}: must be an IP:port socket address, e.g. 127.0.0.1:9464");
            }
        }
        if (self.metrics.actor_base_port as usize) + self.up.actors > 65535 {
            bail!(
                "`metrics.actor_base_port` = {}: base + up.actors must be <= 65535",
                self.metrics.actor_base_port
            );
        }
        Ok(())
    }

    pub fn rate_limiter(&self) -> roam_rl::rate_limiter::RateLimiterConfig {
        roam_rl::rate_limiter::RateLimiterConfig {
            min_size: self.replay.min_size,
            samples_per_insert: self.replay.samples_per_insert,
            error_buffer: self.replay.error_buffer,
        }
    }

    /// The resolved configuration as TOML (written to the run directory). The copies
    /// [`Config::propagate`] made into the algorithm structs are left out, so the file
    /// loads again with [`Config::load`] (the roles of `up` read it back).
    pub fn to_toml(&self) -> Result<String> {
        let mut table = toml::Table::try_from(self)?;
        if let Some(toml::Value::Table(algo)) = table.get_mut("algo") {
            for kind in ["td3", "ddpg", "ddqn"] {
                if let Some(toml::Value::Table(t)) = algo.get_mut(kind) {
                    for (key, _) in OWNED_ELSEWHERE {
                        t.remove(key);
                    }
                }
            }
        }
        Ok(toml::to_string(&table)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_loads_and_validates() {
        let c = Config::load(None, &[]).unwrap();
        // The algorithms' own defaults, with the embedded config's 64×64 networks.
        let hidden = vec![64, 64];
        assert_eq!(c.algo.td3, Td3Config { hidden: hidden.clone(), ..Td3Config::default() });
        assert_eq!(c.algo.ddqn, DdqnConfig { hidden: hidden.clone(), ..DdqnConfig::default() });
        assert_eq!(c.algo.ddpg, DdpgConfig { hidden, ..DdpgConfig::default() });
        // The resolved config reads back to the same thing, through the checked loader.
        let dir = std::env::temp_dir().join(format!("roam-cfg-back-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("resolved.toml");
        std::fs::write(&p, c.to_toml().unwrap()).unwrap();
        let back = Config::load(Some(&p), &[]).unwrap();
        assert_eq!(back.algo.td3, c.algo.td3);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_older_run_config_with_metrics_token_env_still_loads() {
        let dir = std::env::temp_dir().join(format!("roam-cfg-old-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("config.toml");
        // What session-3 run directories hold: "" = no authentication.
        std::fs::write(&p, "[metrics]\naddr = \"127.0.0.1:9464\"\ntoken_env = \"\"\n").unwrap();
        let c = Config::load(Some(&p), &[]).unwrap();
        assert_eq!((c.auth.token_env.as_str(), c.auth.token_file_env.as_str()), ("", ""));
        assert!(c.auth.token().unwrap().is_none(), "no authentication, as before");
        std::fs::write(&p, "[metrics]\ntoken_env = \"MY_TOKEN\"\n").unwrap();
        let c = Config::load(Some(&p), &[]).unwrap();
        assert_eq!(
            (c.auth.token_env.as_str(), c.auth.token_file_env.as_str()),
            ("MY_TOKEN", "ROAM_TOKEN_FILE")
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn set_overrides_and_errors_name_the_key() {
        let c =
            Config::load(None, &["algo.td3.actor_lr=1e-3".into(), "network.hidden=[64, 64]".into()]).unwrap();
        assert_eq!(c.algo.td3.actor_lr, 1e-3);
        assert_eq!(c.algo.td3.hidden, vec![64, 64]);
        let e = Config::load(None, &["algo.td3.lrr=1".into()]).unwrap_err().to_string();
        assert!(e.contains("algo.td3.lrr") && e.contains("actor_lr"), "{e}");
        let e = Config::load(None, &["algo.td3.gamma=1.5".into()]).unwrap_err().to_string();
        assert!(e.contains("algo.td3.gamma") && e.contains("[0, 1]"), "{e}");
        let e = Config::load(None, &["algo.kind=sac".into()]).unwrap_err();
        let e = format!("{e:#}");
        assert!(e.contains("sac") && e.contains("td3"), "{e}");
        let e = Config::load(None, &["algo.td3.hidden=[3]".into()]).unwrap_err().to_string();
        assert!(e.contains("network.hidden"), "{e}");
        let e = Config::load(None, &["replay.error_buffer=0.5".into()]).unwrap_err().to_string();
        assert!(e.contains("error_buffer"), "{e}");
    }

    #[test]
    fn file_layer_is_checked() {
        let dir = std::env::temp_dir().join(format!("roam-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("c.toml");
        std::fs::write(&p, "[run]\nsteps = 500\n[algo.ddqn]\nbins = 3\n").unwrap();
        let c = Config::load(Some(&p), &[]).unwrap();
        assert_eq!((c.run.steps, c.algo.ddqn.bins, c.run.eval_episodes), (500, 3, 10));
        std::fs::write(&p, "[runn]\nsteps = 500\n").unwrap();
        let e = Config::load(Some(&p), &[]).unwrap_err().to_string();
        assert!(e.contains("c.toml") && e.contains("runn") && e.contains("run") && e.contains("env"), "{e}");
        std::fs::write(&p, "[run]\nsteps = \"many\"\n").unwrap();
        let e = format!("{:#}", Config::load(Some(&p), &[]).unwrap_err());
        assert!(e.contains("steps"), "{e}");
        std::fs::write(&p, "[env]\nkind = \"tracking\"\n[env.tracking]\nepisode_time = 30.0\n").unwrap();
        let c = Config::load(Some(&p), &[]).unwrap();
        assert_eq!((c.env.kind, c.env.tracking.episode_time), (EnvKind::Tracking, 30.0));
        std::fs::write(&p, "[env]\nkind = \"nav\"\nscene = 3\nlaser_bins = 20\n[env.nav]\nbeams = 80\n")
            .unwrap();
        let c = Config::load(Some(&p), &[]).unwrap();
        assert_eq!((c.env.nav.scene, c.laser_beams()), (3, 80));
        let e = Config::load(Some(&p), &["env.laser_bins=81".into()]).unwrap_err().to_string();
        assert!(e.contains("laser_bins") && e.contains("80"), "{e}");
        std::fs::write(&p, "[env.tracking]\nepisode_tim = 30.0\n").unwrap();
        let e = format!("{:#}", Config::load(Some(&p), &[]).unwrap_err());
        assert!(e.contains("episode_tim"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn service_sections() {
        let c = Config::load(None, &[]).unwrap();
        assert_eq!((c.env.kind, c.env.scene, c.laser_bins(), c.up.actors), (EnvKind::Nav, 2, 20, 2));
        assert_eq!(c.transport.kind, roam_proto::transport::TransportKind::Grpc);
        assert_eq!(c.transport.transitions_queue, 4);
        assert_eq!(c.learner, roam_learner::LearnerConfig::default());
        assert_eq!(c.actor, roam_actor::ActorConfig::default());
        let c = Config::load(
            None,
            &["transport.kind=shm".into(), "learner.publish_every=7".into(), "actor.envs=2".into()],
        )
        .unwrap();
        assert_eq!(c.transport.kind, roam_proto::transport::TransportKind::Shm);
        assert_eq!((c.learner.publish_every, c.actor.envs), (7, 2));
        let e = Config::load(None, &["learner.publish_every=0".into()]).unwrap_err().to_string();
        assert!(e.contains("learner.publish_every") && e.contains("1..=1000000"), "{e}");
        let e = format!("{:#}", Config::load(None, &["actor.noise_sigmaa=1".into()]).unwrap_err());
        assert!(e.contains("noise_sigmaa") && e.contains("noise_sigma"), "{e}");
        let e = Config::load(None, &["metrics.addr=nowhere".into()]).unwrap_err().to_string();
        assert!(e.contains("metrics.addr"), "{e}");
        let e = Config::load(None, &["up.actorz=3".into()]).unwrap_err().to_string();
        assert!(e.contains("up.actorz") && e.contains("actors"), "{e}");
    }
}
