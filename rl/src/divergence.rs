//! Divergence of learning: the bound on |Q| beyond which an update counts as
//! diverged, derived from the environment's reward range.
//!
//! With every reward in `[−R_max, R_max]` a true action value obeys
//! `|Q| ≤ R_max / (1 − γ)` (the discounted sum of the largest reward forever). The
//! estimates of a healthy critic overshoot that early in training, so the bound
//! allows [`Q_BOUND_FACTOR`] times as much; an estimate beyond it is no longer
//! learning the task.
//!
//! [`Guard`] keeps the last finite state of an agent (networks, targets, optimiser
//! moments) and puts it back after an update that diverged; the learner role uses
//! it after every update and before every publish and checkpoint.

use crate::agent::{Agent, UpdateStats};
use crate::checkpoint::{Checkpoint, CheckpointError};

/// `k` of `|Q| ≤ k · R_max / (1 − γ)`: ten times the largest true value leaves room
/// for the critic's overestimation early in training and catches a blow-up long
/// before `f32` overflows.
pub const Q_BOUND_FACTOR: f32 = 10.0;

/// `k · R_max / (1 − γ)` with `k` = [`Q_BOUND_FACTOR`]; infinite for `γ ≥ 1` or an
/// unbounded reward (then only finiteness is checked).
pub fn q_bound(reward_abs_max: f32, gamma: f32) -> f32 {
    if gamma.is_nan() || gamma >= 1.0 || !reward_abs_max.is_finite() {
        return f32::INFINITY;
    }
    // At least one reward unit, so a task whose rewards are all 0 still has a bound.
    Q_BOUND_FACTOR * reward_abs_max.max(1.0) / (1.0 - gamma.max(0.0))
}

/// Why an update counts as diverged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Divergence {
    #[error("the {what} is {value}, not finite")]
    NonFiniteLoss { what: &'static str, value: f32 },
    #[error("the mean Q estimate {q} is beyond the divergence bound ±{bound}")]
    QBeyondBound { q: f32, bound: f32 },
    #[error("tensor `{tensor}` of the agent's state is not finite")]
    NonFiniteState { tensor: String },
}

/// Checks one update's losses and Q estimate: finite, and `|Q| ≤ q_bound`.
pub fn check_update(stats: &UpdateStats, q_bound: f32) -> Result<(), Divergence> {
    let losses = [
        ("critic loss", Some(stats.critic_loss)),
        ("actor loss", stats.actor_loss),
        ("mean Q", Some(stats.q_mean)),
    ];
    for (what, v) in losses {
        if let Some(value) = v
            && !value.is_finite()
        {
            return Err(Divergence::NonFiniteLoss { what, value });
        }
    }
    if stats.q_mean.abs() > q_bound {
        return Err(Divergence::QBeyondBound { q: stats.q_mean, bound: q_bound });
    }
    Ok(())
}

/// Checks every tensor of the agent's state (networks, targets, optimiser moments).
pub fn check_state(agent: &dyn Agent) -> Result<(), Divergence> {
    let (tensors, _) = agent.state();
    match tensors.iter().find(|t| !t.data.iter().fold(true, |ok, x| ok & x.is_finite())) {
        Some(t) => Err(Divergence::NonFiniteState { tensor: t.name.clone() }),
        None => Ok(()),
    }
}

/// The last finite state of an agent and what restoring it cost so far. The
/// learner [`Guard::snapshot`]s before every publish (so the snapshot is what the
/// actors last got), [`Guard::restore`]s after a diverged update, and never
/// publishes or checkpoints a state that failed [`check_state`].
#[derive(Debug)]
pub struct Guard {
    q_bound: f32,
    snapshot: Option<Checkpoint>,
    restores: u64,
    consecutive: u32,
}

impl Guard {
    pub fn new(q_bound: f32) -> Self {
        Guard { q_bound, snapshot: None, restores: 0, consecutive: 0 }
    }

    pub fn q_bound(&self) -> f32 {
        self.q_bound
    }

    /// [`check_update`] with this guard's bound.
    pub fn check_update(&self, stats: &UpdateStats) -> Result<(), Divergence> {
        check_update(stats, self.q_bound)
    }

    /// Keeps the agent's state as the one to restore, if it is finite; a state that
    /// is not is an error and the old snapshot stays.
    pub fn snapshot(&mut self, agent: &dyn Agent) -> Result<(), Divergence> {
        check_state(agent)?;
        let (tensors, meta) = agent.state();
        let ck = self.snapshot.get_or_insert_with(|| Checkpoint {
            path: "<last finite snapshot>".into(),
            tensors: Default::default(),
            meta: Default::default(),
        });
        // Reuses the snapshot's buffers: no allocation after the first one.
        for t in &tensors {
            let e = ck.tensors.entry(t.name.clone()).or_default();
            e.0.clone_from(&t.shape);
            e.1.clear();
            e.1.extend_from_slice(t.data);
        }
        ck.meta = meta.into_iter().collect();
        self.consecutive = 0;
        Ok(())
    }

