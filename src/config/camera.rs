//! `[camera]` and `[light]`: the backend, the intrinsics (a file or a field
//! of view), exposure and gain; the LED's duty and its controller.

use std::path::Path;

use serde::Deserialize;

use super::{named, Base, FieldError, Wiring};
use crate::geometry::Intrinsics;
use crate::limits;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawCamera {
    #[serde(deserialize_with = "named")]
    backend: CameraKind,
    device: Option<String>,
    pixel_format: Option<String>,
    intrinsics: Option<String>,
    width: Option<u32>,
    height: Option<u32>,
    hfov_deg: Option<f64>,
    pub(super) exposure_s: f64,
    #[serde(default = "one")]
    gain: f64,
    #[serde(default = "one_u")]
    frames_averaged: usize,
    #[serde(default = "default_stale")]
    drop_stale_frames: usize,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawLight {
    #[serde(default = "one")]
    duty: f64,
    s_max: Option<f64>,
    #[serde(default)]
    controller: usize,
}

fn one() -> f64 {
    1.0
}
fn one_u() -> usize {
    1
}
fn default_stale() -> usize {
    2
}

/// `camera.backend` as written: which [`CameraBackend`] it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum CameraKind {
    Sim,
    V4l2,
}

impl std::str::FromStr for CameraKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "sim" => Ok(CameraKind::Sim),
            "v4l2" => Ok(CameraKind::V4l2),
            other => Err(format!(
                "unknown backend {other:?}: use \"sim\" or \"v4l2\""
            )),
        }
    }
}

/// Which camera captures frames.
#[derive(Debug, Clone, PartialEq)]
pub enum CameraBackend {
    /// Renders the scene at the reported carriage positions.
    Sim,
    /// A V4L2 device (cargo feature `v4l2`).
    V4l2 {
        device: String,
        pixel_format: Option<String>,
    },
}

/// The camera.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraConfig {
    pub backend: CameraBackend,
    pub intrinsics: Intrinsics,
    /// Exposure time, s.
    pub exposure_s: f64,
    /// Analogue gain (1 = the sensor's base gain).
    pub gain: f64,
    /// Frames averaged per capture.
    pub frames_averaged: usize,
    /// Frames dropped after a move (stale buffers).
    pub drop_stale_frames: usize,
}

/// The LED.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightConfig {
    /// Duty used for captures, 0..=1.
    pub duty: f64,
    /// `S` value of full duty (`None`: the controller's `$30`).
    pub s_max: Option<f64>,
    /// Controller whose PWM drives the LED.
    pub controller: usize,
}

/// `[camera]`; an intrinsics file resolves against the rig file's folder.
impl TryFrom<(&RawCamera, &Base)> for CameraConfig {
    type Error = FieldError;

    fn try_from((c, base): (&RawCamera, &Base)) -> Result<Self, FieldError> {
        let intrinsics = intrinsics(c, base)?;
        let backend = match c.backend {
            CameraKind::Sim => CameraBackend::Sim,
            CameraKind::V4l2 => CameraBackend::V4l2 {
                device: c.device.clone().ok_or_else(|| {
                    FieldError::new(
                        "camera.device",
                        "the v4l2 backend needs a device, e.g. \"/dev/video0\"",
                    )
                })?,
                pixel_format: c.pixel_format.clone(),
            },
        };
        if !(1..=limits::FRAMES_AVERAGED_MAX).contains(&c.frames_averaged) {
            return Err(FieldError::new(
                "camera.frames_averaged",
                format!(
                    "must be 1 to {}, got {}",
                    limits::FRAMES_AVERAGED_MAX,
                    c.frames_averaged
                ),
            ));
        }
        Ok(CameraConfig {
            backend,
            intrinsics,
            exposure_s: limits::positive(c.exposure_s, limits::EXPOSURE_MAX_S)
                .map_err(|m| FieldError::new("camera.exposure_s", m))?,
            gain: limits::positive(c.gain, 1.0e6).map_err(|m| FieldError::new("camera.gain", m))?,
            frames_averaged: c.frames_averaged,
            drop_stale_frames: c.drop_stale_frames,
        })
    }
}

