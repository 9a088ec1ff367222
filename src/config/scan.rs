//! `[scan]`: the mesh the scan models the tank's contents with, the camera's
//! path, the light offsets and the rings of candidate light positions.

use std::path::PathBuf;

use serde::Deserialize;

use super::{named, Base, FieldError};
use crate::fuse::PixelMask;
use crate::hw::envelope::Envelope;
use crate::hw::sim::SimRigGeometry;
use crate::limits;

/// Most camera stops in a scan path.
pub const CAMERA_STOPS_MAX: usize = 10_000;
/// Most candidate azimuths per ring (one per degree).
pub const CANDIDATE_AZIMUTHS_MAX: usize = 360;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawScan {
    surface: Option<String>,
    mesh: Option<String>,
    #[serde(default = "default_mesh_albedo")]
    mesh_albedo: f64,
    altitude_m: f64,
    camera_path_mm: Vec<[f64; 2]>,
    initial_light_offset_mm: [f64; 2],
    fixed_light_offset_mm: [f64; 2],
    candidate_radii_mm: Vec<f64>,
    #[serde(default = "default_azimuths")]
    candidate_azimuths: usize,
    /// Pixels left out of the fusion: "none" or "ambient-only".
    #[serde(default, deserialize_with = "named")]
    mask: PixelMask,
}

fn default_mesh_albedo() -> f64 {
    0.5
}
fn default_azimuths() -> usize {
    8
}

/// What the scan models the tank's contents with.
#[derive(Debug, Clone, PartialEq)]
pub enum ScanSurface {
    /// A built-in scene (`hills`, `cube`, `tank`), with its ground-truth
    /// albedo.
    Builtin(String),
    /// A mesh file (OBJ, PLY or STL; world frame, metres). Its albedo is
    /// unknown: `albedo` is only the value stored with it.
    File { path: PathBuf, albedo: f64 },
}

/// The scan (`[scan]`): the mesh, the camera's path and the light states.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanConfig {
    pub surface: ScanSurface,
    /// Camera height above the surface's base level, m: sets the texture
    /// resolution R_min (the nadir pixel footprint at this range).
    pub altitude_m: f64,
    /// Camera carriage stops, machine mm (GRBL MPos); the first is v(0).
    pub camera_path_mm: Vec<[f64; 2]>,
    /// Light minus camera position (world x, y) at v(0), mm.
    pub initial_light_offset_mm: [f64; 2],
    /// Light minus camera position (world x, y) of the fixed baseline, mm.
    pub fixed_light_offset_mm: [f64; 2],
    /// Radii of the rings of candidate light positions around the camera,
    /// mm; `candidate_azimuths` positions per ring (default 8: 5 radii give
    /// the rig's 40 states). Candidates outside the envelope are dropped.
    pub candidate_radii_mm: Vec<f64>,
    pub candidate_azimuths: usize,
    /// Pixels left out of the fusion besides saturated ones.
    pub mask: PixelMask,
}

impl ScanConfig {
    /// Machine position (mm) of the light carriage for the camera at
    /// `camera_mm` and the light `offset_mm` beside it (world x, y).
    pub fn light_mm_for(
        geometry: &SimRigGeometry,
        camera_mm: [f64; 2],
        offset_mm: [f64; 2],
    ) -> [f64; 2] {
        let d = (geometry.camera_origin_m - geometry.light_origin_m) * 1e3;
        [
            camera_mm[0] + offset_mm[0] + d.x,
            camera_mm[1] + offset_mm[1] + d.y,
        ]
    }
}

/// `[scan]`: every stop, and the light beside it, inside the envelope.
impl TryFrom<(&RawScan, &Envelope, &SimRigGeometry, &Base)> for ScanConfig {
    type Error = FieldError;

