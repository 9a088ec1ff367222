//! Logs: `tracing` events go to stderr (warnings and errors by default;
//! `--verbose` adds info, `-vv` debug; `RUST_LOG` overrides, e.g.
//! `RUST_LOG=nbuv=debug`) and, once a run names its directory
//! ([`log_to`]), to files there, each line time-stamped (UTC):
//!
//! - `nbuv.log`: info and above (debug with `-vv`, or as `RUST_LOG` says);
//! - `serial.log`: the transcript of the serial link, every line sent
//!   (`> `) and received (`< `) with its port
//!   ([`crate::hw::grbl::TRANSCRIPT_TARGET`]);
//! - `captures.log`: every camera capture (exposure, gain, frames
//!   averaged, saturated fraction, file) ([`CAPTURE_TARGET`]).

use std::fs::File;
use std::io::Write;
use std::path::Path;
use std::sync::{Mutex, OnceLock};

use tracing::Level;
use tracing_subscriber::filter::Targets;
use tracing_subscriber::fmt::MakeWriter;
use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{EnvFilter, Layer, Registry};

/// `tracing` target of the camera-capture transcript.
pub const CAPTURE_TARGET: &str = "nbuv_capture";

/// The run's log files (`nbuv.log`, `serial.log`, `captures.log`), once a
/// run has named its directory.
fn run_log(which: usize) -> &'static Mutex<Option<File>> {
    static LOG: OnceLock<[Mutex<Option<File>>; 3]> = OnceLock::new();
    &LOG.get_or_init(|| [Mutex::new(None), Mutex::new(None), Mutex::new(None)])[which]
}

const FILES: [&str; 3] = ["nbuv.log", "serial.log", "captures.log"];

/// Writes to one of the run's log files if there is one, else nowhere.
#[derive(Clone, Copy)]
struct RunLogWriter(usize);

impl Write for RunLogWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let mut g = run_log(self.0).lock().unwrap_or_else(|p| p.into_inner());
        match g.as_mut() {
            Some(f) => f.write(buf),
            None => Ok(buf.len()),
        }
    }
    fn flush(&mut self) -> std::io::Result<()> {
        let mut g = run_log(self.0).lock().unwrap_or_else(|p| p.into_inner());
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
        .with_filter(filter(level))
        .boxed();
    let file = tracing_subscriber::fmt::layer()
        .with_writer(RunLogWriter(0))
        .with_ansi(false)
        .with_target(true)
        .with_filter(filter(file_level))
        .boxed();
    let transcript = |which: usize, target: &'static str| {
        tracing_subscriber::fmt::layer()
            .with_writer(RunLogWriter(which))
            .with_ansi(false)
            .with_target(false)
            .with_level(false)
            .with_filter(Targets::new().with_target(target, Level::TRACE))
            .boxed()
    };
    let layers: Vec<Box<dyn Layer<Registry> + Send + Sync>> = vec![
        stderr,
        file,
        transcript(1, crate::hw::grbl::TRANSCRIPT_TARGET),
        transcript(2, CAPTURE_TARGET),
    ];
    let _ = tracing_subscriber::registry().with(layers).try_init();
}

/// From now on, also log to `dir/nbuv.log`, `dir/serial.log` and
/// `dir/captures.log` (appended: a resumed run keeps the logs of its
/// first part). Logs the version and the command line.
pub fn log_to(dir: &Path) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    for (which, name) in FILES.iter().enumerate() {
        let f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(dir.join(name))?;
        *run_log(which).lock().unwrap_or_else(|p| p.into_inner()) = Some(f);
    }
    let args: Vec<String> = std::env::args().collect();
    tracing::info!(
        version = %crate::report::run::version_string(),
        "run log {}: {}",
        dir.join(FILES[0]).display(),
        args.join(" ")
    );
    Ok(())
}