/// From the intrinsics file, or from width, height and field of view.
fn intrinsics(c: &RawCamera, base: &Base) -> Result<Intrinsics, FieldError> {
    let k = match (&c.intrinsics, c.width, c.height, c.hfov_deg) {
        (Some(file), ..) => {
            let f = base.resolve(file);
            let k = load_intrinsics_any(&f)
                .map_err(|e| FieldError::new("camera.intrinsics", e.to_string()))?;
            k.validate().map_err(|m| {
                FieldError::new("camera.intrinsics", format!("{}: {m}", f.display()))
            })?;
            k
        }
        (None, Some(w), Some(h), Some(fov)) => {
            if !(fov > 1.0 && fov < 179.0) {
                return Err(FieldError::new(
                    "camera.hfov_deg",
                    format!("must be in (1, 179), got {fov}"),
                ));
            }
            Intrinsics::from_hfov(w, h, fov.to_radians())
        }
        _ => {
            return Err(FieldError::new(
                "camera",
                "give either `intrinsics` (an OpenCV or ROS YAML file) or `width`, `height` and `hfov_deg`",
            ))
        }
    };
    k.validate()
        .map_err(|m| FieldError::new("camera.intrinsics", m))?;
    Ok(k)
}

/// `[light]`: the controller must be one of the wiring's boards.
impl TryFrom<(&RawLight, Wiring)> for LightConfig {
    type Error = FieldError;

    fn try_from((l, wiring): (&RawLight, Wiring)) -> Result<Self, FieldError> {
        if !(l.duty.is_finite() && l.duty > 0.0 && l.duty <= 1.0) {
            return Err(FieldError::new(
                "light.duty",
                format!("must be in (0, 1], got {}", l.duty),
            ));
        }
        let n_boards = wiring.boards();
        if l.controller >= n_boards {
            return Err(FieldError::new(
                "light.controller",
                format!(
                    "controller {} does not exist ({n_boards} board(s))",
                    l.controller
                ),
            ));
        }
        if let Some(s) = l.s_max {
            limits::positive(s, 1.0e6).map_err(|m| FieldError::new("light.s_max", m))?;
        }
        Ok(LightConfig {
            duty: l.duty,
            s_max: l.s_max,
            controller: l.controller,
        })
    }
}

/// Why an intrinsics file could not be loaded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum IntrinsicsFileError {
    #[error("{}: cannot read: {source}", .path.display())]
    Read {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Not the `[intrinsics]` TOML `nbuv calibrate intrinsics` writes (the
    /// source gives the line, the column and the key).
    #[error("{}: {source}", .path.display())]
    Toml {
        path: std::path::PathBuf,
        #[source]
        source: toml::de::Error,
    },
    /// An OpenCV or ROS YAML file that cannot be used (the error names the
    /// file and the field).
    #[error(transparent)]
    Camera(#[from] crate::geometry::CameraFileError),
}

/// Intrinsics from `calibration/intrinsics.toml` (written by `nbuv
/// calibrate intrinsics`) or an OpenCV / ROS YAML file.
pub fn load_intrinsics_any(path: &Path) -> Result<Intrinsics, IntrinsicsFileError> {
    if path.extension().is_some_and(|e| e == "toml") {
        let text = std::fs::read_to_string(path).map_err(|source| IntrinsicsFileError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        #[derive(Deserialize)]
        struct File {
            intrinsics: Intrinsics,
        }
        toml::from_str::<File>(&text)
            .map(|f| f.intrinsics)
            .map_err(|source| IntrinsicsFileError::Toml {
                path: path.to_path_buf(),
                source,
            })
    } else {
        Ok(crate::geometry::load_intrinsics(path)?)
    }
}