    /// Puts the last snapshot (networks, targets, optimiser state) back into the
    /// agent and counts the restore; `false` when there is none yet. The agent's
    /// update counter goes on (the diverged updates were done and count as such), so
    /// the learner's cadences and `learner.csv` stay monotonic.
    pub fn restore(&mut self, agent: &mut dyn Agent) -> Result<bool, CheckpointError> {
        self.restores += 1;
        self.consecutive += 1;
        let Some(ck) = &mut self.snapshot else { return Ok(false) };
        ck.meta.insert("updates".into(), agent.updates().to_string());
        agent.load_state(ck).map(|()| true)
    }

    /// Restores since the guard was made.
    pub fn restores(&self) -> u64 {
        self.restores
    }

    /// Restores since the last successful snapshot.
    pub fn consecutive_restores(&self) -> u32 {
        self.consecutive
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::replay::Batch;
    use crate::td3::{Td3, Td3Config};

    fn td3() -> Td3 {
        Td3::new(3, 1, Td3Config { batch_size: 8, hidden: vec![8, 8], ..Td3Config::default() }, 2)
    }

    fn batch(reward: f32) -> Batch {
        let mut b = Batch::new(8, 3, 1);
        b.obs.iter_mut().enumerate().for_each(|(i, o)| *o = (i % 5) as f32 / 5.0);
        b.next_obs.clone_from(&b.obs);
        b.reward.iter_mut().for_each(|r| *r = reward);
        b
    }

    #[test]
    fn the_bound_follows_the_reward_range_and_gamma() {
        assert!((q_bound(100.0, 0.99) - 100_000.0).abs() < 1.0);
        assert_eq!(q_bound(100.0, 1.0), f32::INFINITY);
        assert_eq!(q_bound(f32::INFINITY, 0.9), f32::INFINITY);
        let s = UpdateStats { critic_loss: 1.0, actor_loss: None, q_mean: 2e5 };
        assert!(matches!(check_update(&s, 1e5), Err(Divergence::QBeyondBound { .. })));
        assert!(check_update(&UpdateStats { q_mean: -9e4, ..s }, 1e5).is_ok());
        let nan = UpdateStats { actor_loss: Some(f32::NAN), q_mean: 0.0, ..s };
        assert!(matches!(check_update(&nan, 1e5), Err(Divergence::NonFiniteLoss { what: "actor loss", .. })));
    }

    #[test]
    fn a_nan_update_is_caught_and_the_snapshot_restored() {
        let mut agent = td3();
        let mut guard = Guard::new(q_bound(1.0, 0.99));
        for _ in 0..5 {
            guard.check_update(&agent.update(&batch(0.5))).unwrap();
        }
        guard.snapshot(&agent).unwrap();
        let before = agent.policy().params().to_vec();
        // Rewards near f32::MAX overflow the TD target: the loss is no longer finite.
        let mut caught = false;
        for _ in 0..4 {
            caught |= guard.check_update(&agent.update(&batch(f32::MAX))).is_err();
        }
        assert!(caught && check_state(&agent).is_err(), "the poisoned updates diverged");
        assert!(guard.snapshot(&agent).is_err(), "a non-finite state is never kept");
        assert!(guard.restore(&mut agent).unwrap());
        // The networks and optimiser are the snapshot's; the update count goes on.
        assert_eq!((agent.policy().params(), agent.updates()), (&before[..], 9));
        check_state(&agent).unwrap();
        assert_eq!((guard.restores(), guard.consecutive_restores()), (1, 1));
        // Training goes on from the snapshot, optimiser state included.
        guard.check_update(&agent.update(&batch(0.5))).unwrap();
        guard.snapshot(&agent).unwrap();
        assert_eq!(guard.consecutive_restores(), 0);
    }

    #[test]
    fn a_huge_but_finite_q_is_caught_and_the_snapshot_restored() {
        let mut agent = td3();
        let mut guard = Guard::new(q_bound(1.0, 0.99));
        guard.snapshot(&agent).unwrap();
        let before = agent.policy().params().to_vec();
        let mut stats = agent.update(&batch(0.5));
        guard.check_update(&stats).unwrap();
        // An estimate far beyond ±10·1/(1−0.99) = ±1000, though finite.
        stats.q_mean = 3.0e6;
        let verdict = guard.check_update(&stats);
        assert!(matches!(verdict, Err(Divergence::QBeyondBound { .. })), "{verdict:?}");
        assert!(guard.restore(&mut agent).unwrap());
        assert_eq!((agent.policy().params(), agent.updates()), (&before[..], 1));
    }
}
