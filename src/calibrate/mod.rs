//! Calibration: the medium (beta, g, C0) fitted in situ on a white sheet,
//! the sensor's photon transfer curve, and the LED's cone half-angle.
//!
//! Everything here is pure computation on frames already captured: the
//! commands in `cli` move the rig and capture, then call these fits.

pub mod cone;
pub mod files;
pub mod linalg;
pub mod medium;
pub mod ptc;

use serde::{Deserialize, Serialize};

/// A fitted value with its standard error (same unit as the value).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Estimate {
    pub value: f64,
    /// One standard error.
    pub std_error: f64,
}

impl Estimate {
    pub fn new(value: f64, std_error: f64) -> Self {
        Estimate { value, std_error }
    }

    /// Whether `truth` lies within `k` standard errors of the value.
    pub fn covers(&self, truth: f64, k: f64) -> bool {
        (self.value - truth).abs() <= k * self.std_error
    }
}

impl std::fmt::Display for Estimate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:.6} ± {:.2e}", self.value, self.std_error)
    }
}

/// Why a calibration could not be computed, or its file not read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CalibrationError {
    /// A calibration file that exists but cannot be read.
    #[error("{}: cannot read: {source}", .path.display())]
    Read {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A calibration file that is not the TOML expected (the source gives
    /// the line, the column and the key).
    #[error("{}: {source}", .path.display())]
    Toml {
        path: std::path::PathBuf,
        #[source]
        source: Box<toml::de::Error>,
    },
    /// A value of a calibration file out of its range; the message says
    /// why and what to do.
    #[error("{}: {field} {message}", .path.display())]
    Value {
        path: std::path::PathBuf,
        /// `sensor.gain_e_per_dn`, `medium.c0`, ...
        field: String,
        message: String,
    },
    /// The inputs do not fit together (sizes, counts); the message says how.
    #[error("calibration input: {0}")]
    Input(String),
    /// Too few usable pixels or points after masking.
    #[error("not enough data: {0}")]
    NotEnoughData(String),
    /// The fit did not converge or its normal equations are singular.
    #[error("fit failed: {0}")]
    Fit(String),
}
