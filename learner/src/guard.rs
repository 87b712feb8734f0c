//! The learner's side of finite learning: after every update the losses and the Q
//! estimate are checked (`roam_rl::divergence`), and before every publish and
//! checkpoint the whole state. A diverged update restores the last finite snapshot
//! (networks, targets, optimiser moments), is counted in
//! `roam_learner_diverged_updates_total` and is never published or checkpointed.
//! After [`MAX_CONSECUTIVE_RESTORES`] restores with no finite state in between the
//! learner cannot publish finite weights: it says so in the log and its `/healthz`
//! fails until a finite state is published again.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use roam_rl::agent::{Agent, UpdateStats};
use roam_rl::divergence::{Divergence, Guard};
use roam_telemetry::LearnerMetrics;

use crate::LearnerError;

/// Restores in a row (no finite snapshot in between) after which the learner
/// reports unhealthy: with `publish_every` = 50, five restores mean no finite
/// weights for at least five attempts at the next version.
pub const MAX_CONSECUTIVE_RESTORES: u32 = 5;

pub(crate) struct FiniteGuard {
    guard: Guard,
    /// The flag behind the role's `/healthz`, when it has one.
    health: Option<Arc<AtomicBool>>,
    unhealthy: bool,
}

impl FiniteGuard {
    pub(crate) fn new(q_bound: f32, health: Option<Arc<AtomicBool>>) -> Self {
        FiniteGuard { guard: Guard::new(q_bound), health, unhealthy: false }
    }

    /// After one update: `Ok(true)` when it stands, `Ok(false)` when it diverged and
    /// the last finite snapshot was restored.
    pub(crate) fn after_update(
        &mut self,
        agent: &mut dyn Agent,
        stats: &UpdateStats,
        metrics: &LearnerMetrics,
    ) -> Result<bool, LearnerError> {
        match self.guard.check_update(stats) {
            Ok(()) => Ok(true),
            Err(d) => self.restore(agent, d, metrics).map(|()| false),
        }
    }

    /// Before a publish or a checkpoint: `Ok(true)` when the whole state is finite
    /// (it becomes the snapshot), `Ok(false)` when it was not and the last finite
    /// snapshot was restored instead.
    pub(crate) fn verify(
        &mut self,
        agent: &mut dyn Agent,
        metrics: &LearnerMetrics,
    ) -> Result<bool, LearnerError> {
        match self.guard.snapshot(agent) {
            Ok(()) => {
                if self.unhealthy {
                    tracing::info!("finite weights again after diverged updates: healthy");
                    self.set_unhealthy(false);
                }
                Ok(true)
            }
            Err(d) => self.restore(agent, d, metrics).map(|()| false),
        }
    }

    fn restore(
        &mut self,
        agent: &mut dyn Agent,
        d: Divergence,
        metrics: &LearnerMetrics,
    ) -> Result<(), LearnerError> {
        metrics.diverged_updates.inc();
        if !self.guard.restore(agent)? {
            return Err(LearnerError::Diverged(format!("{d} before any finite state was kept")));
        }
        let (updates, restores) = (agent.updates(), self.guard.consecutive_restores());
        tracing::warn!(updates, restores, "update diverged ({d}): restored the last finite snapshot");
        if restores >= MAX_CONSECUTIVE_RESTORES && !self.unhealthy {
            tracing::error!(
                restores,
                q_bound = self.guard.q_bound(),
                "the learner cannot publish finite weights ({d}); /healthz fails until it can"
            );
            self.set_unhealthy(true);
        }
        Ok(())
    }

    fn set_unhealthy(&mut self, unhealthy: bool) {
        self.unhealthy = unhealthy;
        if let Some(h) = &self.health {
            h.store(!unhealthy, Ordering::SeqCst);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use roam_rl::td3::{Td3, Td3Config};

    #[test]
    fn restores_in_a_row_fail_health_until_a_finite_state_is_kept() {
        let mut agent =
            Td3::new(3, 1, Td3Config { batch_size: 8, hidden: vec![8, 8], ..Td3Config::default() }, 2);
        let metrics = LearnerMetrics::register(&mut roam_telemetry::Registry::default());
        let health = Arc::new(AtomicBool::new(true));
        let mut g = FiniteGuard::new(1000.0, Some(health.clone()));
        assert!(g.verify(&mut agent, &metrics).unwrap());
        let huge = UpdateStats { critic_loss: 1.0, actor_loss: None, q_mean: 1e9 };
        for i in 1..=MAX_CONSECUTIVE_RESTORES {
            assert!(!g.after_update(&mut agent, &huge, &metrics).unwrap());
            assert_eq!(health.load(Ordering::SeqCst), i < MAX_CONSECUTIVE_RESTORES, "after {i} restores");
        }
        assert_eq!(metrics.diverged_updates.get(), MAX_CONSECUTIVE_RESTORES as u64);
        let fine = UpdateStats { q_mean: 3.0, ..huge };
        assert!(g.after_update(&mut agent, &fine, &metrics).unwrap());
        assert!(g.verify(&mut agent, &metrics).unwrap());
        assert!(health.load(Ordering::SeqCst), "healthy again once a finite state is kept");
    }
}
