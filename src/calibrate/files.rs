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
    /// Raw value of a pixel that received no light, DN: subtracted from
    /// frames in DN that come without a dark frame. Default 0.
    #[serde(default)]
    pub black_level_dn: f64,
}

/// The medium numbers of `medium.toml`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MediumValues {
    pub medium: Medium,
    /// Source intensity C0 at the calibrated exposure and duty, e- m^2/sr.
    pub c0: f64,
    /// Exposure time at which `c0` holds, s (`None` in files written before
    /// it was recorded).
    pub exposure_s: Option<f64>,
    /// The LED cone's fitted half-angle, rad, if the calibration fitted it.
    pub cone_half_angle_rad: Option<f64>,
    /// The fit's relative model error (`[fit] model_rel_error`), if the
    /// file has one.
    pub model_rel_error: Option<f64>,
    /// The image model the medium was fitted with (`[inputs] model`:
    /// `single` or `multiple`), if the file says.
    pub fitted_with: Option<crate::render::multiple::ImageModelKind>,
}

#[derive(Deserialize)]
struct SensorFile {
    sensor: SensorValues,
}

#[derive(Deserialize)]
struct MediumFile {
    medium: MediumBody,
    cone: Option<ConeBody>,
    fit: Option<FitBody>,
    inputs: Option<InputsBody>,
}

#[derive(Deserialize)]
struct FitBody {
    model_rel_error: Option<f64>,
}

#[derive(Deserialize)]
struct InputsBody {
    model: Option<String>,
}

#[derive(Deserialize)]
struct MediumBody {
    beta_per_m: f64,
    g: f64,
    omega: f64,
    c0: f64,
    exposure_s: Option<f64>,
}

#[derive(Deserialize)]
struct ConeBody {
    half_angle_deg: f64,
}

fn read<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Option<T>, CalibrationError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(source) => {
            return Err(CalibrationError::Read {
                path: path.to_path_buf(),
                source,
            })
        }
    };
    parse_toml(&text, path).map(Some)
}

fn parse_toml<T: serde::de::DeserializeOwned>(
    text: &str,
    path: &Path,
) -> Result<T, CalibrationError> {
    toml::from_str(text).map_err(|source| CalibrationError::Toml {
        path: path.to_path_buf(),
        source: Box::new(source),
    })
}

/// `sensor.toml`, or `None` if there is no such file.
pub fn read_sensor_file(path: &Path) -> Result<Option<SensorValues>, CalibrationError> {
    let Some(f) = read::<SensorFile>(path)? else {
        return Ok(None);
    };
    check_sensor(f, path).map(Some)
}

/// The text of a `sensor.toml` (`path` names it in errors), checked.
pub fn parse_sensor_file(text: &str, path: &Path) -> Result<SensorValues, CalibrationError> {
    check_sensor(parse_toml(text, path)?, path)
}

fn check_sensor(f: SensorFile, path: &Path) -> Result<SensorValues, CalibrationError> {
    let s = f.sensor;
    use crate::limits::{positive, within, FULL_WELL_MAX_E, GAIN_MAX_E_PER_DN, READ_NOISE_MAX_E};
    let checks = [
        (
            "gain_e_per_dn",
            positive(s.gain_e_per_dn, GAIN_MAX_E_PER_DN),
        ),
        (
            "read_noise_e",
            within(s.read_noise_e, 0.0, READ_NOISE_MAX_E),
        ),
        ("full_well_e", positive(s.full_well_e, FULL_WELL_MAX_E)),
        (
            "black_level_dn",
            within(s.black_level_dn, -1000.0, 65_535.0),
        ),
    ];
    for (name, r) in checks {
        r.map_err(|m| CalibrationError::Value {
            path: path.to_path_buf(),
            field: format!("sensor.{name}"),
            message: format!(
                "{m}; calibrate the sensor again (`nbuv calibrate sensor`) or correct the value"
            ),
        })?;
    }
    Ok(s)
}

