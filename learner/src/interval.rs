//! One logging interval of the update loop: the means `learner.csv` gets every
//! `log_every` updates, and the update rate over the interval.

use std::time::Instant;

use roam_rl::agent::UpdateStats;
use roam_run::LearnerRow;

pub(crate) struct Interval {
    sum_critic: f64,
    sum_actor: f64,
    n_actor: u64,
    sum_q: f64,
    n: u64,
    since: Instant,
    /// The update count when the interval began.
    from_update: u64,
}

impl Interval {
    pub(crate) fn starting_at(updates: u64) -> Self {
        Interval {
            sum_critic: 0.0,
            sum_actor: 0.0,
            n_actor: 0,
            sum_q: 0.0,
            n: 0,
            since: Instant::now(),
            from_update: updates,
        }
    }

    pub(crate) fn add(&mut self, s: &UpdateStats) {
        self.sum_critic += s.critic_loss as f64;
        self.sum_q += s.q_mean as f64;
        if let Some(a) = s.actor_loss {
            self.sum_actor += a as f64;
            self.n_actor += 1;
        }
        self.n += 1;
    }

    /// The interval's row, ending at update `updates` (the caller fills the run's
    /// counters), and a fresh interval from there.
    pub(crate) fn close(&mut self, updates: u64) -> LearnerRow {
        let dt = self.since.elapsed().as_secs_f64().max(1e-9);
        let n = self.n.max(1) as f64;
        let row = LearnerRow {
            env_step: 0,
            updates,
            critic_loss: self.sum_critic / n,
            actor_loss: (self.n_actor > 0).then(|| self.sum_actor / self.n_actor as f64),
            q_mean: self.sum_q / n,
            updates_per_s: (updates - self.from_update) as f64 / dt,
            replay_size: 0,
            policy_version: 0,
        };
        *self = Interval::starting_at(updates);
        row
    }
}
