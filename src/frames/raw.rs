//! The frame-set manifest as written (TOML): serde structs that refuse
//! unknown fields. [`super::FrameSet::load`] checks them.

use serde::Deserialize;

use crate::geometry::Distortion;

/// `units` as written: which [`super::Units`] the pixel values are in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum UnitsKind {
    /// "e-": photoelectrons.
    Electrons,
    /// "dn": raw counts, with a sensor file.
    Dn,
    /// "linear": any linear unit, with `e_per_unit`.
    Linear,
}

impl std::str::FromStr for UnitsKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "e-" => Ok(UnitsKind::Electrons),
            "dn" => Ok(UnitsKind::Dn),
            "linear" => Ok(UnitsKind::Linear),
            other => Err(format!(
                "unknown units {other:?}: use \"e-\" (photoelectrons), \"dn\" (raw counts, with a sensor file) \
                 or \"linear\" (any linear unit, with e_per_unit)"
            )),
        }
    }
}

impl std::fmt::Display for UnitsKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            UnitsKind::Electrons => "e-",
            UnitsKind::Dn => "dn",
            UnitsKind::Linear => "linear",
        })
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawManifest {
    /// "e-", "dn" or "linear".
    #[serde(deserialize_with = "crate::config::named")]
    pub units: UnitsKind,
    /// "linear": e- per unit of the pixel values.
    pub e_per_unit: Option<f64>,
    /// Sensor calibration file (gain, read noise, full well, black level).
    pub sensor: Option<String>,
    /// Without a sensor file: read noise, e- RMS (default 0).
    pub read_noise_e: Option<f64>,
    /// Without a sensor file: full well, e- (default: nothing saturates).
    pub full_well_e: Option<f64>,
    /// Medium calibration file (beta, g, omega, C0, exposure, cone).
    pub medium: Option<String>,
    /// The relief's mesh (OBJ, PLY, STL) for `nbuv fuse --frames`.
    pub mesh: Option<String>,
    /// The true albedo as a texture over the mesh's UVs.
    pub truth_texture: Option<String>,
    pub camera: RawCamera,
    #[serde(default)]
    pub light: RawLightDefaults,
    pub sheet: Option<RawSheet>,
    #[serde(default)]
    pub fusion: RawFusion,
    #[serde(default)]
    pub frame: Vec<RawFrame>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawCamera {
    /// OpenCV FileStorage / ROS camera_info YAML, or nbuv's intrinsics TOML.
    pub intrinsics: Option<String>,
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub fx: Option<f64>,
    pub fy: Option<f64>,
    pub cx: Option<f64>,
    pub cy: Option<f64>,
    pub distortion: Option<Distortion>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawLightDefaults {
    pub direction: Option<[f64; 3]>,
    pub half_angle_deg: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSheet {
    pub center_m: [f64; 3],
    pub half_size_m: [f64; 2],
    pub albedo: f64,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawFusion {
    pub rho_bar: Option<f64>,
    pub r_min_px_per_m2: Option<f64>,
    /// "none" or "ambient-only".
    pub mask: Option<String>,
    /// "single" or "multiple".
    pub model: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawFrame {
    pub image: String,
    pub dark: Option<String>,
    pub exposure_s: f64,
    pub frames_averaged: Option<u32>,
    pub camera: RawCameraPose,
    pub light: RawLight,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawCameraPose {
    pub position_m: [f64; 3],
    #[serde(rename = "R_world_from_cam")]
    pub r_world_from_cam: Option<[[f64; 3]; 3]>,
    pub look_at_m: Option<[f64; 3]>,
    pub direction: Option<[f64; 3]>,
    pub up: Option<[f64; 3]>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawLight {
    pub position_m: [f64; 3],
    pub direction: Option<[f64; 3]>,
    pub look_at_m: Option<[f64; 3]>,
    pub half_angle_deg: Option<f64>,
    pub c0: Option<f64>,
    pub relative_power: Option<f64>,
}
