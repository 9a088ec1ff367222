//! Reading the calibration files `nbuv calibrate` writes
//! (`calibration/sensor.toml`, `calibration/medium.toml`).

use std::path::Path;

use serde::Deserialize;

use super::CalibrationError;
use crate::optics::Medium;

/// The sensor numbers of `sensor.toml`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
pub struct SensorValues {
    /// Conversion gain K, e- per DN.
    pub gain_e_per_dn: f64,
    /// Read noise, e- RMS.
    pub read_noise_e: f64,
    /// Full-well capacity, e-.
    pub full_well_e: f64,
}

/// The medium numbers of `medium.toml`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MediumValues {
    pub medium: Medium,
    /// Source intensity C0 at the calibrated exposure and duty, e- m^2/sr.
    pub c0: f64,
}

#[derive(Deserialize)]
struct SensorFile {
    sensor: SensorValues,
}

#[derive(Deserialize)]
struct MediumFile {
    medium: MediumBody,
}

#[derive(Deserialize)]
struct MediumBody {
    beta_per_m: f64,
    g: f64,
    omega: f64,
    c0: f64,
}

fn read<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Option<T>, CalibrationError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => {
            return Err(CalibrationError::Input(format!(
                "{}: cannot read: {e}",
                path.display()
            )))
        }
    };
    toml::from_str(&text)
        .map(Some)
        .map_err(|e| CalibrationError::Input(format!("{}: {e}", path.display())))
}

/// `sensor.toml`, or `None` if there is no such file.
pub fn read_sensor_file(path: &Path) -> Result<Option<SensorValues>, CalibrationError> {
    let Some(f) = read::<SensorFile>(path)? else {
        return Ok(None);
    };
    let s = f.sensor;
    if !(s.gain_e_per_dn > 0.0 && s.read_noise_e >= 0.0 && s.full_well_e > 0.0) {
        return Err(CalibrationError::Input(format!(
            "{}: gain, read noise and full well must be positive",
            path.display()
        )));
    }
    Ok(Some(s))
}

/// `medium.toml`, or `None` if there is no such file.
pub fn read_medium_file(path: &Path) -> Result<Option<MediumValues>, CalibrationError> {
    let Some(f) = read::<MediumFile>(path)? else {
        return Ok(None);
    };
    let m = f.medium;
    let medium = Medium {
        beta_per_m: m.beta_per_m,
        g: m.g,
        omega: m.omega,
    };
    medium
        .validate()
        .map_err(|e| CalibrationError::Input(format!("{}: {e}", path.display())))?;
    if !(m.c0.is_finite() && m.c0 > 0.0) {
        return Err(CalibrationError::Input(format!(
            "{}: c0 must be > 0, got {}",
            path.display(),
            m.c0
        )));
    }
    Ok(Some(MediumValues { medium, c0: m.c0 }))
}
