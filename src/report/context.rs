//! The run's context for the report: what ran, on which backends, with
//! which calibration files, and what went wrong along the way.

use super::run::{CalibrationNote, RunContext};
use crate::config::{CameraBackend, PlotterBackend, RigConfig};

/// The context of a scan (or a re-fusion of a recorded scan) on the rig
/// of `config`, with the warnings collected so far on this thread.
pub fn scan_context(config: &RigConfig) -> RunContext {
    let simulated = matches!(config.camera.backend, CameraBackend::Sim);
    let mut c = RunContext::new(simulated);
    c.rig = Some(config.path.display().to_string());
    c.backends.push(match &config.plotter.backend {
        PlotterBackend::Sim { time_scale } => format!(
            "plotter: simulated (the firmware emulator behind a pseudo-terminal, {time_scale} emulated s per s)"
        ),
        PlotterBackend::Grbl { ports, baud } => {
            format!("plotter: grbl (real boards) on {} at {baud} baud", ports.join(", "))
        }
    });
    c.backends.push(match &config.camera.backend {
        CameraBackend::Sim => "camera: simulated (frames rendered from the scene)".to_string(),
        CameraBackend::V4l2 { device, .. } => format!("camera: v4l2 (real camera) {device}"),
    });
    let missing = if config.sim.is_some() {
        "not found: the simulated truth was used instead"
    } else {
        "not found"
    };
    c.calibration.push(CalibrationNote::read(
        "medium",
        &config.calibration.medium,
        missing,
    ));
    c.calibration.push(CalibrationNote::read(
        "sensor",
        &config.calibration.sensor,
        missing,
    ));
    c.warnings = crate::warnings::so_far();
    c
}
