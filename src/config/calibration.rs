//! `[calibration]`: the sensor and medium files, the white sheet and its
//! camera/light states, the photon-transfer exposure ladder.

use std::path::PathBuf;

use serde::Deserialize;

use super::{Base, FieldError};
use crate::calibrate::medium::Sheet;
use crate::hw::envelope::Envelope;
use crate::limits;

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawCalibration {
    sensor: Option<String>,
    medium: Option<String>,
    sheet: Option<RawSheet>,
    #[serde(default)]
    ptc_exposures_s: Vec<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSheet {
    center_m: [f64; 3],
    half_size_m: [f64; 2],
    albedo: f64,
    #[serde(default = "one_u")]
    frames_averaged: usize,
    states: Vec<RawState>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawState {
    camera_mm: [f64; 2],
    light_mm: [f64; 2],
}

fn one_u() -> usize {
    1
}

/// One white-sheet calibration state: carriage positions, mm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SheetState {
    pub camera_mm: [f64; 2],
    pub light_mm: [f64; 2],
}

/// The white sheet and where to look at it.
#[derive(Debug, Clone, PartialEq)]
pub struct SheetConfig {
    pub sheet: Sheet,
    pub states: Vec<SheetState>,
    pub frames_averaged: usize,
}

/// Calibration files and procedures.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationConfig {
    /// Sensor calibration (photon transfer), read and written.
    pub sensor: PathBuf,
    /// Medium calibration (white sheet), read and written.
    pub medium: PathBuf,
    pub sheet: Option<SheetConfig>,
    /// Exposure ladder of the photon transfer curve, s.
    pub ptc_exposures_s: Vec<f64>,
}

/// `[calibration]`: the sheet's states inside the plotter's envelope, the
/// files resolved against the rig file's folder.
impl TryFrom<(&RawCalibration, &Envelope, &Base)> for CalibrationConfig {
    type Error = FieldError;

    fn try_from(
        (cal, envelope, base): (&RawCalibration, &Envelope, &Base),
    ) -> Result<Self, FieldError> {
        let sheet = cal.sheet.as_ref().map(|s| sheet(s, envelope)).transpose()?;
        for (k, &t) in cal.ptc_exposures_s.iter().enumerate() {
            limits::positive(t, limits::EXPOSURE_MAX_S)
                .map_err(|m| FieldError::new(format!("calibration.ptc_exposures_s[{k}]"), m))?;
        }
        Ok(CalibrationConfig {
            sensor: base.resolve(cal.sensor.as_deref().unwrap_or("calibration/sensor.toml")),
            medium: base.resolve(cal.medium.as_deref().unwrap_or("calibration/medium.toml")),
            sheet,
            ptc_exposures_s: cal.ptc_exposures_s.clone(),
        })
    }
}

fn sheet(s: &RawSheet, envelope: &Envelope) -> Result<SheetConfig, FieldError> {
    if !(s.albedo > 0.0 && s.albedo <= 1.5) {
        return Err(FieldError::new(
            "calibration.sheet.albedo",
            format!("must be in (0, 1.5], got {}", s.albedo),
        ));
    }
    for v in s.half_size_m {
        limits::size_m(v).map_err(|m| FieldError::new("calibration.sheet.half_size_m", m))?;
    }
    limits::point_m(s.center_m).map_err(|m| FieldError::new("calibration.sheet.center_m", m))?;
    if s.frames_averaged > limits::FRAMES_AVERAGED_MAX {
        return Err(FieldError::new(
            "calibration.sheet.frames_averaged",
            format!(
                "must be at most {}, got {}",
                limits::FRAMES_AVERAGED_MAX,
                s.frames_averaged
            ),
        ));
    }
    if s.states.is_empty() {
        return Err(FieldError::new(
            "calibration.sheet.states",
            "list at least one camera/light state (several baselines condition the fit)",
        ));
    }
    let mut states = Vec::new();
    for (k, st) in s.states.iter().enumerate() {
        let t = crate::hw::Target::both(st.camera_mm, st.light_mm);
        envelope.check(&t).map_err(|err| {
            FieldError::new(format!("calibration.sheet.states[{k}]"), err.to_string())
        })?;
        states.push(SheetState {
            camera_mm: st.camera_mm,
            light_mm: st.light_mm,
        });
    }
    Ok(SheetConfig {
        sheet: Sheet {
            center_m: s.center_m,
            half_size_m: s.half_size_m,
            albedo: s.albedo,
        },
        states,
        frames_averaged: s.frames_averaged.max(1),
    })
}
