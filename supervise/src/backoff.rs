//! Restart policy of a supervised child: when to restart it, and how long to wait
//! first — exponential backoff with a cap, reset once the child has stayed healthy
//! for a while (so a crash an hour after the last one restarts fast, while a crash
//! loop slows down to one attempt per `max`).

use std::process::ExitStatus;
use std::time::Duration;

/// When a child that exited on its own is started again.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RestartMode {
    /// Whatever the exit status (a service that must always run).
    Always,
    /// Only after a failure: non-zero exit code or death by a signal.
    OnFailure,
    /// Never (a job that finishes, or a child whose exit must end the run).
    Never,
}

/// Exponential backoff parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Backoff {
    /// Delay before the first restart.
    pub initial: Duration,
    /// Largest delay.
    pub max: Duration,
    /// Growth per consecutive failure (≥ 1).
    pub factor: f64,
    /// A child healthy at least this long before it exited restarts after `initial` again.
    pub reset_after: Duration,
}

impl Default for Backoff {
    fn default() -> Self {
        Self {
            initial: Duration::from_millis(250),
            max: Duration::from_secs(30),
            factor: 2.0,
            reset_after: Duration::from_secs(60),
        }
    }
}

/// What the supervisor does when a child exits on its own.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestartPolicy {
    pub mode: RestartMode,
    pub backoff: Backoff,
    /// Give up after this many restarts in a row that did not stay healthy for
    /// `backoff.reset_after` (a crash loop); `None`: never give up.
    pub max_failures_in_a_row: Option<u32>,
}

impl RestartPolicy {
    pub fn always() -> Self {
        Self { mode: RestartMode::Always, backoff: Backoff::default(), max_failures_in_a_row: None }
    }

    pub fn on_failure() -> Self {
        Self { mode: RestartMode::OnFailure, backoff: Backoff::default(), max_failures_in_a_row: None }
    }

    pub fn never() -> Self {
        Self { mode: RestartMode::Never, backoff: Backoff::default(), max_failures_in_a_row: None }
    }

    pub fn with_backoff(mut self, backoff: Backoff) -> Self {
        self.backoff = backoff;
        self
    }

    /// Give up after `n` failed restarts in a row (see `max_failures_in_a_row`).
    pub fn giving_up_after(mut self, n: u32) -> Self {
        self.max_failures_in_a_row = Some(n);
        self
    }

    /// Whether a child that exited with `status` is restarted.
    pub fn should_restart(&self, status: ExitStatus) -> bool {
        match self.mode {
            RestartMode::Always => true,
            RestartMode::OnFailure => !status.success(),
            RestartMode::Never => false,
        }
    }
}

/// The evolving delay of one child.
#[derive(Debug, Clone)]
pub struct BackoffState {
    backoff: Backoff,
    next: Duration,
}

impl BackoffState {
    pub fn new(backoff: Backoff) -> Self {
        Self { next: backoff.initial, backoff }
    }

    /// The delay before the next restart of a child that was healthy for
    /// `healthy_for` (`None`: it never became healthy) before exiting.
    pub fn next_delay(&mut self, healthy_for: Option<Duration>) -> Duration {
        if healthy_for.is_some_and(|d| d >= self.backoff.reset_after) {
            self.next = self.backoff.initial;
        }
        let delay = self.next.min(self.backoff.max);
        let grown = delay.as_secs_f64() * self.backoff.factor.max(1.0);
        self.next = Duration::from_secs_f64(grown.min(self.backoff.max.as_secs_f64()));
        delay
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::process::ExitStatusExt;

    fn ms(n: u64) -> Duration {
        Duration::from_millis(n)
    }

    #[test]
    fn grows_to_the_cap_and_resets_after_a_healthy_period() {
        let b = Backoff { initial: ms(100), max: ms(1000), factor: 2.0, reset_after: ms(5000) };
        let mut s = BackoffState::new(b);
        let delays: Vec<_> = (0..6).map(|_| s.next_delay(Some(ms(10)))).collect();
        assert_eq!(delays, [ms(100), ms(200), ms(400), ms(800), ms(1000), ms(1000)]);
        // Never healthy: no reset.
        assert_eq!(s.next_delay(None), ms(1000));
        // Healthy long enough: back to the initial delay, then growing again.
        assert_eq!(s.next_delay(Some(ms(5000))), ms(100));
        assert_eq!(s.next_delay(Some(ms(4999))), ms(200));
    }

    #[test]
    fn restart_modes() {
        let ok = ExitStatus::from_raw(0);
        let failed = ExitStatus::from_raw(3 << 8);
        let killed = ExitStatus::from_raw(9);
        assert!(RestartPolicy::always().should_restart(ok));
        assert!(RestartPolicy::always().should_restart(killed));
        assert!(!RestartPolicy::on_failure().should_restart(ok));
        assert!(RestartPolicy::on_failure().should_restart(failed));
        assert!(RestartPolicy::on_failure().should_restart(killed));
        assert!(!RestartPolicy::never().should_restart(killed));
    }
}
