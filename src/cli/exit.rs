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
            ScanError::Config(_) => CONFIG,
            ScanError::Io(_) | ScanError::Journal(_) => RUN_DIRECTORY,
            ScanError::Compute(_) => COMPUTE,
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
