//! Frames from disk: a frame-set manifest (TOML) describes frames that any
//! rig recorded (or a renderer wrote) well enough to calibrate the medium
//! on a white sheet (`nbuv calibrate medium --frames`) or to descatter and
//! fuse them over a mesh (`nbuv fuse --frames`). `nbuv export` writes one
//! for a recorded scan. The format is documented in `docs/frames.md`.
//!
//! [`FrameSet::load`] reads the manifest into raw serde structs (unknown
//! fields refused), checks every value and resolves relative paths against
//! the manifest's folder; [`FrameSet::read_frame`] reads a frame's image
//! (and dark frame) and turns it into e-. Every error names the manifest,
//! the frame (index and image file) and the field.
//!
//! Conventions: the camera frame is OpenCV's (x right, y down, z forward);
//! pixel (column i, row j) has its centre at image point (u, v) = (i, j),
//! and the ray through (u, v) is `R_world_from_cam ((u - cx)/fx, (v -
//! cy)/fy, 1)` (before distortion); image row 0 is the top row of the file.

mod images;
mod load;
mod raw;
mod run;
#[cfg(test)]
mod tests;

use std::fmt;
use std::path::PathBuf;

pub use images::LoadedFrame;
pub use run::{fuse_frames, FramesSummary, FuseFramesError, FuseFramesOptions};

use crate::calibrate::files::MediumValues;
use crate::calibrate::medium::Sheet;
use crate::calibrate::CalibrationError;
use crate::fuse::PixelMask;
use crate::geometry::{Camera, Intrinsics, Pose, SpotLight};
use crate::io::OutputError;
use crate::math::Vec3;

/// What the pixel values of a frame set are.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Units {
    /// Photoelectrons times `e_per_unit` (`units = "e-"`: 1; `units =
    /// "linear"`: any linear unit, e.g. a renderer's radiance).
    Linear { e_per_unit: f64 },
    /// Raw counts: e- = (value - black level) x gain; the black level is
    /// subtracted only from frames without a dark frame (the dark frame
    /// holds it).
    Dn {
        gain_e_per_dn: f64,
        black_level_dn: f64,
    },
}

/// The light of one frame as the manifest gives it; what it leaves out
/// comes from the calibration files ([`FrameSet::light`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightSpec {
    /// Position of the source, world metres.
    pub position_m: Vec3,
    /// Unit aim direction (world).
    pub direction: Vec3,
    /// Cone half-angle, rad (`None`: the medium file's fitted cone).
    pub half_angle_rad: Option<f64>,
    /// Intensity in this frame, e- m^2/sr (`None`: the medium file's C0
    /// scaled by exposure and `relative_power`).
    pub c0: Option<f64>,
    /// LED power relative to the calibration's (default 1).
    pub relative_power: f64,
}

/// One frame of the set.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameSpec {
    /// The image file (absolute, or relative to the working directory).
    pub image: PathBuf,
    /// The dark frame (LED off) subtracted from it, if any.
    pub dark: Option<PathBuf>,
    /// Exposure time, s.
    pub exposure_s: f64,
    /// Captures averaged into the image (divides its noise variance).
    pub frames_averaged: u32,
    /// Camera-to-world pose (OpenCV camera frame).
    pub pose: Pose,
    pub light: LightSpec,
}

/// A checked frame-set manifest.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameSet {
    /// The manifest.
    pub path: PathBuf,
    pub intrinsics: Intrinsics,
    pub units: Units,
    /// Read noise, e- RMS.
    pub read_noise_e: f64,
    /// Full well, e- (infinite when unknown: then only the file type's
    /// largest integer marks a pixel saturated).
    pub full_well_e: f64,
    /// The sensor file the numbers came from, if any.
    pub sensor_file: Option<PathBuf>,
    /// The medium calibration the manifest names, if any.
    pub medium_file: Option<PathBuf>,
    /// The relief's mesh the manifest names, if any.
    pub mesh: Option<PathBuf>,
    /// The true albedo texture the manifest names, if any.
    pub truth_texture: Option<PathBuf>,
    /// The white sheet (frames for the medium fit).
    pub sheet: Option<Sheet>,
    /// Operating-point albedo of the per-pixel variance.
    pub rho_bar: f64,
    /// Texture resolution R_min, px/m^2 (`None`: from the frames).
    pub r_min_px_per_m2: Option<f64>,
    /// Pixels left out of the fusion.
    pub mask: PixelMask,
    /// The image model that descatters the frames (`fusion.model`), if the
    /// manifest says.
    pub model: Option<crate::render::multiple::ImageModelKind>,
    pub frames: Vec<FrameSpec>,
}

