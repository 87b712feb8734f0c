//! A child's log file: when its [`ChildSpec`](crate::child::ChildSpec) names one, the
//! child's stdout and stderr go through pipes, and a copy task per stream writes
//! every chunk both to the supervisor's own stdout / stderr (what an operator or a
//! test sees stays as without a log file) and, appended, to the file, so the file
//! of a restarted child holds every start in turn.

use std::fs::{File, OpenOptions};
use std::io;
use std::path::Path;
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::process::Child;
use tokio::task::JoinHandle;

/// How long the copy tasks may take to drain after the child exited: a grandchild
/// that inherited the pipes could keep them open for ever.
const DRAIN: Duration = Duration::from_secs(2);

/// Opens (creating it and its folder) the log file for appending; the error names it.
pub(crate) fn open(path: &Path) -> io::Result<File> {
    let named = |e: io::Error| io::Error::new(e.kind(), format!("log file {}: {e}", path.display()));
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(named)?;
    }
    OpenOptions::new().create(true).append(true).open(path).map_err(named)
}

/// The copy tasks of one started child.
pub(crate) struct Tee {
    tasks: Vec<JoinHandle<()>>,
}

impl Tee {
    /// Takes the child's piped stdout and stderr and starts copying them.
    pub(crate) fn attach(child: &mut Child, file: File, name: &str) -> io::Result<Tee> {
        let mut tasks = Vec::with_capacity(2);
        if let Some(out) = child.stdout.take() {
            let file = tokio::fs::File::from_std(file.try_clone()?);
            tasks.push(tokio::spawn(copy(out, tokio::io::stdout(), file, name.to_owned())));
        }
        if let Some(err) = child.stderr.take() {
            let file = tokio::fs::File::from_std(file);
            tasks.push(tokio::spawn(copy(err, tokio::io::stderr(), file, name.to_owned())));
        }
        Ok(Tee { tasks })
    }

    /// Waits (bounded by [`DRAIN`]) until the child's output is copied to the end.
    pub(crate) async fn finish(self) {
        for mut task in self.tasks {
            if tokio::time::timeout(DRAIN, &mut task).await.is_err() {
                task.abort();
            }
        }
    }
}

/// Copies `from` to `console` and `file` until end of stream. A failing destination
/// is dropped (with one warning for the file) and the other one kept.
async fn copy(
    mut from: impl AsyncRead + Unpin,
    mut console: impl AsyncWrite + Unpin,
    mut file: tokio::fs::File,
    name: String,
) {
    let mut buf = vec![0u8; 8192];
    let (mut to_console, mut to_file) = (true, true);
    loop {
        let n = match from.read(&mut buf).await {
            Ok(0) | Err(_) => break,
            Ok(n) => n,
        };
        if to_console && (console.write_all(&buf[..n]).await.is_err() || console.flush().await.is_err()) {
            to_console = false;
        }
        if to_file && let Err(e) = file.write_all(&buf[..n]).await {
            tracing::warn!(child = %name, "writing the child's log file: {e}; it is no longer copied there");
            to_file = false;
        }
    }
    let _ = file.flush().await;
}
