//! Ctrl-C and SIGTERM as a [`CancellationToken`]: the one shutdown signal every
//! long-running subcommand (`up`, the roles) passes down to its tasks.
//!
//! Repeats are one request. Tools send a stop signal more than once: coreutils
//! `timeout` signals its child and then the child's whole process group, a shell's
//! `kill` loop or an orchestrator may resend it, and the kernel's parent-death
//! signal may follow the supervisor's own SIGTERM. So every signal within
//! [`REPEAT_WINDOW`] of the first is folded into it, and a later SIGTERM is folded
//! too: programs that mean "now" follow SIGTERM with SIGKILL. Only a second Ctrl-C
//! (SIGINT) after the window — a person at a terminal who does not want to wait
//! for the final checkpoint — exits at once (status 130). See [`Fold`].

use std::time::{Duration, Instant};

use tokio::signal::unix::{SignalKind, signal};
use tokio_util::sync::CancellationToken;

/// Signals within this long of the first stop signal count as that one request.
pub const REPEAT_WINDOW: Duration = Duration::from_secs(3);

/// The stop signals handled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopSignal {
    Term,
    Int,
}

impl StopSignal {
    fn name(self) -> &'static str {
        match self {
            StopSignal::Term => "SIGTERM",
            StopSignal::Int => "SIGINT",
        }
    }
}

/// What to do on a stop signal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// The first one: begin the graceful shutdown.
    Shutdown,
    /// A repeat of the request already being served: nothing more to do.
    Repeat,
    /// A second Ctrl-C after the window: exit at once.
    ExitNow,
}

/// Folds repeated stop signals into one request (see the module docs).
#[derive(Debug, Default)]
pub struct Fold {
    first: Option<Instant>,
}

impl Fold {
    /// The action for `sig` arriving at `now`.
    pub fn on(&mut self, sig: StopSignal, now: Instant) -> Action {
        match self.first {
            None => {
                self.first = Some(now);
                Action::Shutdown
            }
            Some(t) if now.saturating_duration_since(t) < REPEAT_WINDOW => Action::Repeat,
            Some(_) if sig == StopSignal::Int => Action::ExitNow,
            Some(_) => Action::Repeat,
        }
    }
}

/// Cancels `token` on the first SIGINT or SIGTERM; folds repeats ([`Fold`]); exits
/// the process (130) on a second SIGINT after [`REPEAT_WINDOW`]. Must be called
/// inside a tokio runtime.
pub fn cancel_on_signals(token: CancellationToken) -> std::io::Result<()> {
    let mut term = signal(SignalKind::terminate())?;
    let mut int = signal(SignalKind::interrupt())?;
    tokio::spawn(async move {
        let mut fold = Fold::default();
        loop {
            let sig = tokio::select! {
                _ = term.recv() => StopSignal::Term,
                _ = int.recv() => StopSignal::Int,
            };
            let name = sig.name();
            match fold.on(sig, Instant::now()) {
                Action::Shutdown => {
                    tracing::info!(
                        "{name}: shutting down (repeats within {}s are the same request; Ctrl-C again after \
                         that exits at once)",
                        REPEAT_WINDOW.as_secs()
                    );
                    token.cancel();
                }
                Action::Repeat => tracing::info!("{name} again: already shutting down"),
                Action::ExitNow => {
                    tracing::warn!("{name} again: exiting now, without waiting for the shutdown");
                    std::process::exit(130);
                }
            }
        }
    });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn repeats_in_the_window_and_later_sigterms_are_one_request() {
        let t0 = Instant::now();
        let mut f = Fold::default();
        assert_eq!(f.on(StopSignal::Term, t0), Action::Shutdown);
        // `timeout`'s second SIGTERM, and a Ctrl-C at once after it.
        assert_eq!(f.on(StopSignal::Term, t0 + Duration::from_millis(1)), Action::Repeat);
        assert_eq!(f.on(StopSignal::Int, t0 + Duration::from_secs(2)), Action::Repeat);
        // SIGTERM never forces the exit; a second Ctrl-C after the window does.
        assert_eq!(f.on(StopSignal::Term, t0 + Duration::from_secs(60)), Action::Repeat);
        assert_eq!(f.on(StopSignal::Int, t0 + REPEAT_WINDOW), Action::ExitNow);
    }
}
