//! Logs: `tracing` events go to stderr (warnings and errors by default;
//! `--verbose` adds info, `-vv` debug; `RUST_LOG` overrides, e.g.
//! `RUST_LOG=nbuv=debug`) and, once a run names its directory
//! ([`log_to`]), to `RUN/nbuv.log` with time stamps at info level or
//! more (debug with `-vv`, or as `RUST_LOG` says).

use std::fs::File;
use std::io::Write;
use std::path::Path;
use std::sync::{Mutex, OnceLock};

use tracing_subscriber::fmt::MakeWriter;
use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{EnvFilter, Layer};

/// The run's log file, once a run has named it.
fn run_log() -> &'static Mutex<Option<File>> {
    static LOG: OnceLock<Mutex<Option<File>>> = OnceLock::new();
    LOG.get_or_init(|| Mutex::new(None))
}

/// Writes to the run's log file if there is one, else nowhere.
#[derive(Clone, Copy)]
struct RunLogWriter;

impl Write for RunLogWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let mut g = run_log().lock().unwrap_or_else(|p| p.into_inner());
        match g.as_mut() {
            Some(f) => f.write(buf),
            None => Ok(buf.len()),
        }
    }
    fn flush(&mut self) -> std::io::Result<()> {
        let mut g = run_log().lock().unwrap_or_else(|p| p.into_inner());
        g.as_mut().map_or(Ok(()), |f| f.flush())
    }
}

impl<'a> MakeWriter<'a> for RunLogWriter {
    type Writer = RunLogWriter;
    fn make_writer(&'a self) -> Self::Writer {
        *self
    }
}

/// Install the subscriber (once; later calls do nothing). `verbose`: 0
/// warnings, 1 info, 2 or more debug.
pub fn init(verbose: u8) {
    let level = match verbose {
        0 => "warn",
        1 => "info",
        _ => "debug",
    };
    let file_level = if verbose >= 2 { "debug" } else { "info" };
    let env = std::env::var("RUST_LOG").ok().filter(|s| !s.is_empty());
    let filter = |default: &str| match &env {
        Some(s) => EnvFilter::try_new(s).unwrap_or_else(|_| EnvFilter::new(default)),
        None => EnvFilter::new(default),
    };
    let stderr = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .without_time()
        .with_target(false)
        .with_filter(filter(level));
    let file = tracing_subscriber::fmt::layer()
        .with_writer(RunLogWriter)
        .with_ansi(false)
        .with_target(true)
        .with_filter(filter(file_level));
    let _ = tracing_subscriber::registry()
        .with(stderr)
        .with(file)
        .try_init();
}

/// From now on, also log to `path` (appended: a resumed run keeps the
/// log of its first part). Logs the version and the command line.
pub fn log_to(path: &Path) -> std::io::Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)?;
    *run_log().lock().unwrap_or_else(|p| p.into_inner()) = Some(f);
    let args: Vec<String> = std::env::args().collect();
    tracing::info!(
        version = %crate::report::run::version_string(),
        "run log {}: {}",
        path.display(),
        args.join(" ")
    );
    Ok(())
}
