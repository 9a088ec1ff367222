//! The Mitsuba 3 reference frames of the white sheet
//! (`../shared/ref/mitsuba-sheet/` beside the repository): their set-ups
//! from `scene.json` as nbuv scenes, and the frames themselves (every
//! order `_ms` with its per-pixel standard error `_ms_std`, single
//! scattering `_ss`, and the lit mask).
//!
//! Units: the frames hold radiance (W m^-2 sr^-1) for a 1 W/sr source; the
//! set-ups here put `c0 = 1`, so nbuv's images (model and path tracer) are
//! in the same unit (camera constant 1).

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::geometry::{Albedo, Camera, Intrinsics, Pose, SpotLight, Surface};
use crate::io::{read_npy, NpyElement, OutputError};
use crate::math::{Mat3, Vec3};
use crate::optics::Medium;
use crate::scenes::plane;

/// The folder's path below an ancestor of the repository.
pub const SHEET_DIR: &str = "shared/ref/mitsuba-sheet";

/// Why the reference could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReferenceError {
    #[error(
        "the Mitsuba sheet frames are missing: no {SHEET_DIR} beside {start} or any folder above it \
         (they belong at ../shared/ref/mitsuba-sheet relative to the repository)"
    )]
    Missing { start: String },
    #[error("{}: {source}", .path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: {source}", .path.display())]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    #[error("{}: field `{field}`: {message}", .path.display())]
    Field {
        path: PathBuf,
        field: String,
        message: String,
    },
    #[error(transparent)]
    Array(#[from] OutputError),
}

/// Find the reference folder: `<ancestor>/shared/ref/mitsuba-sheet` for the
/// nearest ancestor of `start` that has one (from the repository root the
/// first is `../shared/ref/mitsuba-sheet`).
pub fn find_sheet_dir(start: &Path) -> Result<PathBuf, ReferenceError> {
    start
        .ancestors()
        .map(|a| a.join(SHEET_DIR))
        .find(|p| p.join("scene.json").is_file())
        .ok_or_else(|| ReferenceError::Missing {
            start: start.display().to_string(),
        })
}

/// One Mitsuba set-up as an nbuv scene (c0 = 1 W/sr, camera constant 1).
#[derive(Debug, Clone)]
pub struct SheetSetup {
    /// File stem, e.g. `sheet_L0.04_0.00`.
    pub stem: String,
    pub camera: Camera,
    pub light: SpotLight,
    pub medium: Medium,
    /// The sheet z = 0, x and y in [-1, 1] m, two triangles facing +z.
    pub surface: Surface,
    /// Samples per pixel and passes of the `_ms` frame.
    pub ms_spp: usize,
    pub ms_passes: usize,
    /// Mitsuba's time for the `_ms` frame, s.
    pub ms_seconds: f64,
}

/// A Mitsuba frame set, row-major, `width` x `height`.
#[derive(Debug, Clone)]
pub struct SheetFrames {
    pub width: usize,
    pub height: usize,
    /// Every order of scattering.
    pub ms: Vec<f64>,
    /// Standard error of `ms` per pixel (from Mitsuba's 64 passes).
    pub ms_std: Vec<f64>,
    /// Single scattering D + B.
    pub ss: Vec<f64>,
    /// The pixel-centre ray meets the sheet inside the cone.
    pub lit: Vec<bool>,
}

#[derive(Deserialize)]
struct RawScene {
    camera: RawCamera,
    light: RawLight,
    medium: RawMedium,
    sheet: RawSheet,
    frames: Vec<RawFrame>,
}
#[derive(Deserialize)]
struct RawCamera {
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    width: u32,
    height: u32,
}
#[derive(Deserialize)]
struct RawLight {
    #[serde(rename = "intensity_W_per_sr")]
    intensity_w_per_sr: f64,
    cutoff_half_angle_deg: f64,
}
#[derive(Deserialize)]
struct RawMedium {
    beta_sigma_t: f64,
    albedo: f64,
    g: f64,
}
#[derive(Deserialize)]
struct RawSheet {
    albedo: f64,
    plane: String,
}
#[derive(Deserialize)]
struct RawFrame {
    camera_position: [f64; 3],
    #[serde(rename = "R_world_from_cam")]
    rotation: [[f64; 3]; 3],
    light_position: [f64; 3],
    light_direction: [f64; 3],
    ms: RawMs,
}
#[derive(Deserialize)]
struct RawMs {
    file: String,
    spp: usize,
    passes: usize,
    seconds: f64,
}

/// The plane the set-ups describe (checked against `scene.json`'s text).
const SHEET_PLANE: &str = "z = 0, x and y in [-1, 1] m";

