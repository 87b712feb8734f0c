//! `tracing` set-up shared by every subcommand: logs go to stderr so that stdout
//! stays machine-readable (`--json`), filtered by `RUST_LOG` or `-v`. Colours only
//! when stderr is a terminal, so logs redirected to a file (or read with `kubectl
//! logs`) carry no escape codes.

use std::io::IsTerminal;

use tracing_subscriber::EnvFilter;

pub fn init(verbose: u8) {
    let default = match verbose {
        0 => "info",
        1 => "debug",
        _ => "trace",
    };
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(default));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .try_init();
}
