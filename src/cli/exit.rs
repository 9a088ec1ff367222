//! The process exit code of a failed command, one map for every command:
//! the first error in the chain that says what kind of failure it is.
//!
//! 1 other, 2 configuration or input file, 3 hardware fault, 4 run
//! directory (and its journal), 5 computation, 6 no result (nothing seen,
//! or a figure that is not finite), 130 interrupted (Ctrl-C).

use crate::frames::FuseFramesError;
use crate::hw::{ErrorKind, HwError};
use crate::scan::ScanError;

/// Exit code: configuration or input file.
pub const CONFIG: u8 = 2;
/// Exit code: the rig failed.
pub const HARDWARE: u8 = 3;
/// Exit code: run directory or journal.
pub const RUN_DIRECTORY: u8 = 4;
/// Exit code: a computation failed.
pub const COMPUTE: u8 = 5;
/// Exit code: no result to report.
pub const NO_RESULT: u8 = 6;
/// Exit code: Ctrl-C.
pub const INTERRUPTED: u8 = 130;

/// A command finished but has nothing it could honestly report (a frame
/// or a figure that is not finite, nothing seen): exit 6.
#[derive(Debug, thiserror::Error)]
#[error("no result: {0}")]
pub struct NoResult(pub String);

/// What the binary prints for `e`: the error and the chain of errors
/// underneath, joined by `": "`; a cause whose text (or, for a report of
/// several lines like a TOML error's, whose last line) its caller's message
/// already holds is not repeated.
pub fn message(e: &anyhow::Error) -> String {
    let mut s = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        let last = text.trim_end().lines().last().unwrap_or("").trim();
        if text.is_empty() || s.contains(&text) || (!last.is_empty() && s.contains(last)) {
            continue;
        }
        if !s.is_empty() {
            s.push_str(": ");
        }
        s.push_str(&text);
    }
    s
}

/// The exit code for `e` (1 when nothing in its chain is known).
pub fn exit_code(e: &anyhow::Error) -> u8 {
    e.chain().find_map(code_of).unwrap_or(1)
}

/// [`exit_code`] of a library error and its chain of sources.
pub fn exit_code_of(e: &(dyn std::error::Error + 'static)) -> u8 {
    std::iter::successors(Some(e), |e| e.source())
        .find_map(code_of)
        .unwrap_or(1)
}

/// A rig error: interrupted, a configuration refused, or a fault.
fn hardware_code(h: &HwError) -> u8 {
    match h.kind() {
        ErrorKind::Interrupted => INTERRUPTED,
        ErrorKind::Config => CONFIG,
        _ => HARDWARE,
    }
}

fn code_of(e: &(dyn std::error::Error + 'static)) -> Option<u8> {
    if let Some(s) = e.downcast_ref::<ScanError>() {
        return Some(match s {
            ScanError::Hardware(h) => hardware_code(h),
            ScanError::Config { .. } => CONFIG,
            ScanError::Io { .. } | ScanError::Journal(_) => RUN_DIRECTORY,
            ScanError::Compute { .. } => COMPUTE,
            ScanError::NoResult(_) => NO_RESULT,
        });
    }
    if let Some(h) = e.downcast_ref::<HwError>() {
        return Some(hardware_code(h));
    }
    if let Some(f) = e.downcast_ref::<FuseFramesError>() {
        return Some(match f {
            FuseFramesError::NoResult(_) => NO_RESULT,
            FuseFramesError::Io { .. } => RUN_DIRECTORY,
            FuseFramesError::Fuse(_) => COMPUTE,
            _ => CONFIG,
        });
    }
    if e.downcast_ref::<NoResult>().is_some() {
        return Some(NO_RESULT);
    }
    if e.downcast_ref::<crate::config::ConfigError>().is_some()
        || e.downcast_ref::<crate::scene_file::SceneFileError>()
            .is_some()
    {
        return Some(CONFIG);
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_message_holds_every_cause_once_and_the_code_comes_from_the_chain() {
        let io = std::io::Error::new(std::io::ErrorKind::BrokenPipe, "gone");
        let hw = HwError::from(io).context("/dev/ttyUSB0");
        let e = anyhow::Error::from(ScanError::Hardware(hw));
        assert_eq!(message(&e), "rig: disconnected: /dev/ttyUSB0: gone");
        assert_eq!(
            format!("{:#}", e),
            "rig: disconnected: /dev/ttyUSB0: gone: disconnected: /dev/ttyUSB0: gone: gone"
        );
        assert_eq!(exit_code(&e), HARDWARE);
        // a message that already quotes its source prints it once
        #[derive(Debug, thiserror::Error)]
        #[error("run.json: {0}")]
        struct Quoting(#[source] std::io::Error);
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "missing");
        let e = anyhow::Error::from(Quoting(io)).context("resume");
        assert_eq!(message(&e), "resume: run.json: missing");
        let e = anyhow::Error::from(ScanError::config_from(
            "rig configuration",
            HwError::config("bad $100"),
        ));
        assert_eq!(exit_code(&e), CONFIG);
        assert_eq!(
            message(&e),
            "rig configuration: configuration error: bad $100"
        );
    }
}