/// Read the four set-ups of `dir/scene.json`.
pub fn load_setups(dir: &Path) -> Result<Vec<SheetSetup>, ReferenceError> {
    let path = dir.join("scene.json");
    let text = std::fs::read_to_string(&path).map_err(|source| ReferenceError::Read {
        path: path.clone(),
        source,
    })?;
    let raw: RawScene = serde_json::from_str(&text).map_err(|source| ReferenceError::Json {
        path: path.clone(),
        source,
    })?;
    let field = |f: &str, m: String| ReferenceError::Field {
        path: path.clone(),
        field: f.into(),
        message: m,
    };
    if raw.sheet.plane != SHEET_PLANE {
        return Err(field(
            "sheet.plane",
            format!("expected {SHEET_PLANE:?}, got {:?}", raw.sheet.plane),
        ));
    }
    let c = &raw.camera;
    let intrinsics = Intrinsics {
        fx: c.fx,
        fy: c.fy,
        cx: c.cx,
        cy: c.cy,
        width: c.width,
        height: c.height,
        distortion: Default::default(),
    };
    intrinsics.validate().map_err(|m| field("camera", m))?;
    let medium = Medium {
        beta_per_m: raw.medium.beta_sigma_t,
        g: raw.medium.g,
        omega: raw.medium.albedo,
    };
    medium.validate().map_err(|m| field("medium", m))?;
    let rho = raw.sheet.albedo;
    if !(0.0..=1.0).contains(&rho) {
        return Err(field(
            "sheet.albedo",
            format!("must be in [0, 1], got {rho}"),
        ));
    }
    let sheet = Surface::new(plane(Vec3::ZERO, 2.0, 2.0, 1, 1), Albedo::Uniform(rho));
    raw.frames
        .iter()
        .enumerate()
        .map(|(k, f)| frame_setup(&raw.light, k, f, (intrinsics, medium), &sheet, &field))
        .collect()
}

/// Frame `k`'s set-up: its camera pose (a rotation), its light, and the
/// stem of its Mitsuba files.
fn frame_setup(
    light_spec: &RawLight,
    k: usize,
    f: &RawFrame,
    (intrinsics, medium): (Intrinsics, Medium),
    sheet: &Surface,
    field: &dyn Fn(&str, String) -> ReferenceError,
) -> Result<SheetSetup, ReferenceError> {
    let r = f.rotation;
    let rot = Mat3::from_rows(
        Vec3::from_array(r[0]),
        Vec3::from_array(r[1]),
        Vec3::from_array(r[2]),
    );
    if (rot.determinant() - 1.0).abs() > 1e-9 {
        return Err(field(
            &format!("frames[{k}].R_world_from_cam"),
            "is not a rotation".into(),
        ));
    }
    let camera = Camera::new(
        intrinsics,
        Pose::new(rot, Vec3::from_array(f.camera_position)),
    );
    let light = SpotLight::new(
        Vec3::from_array(f.light_position),
        Vec3::from_array(f.light_direction),
        light_spec.cutoff_half_angle_deg.to_radians(),
        light_spec.intensity_w_per_sr,
    );
    light
        .validate()
        .map_err(|m| field(&format!("frames[{k}].light"), m))?;
    let stem =
        f.ms.file
            .strip_suffix("_ms.npy")
            .ok_or_else(|| {
                field(
                    &format!("frames[{k}].ms.file"),
                    format!("{:?} does not end in _ms.npy", f.ms.file),
                )
            })?
            .to_string();
    Ok(SheetSetup {
        stem,
        camera,
        light,
        medium,
        surface: sheet.clone(),
        ms_spp: f.ms.spp,
        ms_passes: f.ms.passes,
        ms_seconds: f.ms.seconds,
    })
}

/// numpy's float16, as stored in `_ms_std.npy`.
#[derive(Debug, Clone, Copy)]
struct F16(half::f16);

impl NpyElement for F16 {
    const DESCR: &'static str = "<f2";
    const SIZE: usize = 2;
    fn put_le(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.0.to_le_bytes());
    }
    fn get_le(bytes: &[u8]) -> Self {
        F16(half::f16::from_le_bytes([bytes[0], bytes[1]]))
    }
}

/// numpy's bool, as stored in `_litmask.npy`.
#[derive(Debug, Clone, Copy)]
struct Bool(bool);

impl NpyElement for Bool {
    const DESCR: &'static str = "|b1";
    const SIZE: usize = 1;
    fn put_le(self, out: &mut Vec<u8>) {
        out.push(self.0 as u8);
    }
    fn get_le(bytes: &[u8]) -> Self {
        Bool(bytes[0] != 0)
    }
}

impl SheetSetup {
    /// Read this set-up's frames from `dir`; all four arrays must have the
    /// camera's size.
    pub fn frames(&self, dir: &Path) -> Result<SheetFrames, ReferenceError> {
        let (w, h) = (
            self.camera.intrinsics.width as usize,
            self.camera.intrinsics.height as usize,
        );
        let check = |name: &str, (fw, fh): (usize, usize)| {
            if (fw, fh) == (w, h) {
                Ok(())
            } else {
                Err(ReferenceError::Field {
                    path: dir.join(name),
                    field: "shape".into(),
                    message: format!("{fh} x {fw}, expected {h} x {w}"),
                })
            }
        };
        let f32s = |suffix: &str| -> Result<Vec<f64>, ReferenceError> {
            let name = format!("{}{suffix}", self.stem);
            let (fw, fh, v) = read_npy::<f32>(dir.join(&name))?;
            check(&name, (fw, fh))?;
            Ok(v.into_iter().map(f64::from).collect())
        };
        let std_name = format!("{}_ms_std.npy", self.stem);
        let (fw, fh, std) = read_npy::<F16>(dir.join(&std_name))?;
        check(&std_name, (fw, fh))?;
        let lit_name = format!("{}_litmask.npy", self.stem);
        let (fw, fh, lit) = read_npy::<Bool>(dir.join(&lit_name))?;
        check(&lit_name, (fw, fh))?;
        Ok(SheetFrames {
            width: w,
            height: h,
            ms: f32s("_ms.npy")?,
            ms_std: std.into_iter().map(|x| f64::from(x.0.to_f32())).collect(),
            ss: f32s("_ss.npy")?,
            lit: lit.into_iter().map(|b| b.0).collect(),
        })
    }
}