    fn try_from(
        (s, envelope, geometry, base): (&RawScan, &Envelope, &SimRigGeometry, &Base),
    ) -> Result<Self, FieldError> {
        let surface = surface(s, base)?;
        let altitude_m = limits::positive(s.altitude_m, limits::LENGTH_MAX_M)
            .map_err(|m| FieldError::new("scan.altitude_m", m))?;
        camera_path(s, envelope, geometry)?;
        candidates(s)?;
        Ok(ScanConfig {
            surface,
            altitude_m,
            camera_path_mm: s.camera_path_mm.clone(),
            initial_light_offset_mm: s.initial_light_offset_mm,
            fixed_light_offset_mm: s.fixed_light_offset_mm,
            candidate_radii_mm: s.candidate_radii_mm.clone(),
            candidate_azimuths: s.candidate_azimuths,
            mask: s.mask,
        })
    }
}

/// A built-in scene or a mesh file, exactly one.
fn surface(s: &RawScan, base: &Base) -> Result<ScanSurface, FieldError> {
    match (&s.surface, &s.mesh) {
        (Some(name), None) => {
            if !crate::scenes::BUILTIN_NAMES.contains(&name.as_str()) {
                return Err(FieldError::new(
                    "scan.surface",
                    format!(
                        "unknown scene {name:?}: use one of {:?}, or give `mesh` (a file)",
                        crate::scenes::BUILTIN_NAMES
                    ),
                ));
            }
            Ok(ScanSurface::Builtin(name.clone()))
        }
        (None, Some(file)) => {
            if !(s.mesh_albedo > 0.0 && s.mesh_albedo <= 1.0) {
                return Err(FieldError::new(
                    "scan.mesh_albedo",
                    format!("must be in (0, 1], got {}", s.mesh_albedo),
                ));
            }
            Ok(ScanSurface::File {
                path: base.resolve(file),
                albedo: s.mesh_albedo,
            })
        }
        _ => Err(FieldError::new(
            "scan",
            "give exactly one of `surface` (a built-in scene) and `mesh` (a mesh file)",
        )),
    }
}

/// Every camera stop inside the envelope, with the initial light (at the
/// first) and the fixed baseline's light (at each).
fn camera_path(
    s: &RawScan,
    envelope: &Envelope,
    geometry: &SimRigGeometry,
) -> Result<(), FieldError> {
    if s.camera_path_mm.len() > CAMERA_STOPS_MAX {
        return Err(FieldError::new(
            "scan.camera_path_mm",
            format!(
                "{} stops: at most {CAMERA_STOPS_MAX}",
                s.camera_path_mm.len()
            ),
        ));
    }
    if s.camera_path_mm.is_empty() {
        return Err(FieldError::new(
            "scan.camera_path_mm",
            "list at least one camera stop (the first is v(0))",
        ));
    }
    for (k, &c) in s.camera_path_mm.iter().enumerate() {
        envelope
            .check(&crate::hw::Target::camera(c))
            .map_err(|err| FieldError::new(format!("scan.camera_path_mm[{k}]"), err.to_string()))?;
        let mut offsets = vec![("fixed_light_offset_mm", s.fixed_light_offset_mm)];
        if k == 0 {
            offsets.insert(0, ("initial_light_offset_mm", s.initial_light_offset_mm));
        }
        for (name, off) in offsets {
            let l = ScanConfig::light_mm_for(geometry, c, off);
            envelope
                .check(&crate::hw::Target::both(c, l))
                .map_err(|err| {
                    FieldError::new(
                        format!("scan.{name}"),
                        format!("with the camera at stop {k} {c:?} mm: {err}"),
                    )
                })?;
        }
    }
    Ok(())
}

/// The rings of candidate light positions.
fn candidates(s: &RawScan) -> Result<(), FieldError> {
    if s.candidate_radii_mm.is_empty()
        || s.candidate_radii_mm
            .iter()
            .any(|r| !(r.is_finite() && *r > 0.0 && *r <= 1.0e6))
        || s.candidate_radii_mm.len() > 1000
    {
        return Err(FieldError::new(
            "scan.candidate_radii_mm",
            "list 1 to 1000 positive radii, each at most 1e6 mm",
        ));
    }
    if !(1..=CANDIDATE_AZIMUTHS_MAX).contains(&s.candidate_azimuths) {
        return Err(FieldError::new(
            "scan.candidate_azimuths",
            format!(
                "must be 1 to {CANDIDATE_AZIMUTHS_MAX}, got {}",
                s.candidate_azimuths
            ),
        ));
    }
    Ok(())
}
