//! The schema's exceptions for roam's configuration: subtrees whose keys the owning
//! crate's serde type checks, and keys that were renamed, removed or belong to
//! another section. The CHANGELOG lists every renamed and removed key.

use roam_config_core::{KeyRule, Rules};

/// Subtrees with optional keys that the embedded default leaves out
/// (`env.nav.map`, `transport.act`, every `[env.tracking]` key, …).
const OPEN: [&str; 3] = ["env.nav", "env.tracking", "transport"];

/// Renamed keys: `(old, new)`.
const RENAMED: [(&str, &str); 1] = [("metrics.token_env", "auth.token_env")];

/// Removed keys: `(key, why)`.
const REMOVED: [(&str, &str); 2] = [
    (
        "learner.ingest_threads",
        "the learner always ran one ingest thread and nothing read it; delete the key",
    ),
    (
        "learner.replay_save_every_ms",
        "the replay is now saved incrementally with every checkpoint (`learner.save_replay`); delete the key",
    ),
];

/// The rules [`crate::Config::load`] checks every layer with.
pub fn rules() -> Rules {
    let mut keys: Vec<(String, KeyRule)> = Vec::new();
    keys.extend(RENAMED.iter().map(|(old, new)| (old.to_string(), KeyRule::Renamed(new.to_string()))));
    keys.extend(REMOVED.iter().map(|(key, why)| (key.to_string(), KeyRule::Removed(why.to_string()))));
    for (key, owner) in roam_rl::config::SET_ELSEWHERE {
        keys.push((format!("algo.*.{key}"), KeyRule::SetElsewhere(owner.to_string())));
    }
    Rules { open: OPEN.iter().map(|s| s.to_string()).collect(), keys }
}