/// `medium.toml`, or `None` if there is no such file.
pub fn read_medium_file(path: &Path) -> Result<Option<MediumValues>, CalibrationError> {
    let Some(f) = read::<MediumFile>(path)? else {
        return Ok(None);
    };
    check_medium(f, path).map(Some)
}

/// The text of a `medium.toml` (`path` names it in errors), checked.
pub fn parse_medium_file(text: &str, path: &Path) -> Result<MediumValues, CalibrationError> {
    check_medium(parse_toml(text, path)?, path)
}

fn check_medium(f: MediumFile, path: &Path) -> Result<MediumValues, CalibrationError> {
    let m = f.medium;
    let medium = Medium {
        beta_per_m: m.beta_per_m,
        g: m.g,
        omega: m.omega,
    };
    let unusable = |field: &str, what: String| CalibrationError::Value {
        path: path.to_path_buf(),
        field: field.to_string(),
        message: format!(
            "{what}: this medium file cannot be used; calibrate the medium again \
             (`nbuv calibrate medium`, which keeps omega in [0, 1]) or correct the value"
        ),
    };
    medium.validate().map_err(|m| unusable("[medium]", m))?;
    crate::limits::positive(m.c0, crate::limits::C0_MAX)
        .map_err(|e| unusable("medium.c0", format!("{e} e- m^2/sr")))?;
    if let Some(t) = m.exposure_s {
        crate::limits::positive(t, crate::limits::EXPOSURE_MAX_S)
            .map_err(|e| unusable("medium.exposure_s", e))?;
    }
    let cone_half_angle_rad = match f.cone {
        None => None,
        Some(c) if c.half_angle_deg > 0.0 && c.half_angle_deg < 90.0 => {
            Some(c.half_angle_deg.to_radians())
        }
        Some(c) => {
            return Err(unusable(
                "cone.half_angle_deg",
                format!("must be in (0, 90), got {}", c.half_angle_deg),
            ))
        }
    };
    let model_rel_error = f.fit.and_then(|f| f.model_rel_error);
    let fitted_with = match f.inputs.and_then(|i| i.model) {
        None => None,
        Some(name) => Some(
            name.parse()
                .map_err(|e: String| unusable("inputs.model", e))?,
        ),
    };
    if let Some(e) = model_rel_error {
        if !(e.is_finite() && (0.0..1.0).contains(&e)) {
            return Err(unusable(
                "fit.model_rel_error",
                format!("must be in [0, 1), got {e}"),
            ));
        }
    }
    Ok(MediumValues {
        medium,
        c0: m.c0,
        exposure_s: m.exposure_s,
        cone_half_angle_rad,
        model_rel_error,
        fitted_with,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_out_of_range_medium_file_says_to_calibrate_again() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("medium.toml");
        std::fs::write(
            &p,
            "[medium]\nbeta_per_m = 5.0\ng = 0.6\nomega = 25053.0\nc0 = 5000.0\n",
        )
        .unwrap();
        let e = read_medium_file(&p).unwrap_err().to_string();
        assert!(e.contains("medium.toml") && e.contains("omega"), "{e}");
        assert!(e.contains("nbuv calibrate medium"), "{e}");
        assert!(!e.contains("resume"), "{e}");
        std::fs::write(
            &p,
            "[medium]\nbeta_per_m = 5.0\ng = 0.6\nomega = 0.9\nc0 = 5000.0\nexposure_s = 0.05\n\
             [cone]\nhalf_angle_deg = 30.0\n",
        )
        .unwrap();
        let m = read_medium_file(&p).unwrap().unwrap();
        assert_eq!(m.medium.omega, 0.9);
        assert_eq!(m.exposure_s, Some(0.05));
        assert!((m.cone_half_angle_rad.unwrap() - 30f64.to_radians()).abs() < 1e-15);
    }
}
