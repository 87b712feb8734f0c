//! Every key of the embedded default is used: for each leaf key the test sets a
//! value other than the default and checks that something a role or command
//! receives from the configuration changes — the section structs handed to the
//! roles (`LearnerConfig`, `InferenceConfig`, `ActorConfig`, `TransportConfig`, the
//! simulator's `NavConfig`, …), the agent `roam_rl::build` makes, the trainer's
//! settings. A key that is deserialized but flows into none of these fails here.
//!
//! The new value is derived mechanically (integers +1, fractions halved, other
//! numbers doubled, booleans flipped, socket addresses on the next port, other
//! strings with a suffix); [`EXPLICIT`] holds the keys that need a particular value
//! and [`CONTEXT`] the keys whose effect shows only with another key set.

use roam_config::{Config, DEFAULT_TOML};

/// Keys whose mechanical change would be invalid: the value to use instead.
const EXPLICIT: [(&str, &str); 9] = [
    ("env.reduction", "\"nmf\""),
    ("env.nav.timeout", "\"fail\""),
    ("algo.exploration", "\"epsilon\""),
    ("env.kind", "\"pendulum\""),
    // 1 beam could not hold the 20 bins; 60 is what 0 already means for 60 lidar beams.
    ("env.laser_beams", "40"),
    ("algo.kind", "\"ddpg\""),
    ("network.activation", "\"tanh\""),
    ("transport.kind", "\"shm\""),
    // Its context (below) already turns it on.
    ("tls.generate", "false"),
];

/// Keys under a prefix that only matter with another key set (in both the
/// default and the changed configuration): the agent is built for `algo.kind` only,
/// `[env.nmf]` is read with `env.reduction = "nmf"` only.
/// `[tls]`: with `tls.generate` on, no file has to exist and each key may change alone;
/// `[algo.noise_anneal]`: with room between its episodes, `from_episode` may grow.
const CONTEXT: [(&str, &str); 6] = [
    ("env.nmf.", "env.reduction=\"nmf\""),
    ("algo.ddpg.", "algo.kind=\"ddpg\""),
    ("algo.ddqn.", "algo.kind=\"ddqn\""),
    ("algo.epsilon.", "algo.exploration=\"epsilon\""),
    ("tls.", "tls.generate=true"),
    ("algo.noise_anneal.", "algo.noise_anneal.to_episode=100"),
];

/// What the roles and commands receive, by name.
fn received(cfg: &Config) -> Vec<(&'static str, String)> {
    vec![
        ("train: the trainer's settings", format!("{:?}", cfg.trainer_config())),
        ("train / learner / inference: the agent", format!("{:?}", cfg.agent_spec(24, 2))),
        ("train / roles: the environment kind", format!("{:?}", cfg.env.kind)),
        ("train / actor: the navigation env", format!("{:?}", cfg.env.nav)),
        ("train: the tracking env", format!("{:?}", cfg.env.tracking)),
        ("train / roles / python: the laser reduction", format!("{:?}", cfg.env.reduction_spec())),
        ("roles: [transport]", format!("{:?}", cfg.transport)),
        ("inference: [inference]", format!("{:?}", cfg.inference)),
        ("learner: [learner]", format!("{:?}", cfg.learner)),
        ("actor: [actor]", format!("{:?}", cfg.actor)),
        ("roles / up: [metrics]", format!("{:?}", cfg.metrics)),
        ("roles / up: [auth]", format!("{:?}", cfg.auth)),
        ("roles / up: [tls]", format!("{:?}", cfg.tls)),
        ("up: [up]", format!("{:?}", cfg.up)),
        ("train / up: the run directory name", cfg.run.name.clone()),
        ("train: the final checkpoint", cfg.run.checkpoint.to_string()),
    ]
}

fn leaves(t: &toml::Table, prefix: &str, out: &mut Vec<(String, toml::Value)>) {
    for (k, v) in t {
        let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        match v {
            toml::Value::Table(sub) => leaves(sub, &key, out),
            _ => out.push((key, v.clone())),
        }
    }
}

/// A value other than `v` that the key allows, derived from `v` alone.
fn changed(v: &toml::Value) -> toml::Value {
    use toml::Value::*;
    match v {
        Integer(n) => Integer(n + 1),
        Float(f) if *f == 0.0 || *f == 1.0 => Float(0.5),
        Float(f) if *f > 0.0 && *f < 1.0 => Float(f / 2.0),
        Float(f) => Float(f * 2.0),
        Boolean(b) => Boolean(!b),
        String(s) => String(match s.parse::<std::net::SocketAddr>() {
            Ok(mut a) => {
                a.set_port(a.port() + 1);
                a.to_string()
            }
            Err(_) => format!("{s}X"),
        }),
        Array(a) => {
            Array(a.iter().map(|x| if let Integer(n) = x { Integer(n * 2) } else { x.clone() }).collect())
        }
        other => panic!("no mechanical change for {other}"),
    }
}

#[test]
fn every_key_of_the_default_reaches_a_role_or_command() {
    let default: toml::Table = toml::from_str(DEFAULT_TOML).unwrap();
    let mut keys = Vec::new();
    leaves(&default, "", &mut keys);
    assert!(keys.len() > 60, "the default has {} leaf keys", keys.len());
    let mut dead = Vec::new();
    for (key, value) in keys {
        let context: Vec<String> =
            CONTEXT.iter().filter(|(p, _)| key.starts_with(p)).map(|(_, s)| s.to_string()).collect();
        let new = match EXPLICIT.iter().find(|(k, _)| *k == key) {
            Some((_, v)) => v.to_string(),
            None => changed(&value).to_string(),
        };
        let base = Config::load(None, &context).unwrap_or_else(|e| panic!("{key}: context {context:?}: {e}"));
        let mut sets = context.clone();
        sets.push(format!("{key}={new}"));
        let cfg = Config::load(None, &sets)
            .unwrap_or_else(|e| panic!("{key} = {new} (from {value}) is refused: {e}; add it to EXPLICIT"));
        let differs = received(&base).iter().zip(received(&cfg)).any(|((_, a), (_, b))| *a != b);
        if !differs {
            dead.push(format!("{key} = {new}"));
        }
    }
    assert!(dead.is_empty(), "keys that change nothing a role or command receives: {dead:?}");
}
