//! Ctrl-C and SIGTERM as a [`CancellationToken`]: the one shutdown signal every
//! long-running subcommand (`up`, the roles) passes down to its tasks. A second
//! signal while shutting down exits at once (status 130), for an impatient operator.

use tokio::signal::unix::{SignalKind, signal};
use tokio_util::sync::CancellationToken;

/// Cancels `token` on the first SIGINT or SIGTERM; exits the process on the second.
/// Must be called inside a tokio runtime.
pub fn cancel_on_signals(token: CancellationToken) -> std::io::Result<()> {
    let mut term = signal(SignalKind::terminate())?;
    let mut int = signal(SignalKind::interrupt())?;
    tokio::spawn(async move {
        for round in 0..2 {
            let name = tokio::select! {
                _ = term.recv() => "SIGTERM",
                _ = int.recv() => "SIGINT",
            };
            if round == 0 {
                tracing::info!("{name}: shutting down (send it again to exit at once)");
                token.cancel();
            } else {
                tracing::warn!("{name} again: exiting now");
                std::process::exit(130);
            }
        }
    });
    Ok(())
}