/// Where in a manifest something is wrong.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Place {
    /// The manifest.
    pub path: PathBuf,
    /// 1-based line, when known.
    pub line: Option<usize>,
    /// Frame index (0-based, as in `[[frame]]` order) and its image file.
    pub frame: Option<(usize, String)>,
    /// The field, e.g. `camera.position_m`.
    pub field: Option<String>,
}

impl fmt::Display for Place {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.path.display())?;
        if let Some(l) = self.line {
            write!(f, ":{l}")?;
        }
        if let Some((k, image)) = &self.frame {
            write!(f, ": frame {k} ({image})")?;
        }
        if let Some(field) = &self.field {
            write!(f, ": field `{field}`")?;
        }
        Ok(())
    }
}

/// A manifest, or a frame it names, that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum FrameSetError {
    #[error("{}: cannot read: {source}", .path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{at}: {message}")]
    Invalid { at: Place, message: String },
    #[error("{at}: {source}")]
    Image {
        at: Place,
        #[source]
        source: Box<OutputError>,
    },
    #[error("{at}: {source}")]
    Calibration {
        at: Place,
        #[source]
        source: Box<CalibrationError>,
    },
}

impl FrameSet {
    /// The place of field `field` of frame `k`.
    pub fn place(&self, k: Option<usize>, field: &str) -> Place {
        Place {
            path: self.path.clone(),
            line: None,
            frame: k.map(|k| (k, self.image_name(k))),
            field: Some(field.to_string()),
        }
    }

    /// The image file of frame `k` as the manifest names it (file name).
    pub fn image_name(&self, k: usize) -> String {
        self.frames.get(k).map_or_else(String::new, |f| {
            f.image.file_name().map_or_else(
                || f.image.display().to_string(),
                |n| n.to_string_lossy().into(),
            )
        })
    }

    /// The camera of frame `k`.
    pub fn camera(&self, k: usize) -> Camera {
        Camera::new(self.intrinsics, self.frames[k].pose)
    }

    /// The light of frame `k`: its cone from the manifest or else the
    /// medium file's fitted cone; its intensity from the manifest (`c0`) or
    /// else the medium file's C0 times `exposure_s / medium exposure_s`
    /// times `relative_power` (a medium file without an exposure: C0 as
    /// is). The error names what is missing.
    pub fn light(
        &self,
        k: usize,
        medium: Option<&MediumValues>,
    ) -> Result<SpotLight, FrameSetError> {
        let f = &self.frames[k];
        let bad = |field: &str, message: String| FrameSetError::Invalid {
            at: self.place(Some(k), field),
            message,
        };
        let half = f
            .light
            .half_angle_rad
            .or(medium.and_then(|m| m.cone_half_angle_rad))
            .ok_or_else(|| {
                bad(
                    "light.half_angle_deg",
                    "missing: give the cone's half-angle here or in [light], or a medium file with a fitted [cone]".into(),
                )
            })?;
        let c0 = match (f.light.c0, medium) {
            (Some(c0), _) => c0,
            (None, Some(m)) => {
                m.c0 * (f.exposure_s / m.exposure_s.unwrap_or(f.exposure_s)) * f.light.relative_power
            }
            (None, None) => {
                return Err(bad(
                    "light.c0",
                    "missing: give the light's c0 (e- m^2/sr) or a medium file (`medium`, --medium) with the calibrated C0".into(),
                ))
            }
        };
        Ok(SpotLight::new(
            f.light.position_m,
            f.light.direction,
            half,
            c0,
        ))
    }
}
