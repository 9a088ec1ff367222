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

#[cfg(test)]
mod tests {
    use super::*;

    fn rig() -> RigConfig {
        RigConfig::load(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("rig.toml"))
            .expect("rig.toml")
    }

    #[test]
    fn a_real_rig_run_says_it_is_not_simulated() {
        let mut config = rig();
        config.plotter.backend = PlotterBackend::Grbl {
            ports: vec!["/dev/ttyUSB0".into()],
            baud: 115_200,
        };
        config.camera.backend = CameraBackend::V4l2 {
            device: "/dev/video0".into(),
            pixel_format: None,
        };
        let _w = crate::warnings::collect();
        crate::warnings::warn("a warning of this run");
        let c = scan_context(&config);
        assert!(!c.simulated);
        let html = crate::report::run::context_html(&c);
        assert!(html.contains("REAL: not simulated"), "{html}");
        assert!(!html.contains("SIMULATED"), "{html}");
        assert!(
            html.contains("plotter: grbl (real boards) on /dev/ttyUSB0"),
            "{html}"
        );
        assert!(
            html.contains("camera: v4l2 (real camera) /dev/video0"),
            "{html}"
        );
        assert!(html.contains("a warning of this run"), "{html}");
    }

    #[test]
    fn the_simulated_rig_says_so() {
        let c = scan_context(&rig());
        assert!(c.simulated);
        let html = crate::report::run::context_html(&c);
        assert!(html.contains("SIMULATED"), "{html}");
        assert!(html.contains("calibration: medium"), "{html}");
    }

    #[test]
    fn a_calibration_note_gives_the_date_and_fit_quality_of_the_file() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("medium.toml");
        std::fs::write(
            &p,
            "[medium]\nbeta_per_m = 0.5\n[fit]\nreduced_chi2 = 1.05\nresidual_rms_relative = 0.012\nwarnings = [\"g at its bound\"]\n[inputs]\ndate = \"2026-12-01T10:00:00Z\"\n",
        )
        .unwrap();
        let n = CalibrationNote::read("medium", &p, "missing");
        assert_eq!(n.date, "2026-12-01T10:00:00Z");
        assert_eq!(
            n.quality,
            "reduced chi^2 1.05; RMS residual 1.20 %; fit warning: g at its bound"
        );
        let gone = CalibrationNote::read("medium", &d.path().join("none.toml"), "missing");
        assert_eq!(
            (gone.date.as_str(), gone.quality.as_str()),
            ("-", "missing")
        );
    }
}
