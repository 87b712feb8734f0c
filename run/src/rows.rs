//! The typed rows of the run's CSV files. `learner.csv` has the same columns under
//! `orchestrator train`, the learner role of `up` and the experiments; `episodes.csv`
//! too (`train` has one actor, 0). Numbers are written as the files always had
//! them (fixed decimals where a reader compares text), and read back with serde.

use crate::csv_file::Row;
use serde::{Deserialize, Serialize, Serializer};

/// One row of `episodes.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRow {
    /// Environment steps of the whole run when the episode ended.
    pub env_step: u64,
    pub actor: u32,
    /// The run's (`up`: the learner's) episode counter.
    pub episode: u64,
    #[serde(rename = "return", serialize_with = "display")]
    pub episode_return: f64,
    pub length: u32,
    /// `success`, `collision`, `timeout` (`none` when the actor did not say).
    pub outcome: String,
    /// The success rate over the last 50 episodes, this one included (`train`: its
    /// one actor; `up`: every actor's episodes in the order the learner got them).
    #[serde(serialize_with = "fixed4")]
    pub success_rate_50: f64,
    /// Version of the policy that acted at the episode's end.
    pub policy_version: u64,
    /// Seconds since the run (this process) started.
    #[serde(serialize_with = "fixed3")]
    pub wall_time_s: f64,
}

impl Row for EpisodeRow {
    const COLUMNS: &'static [&'static str] = &[
        "env_step",
        "actor",
        "episode",
        "return",
        "length",
        "outcome",
        "success_rate_50",
        "policy_version",
        "wall_time_s",
    ];
}

/// One row of `learner.csv`: the means over one logging interval of updates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearnerRow {
    /// Environment steps ingested (trained on) so far.
    pub env_step: u64,
    /// Updates done so far.
    pub updates: u64,
    #[serde(serialize_with = "display")]
    pub critic_loss: f64,
    /// Empty when no actor update happened in the interval (Double DQN, TD3's delay).
    #[serde(serialize_with = "display_opt")]
    pub actor_loss: Option<f64>,
    #[serde(serialize_with = "display")]
    pub q_mean: f64,
    #[serde(serialize_with = "fixed1")]
    pub updates_per_s: f64,
    pub replay_size: usize,
    /// The weight version published last (`train`: the update count).
    pub policy_version: u64,
}

impl Row for LearnerRow {
    const COLUMNS: &'static [&'static str] = &[
        "env_step",
        "updates",
        "critic_loss",
        "actor_loss",
        "q_mean",
        "updates_per_s",
        "replay_size",
        "policy_version",
    ];
}

/// One row of `eval.csv` (`train`'s deterministic evaluations).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalRow {
    pub env_step: u64,
    pub updates: u64,
    #[serde(serialize_with = "fixed6")]
    pub mean_return: f64,
    #[serde(serialize_with = "fixed6")]
    pub std_return: f64,
    #[serde(serialize_with = "fixed2")]
    pub mean_length: f64,
    #[serde(serialize_with = "fixed4")]
    pub success_rate: f64,
}

impl Row for EvalRow {
    const COLUMNS: &'static [&'static str] =
        &["env_step", "updates", "mean_return", "std_return", "mean_length", "success_rate"];
}

// Rust's `Display` for floats (`-2`, `0.125`), as the files were always written.
fn display<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(x)
}
fn display_opt<S: Serializer>(x: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
    match x {
        Some(x) => s.collect_str(x),
        None => s.serialize_str(""),
    }
}
fn fixed1<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(&format_args!("{x:.1}"))
}
fn fixed2<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(&format_args!("{x:.2}"))
}
fn fixed3<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(&format_args!("{x:.3}"))
}
fn fixed4<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(&format_args!("{x:.4}"))
}
fn fixed6<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(&format_args!("{x:.6}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The columns a row type declares are the names serde writes.
    fn serde_header<R: Row>(row: &R) -> Vec<String> {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.serialize(row).unwrap();
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        text.lines().next().unwrap().split(',').map(str::to_owned).collect()
    }

    #[test]
    fn declared_columns_are_serdes() {
        let e = EpisodeRow {
            env_step: 1,
            actor: 0,
            episode: 1,
            episode_return: 0.0,
            length: 1,
            outcome: "success".into(),
            success_rate_50: 1.0,
            policy_version: 0,
            wall_time_s: 0.0,
        };
        assert_eq!(serde_header(&e), EpisodeRow::COLUMNS);
        let l = LearnerRow {
            env_step: 1,
            updates: 1,
            critic_loss: 0.5,
            actor_loss: None,
            q_mean: 0.0,
            updates_per_s: 1.0,
            replay_size: 1,
            policy_version: 1,
        };
        assert_eq!(serde_header(&l), LearnerRow::COLUMNS);
        let v = EvalRow {
            env_step: 1,
            updates: 1,
            mean_return: 0.0,
            std_return: 0.0,
            mean_length: 1.0,
            success_rate: 0.0,
        };
        assert_eq!(serde_header(&v), EvalRow::COLUMNS);
    }
}
