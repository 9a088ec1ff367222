//! Clearance of the rig's housings (the camera's and the LED's): shapes,
//! where they are for a pose of the carriages, and whether a pose or the
//! straight move between two poses keeps them apart from each other, from
//! the scene's mesh and from the tank's walls by at least a clearance.
//!
//! One query per file, as in `parry3d-f64`, which computes the distances:
//!
//! - [`pose`]: the world pose of a housing for a device's position and
//!   direction, and how far its points reach from the device;
//! - [`distance`]: the clearances of one pose;
//! - [`sweep`]: a move, by conservative advancement (every point of the move
//!   is proven clear from the distances at its samples and a bound on how
//!   fast the housings move);
//! - [`route`]: a move split into one-carriage legs when the direct move
//!   is not clear.
//!
//! This module knows nothing of hardware: the application turns carriage
//! millimetres into [`RigState`]s and refuses a move before anything is
//! sent.

pub mod distance;
pub mod pose;
pub mod route;
pub mod sweep;
#[cfg(test)]
mod tests;
#[cfg(test)]
pub(crate) mod tests_support {
    pub(crate) use super::tests::default_housings;
}

use parry3d_f64::math::{Pose as PPose, Vector as PVec};
use parry3d_f64::shape::SharedShape;

use crate::geometry::Mesh;
use crate::math::Vec3;

pub use route::{route, Route};

/// The solid of a housing, in its own frame (axis along local z).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum HousingShape {
    /// A cylinder of `radius_m` and `length_m` along the axis.
    Cylinder { radius_m: f64, length_m: f64 },
    /// A box of `size_m` (x, y, z) edges.
    Box { size_m: [f64; 3] },
}

/// A housing on a device (camera or LED): its shape, its centre's offset
/// from the device's optical centre (in the device's frame: world axes
/// when the device faces straight down), and its tilt about its centre
/// (about x, then y, radians), fixed by the mount.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Housing {
    pub shape: HousingShape,
    pub offset_m: Vec3,
    pub tilt_rad: [f64; 2],
}

/// The inside of the tank: walls at `min_m.x`, `max_m.x`, `min_m.y`,
/// `max_m.y`, the floor at `min_m.z`; open at the top.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Tank {
    pub min_m: Vec3,
    pub max_m: [f64; 2],
}

/// Where a device (camera or LED) is: optical centre and optical axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeviceState {
    pub position_m: Vec3,
    pub direction: Vec3,
}

/// A pose of the rig: both devices.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigState {
    pub camera: DeviceState,
    pub light: DeviceState,
}

/// How the two carriages move between two poses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Timing {
    /// Both along their straight segments, arriving together (one GRBL
    /// board interpolating all four axes in one `G1`; the path optimiser).
    Together,
    /// Each along its straight segment, at any relative timing (two boards
    /// started one after the other, each with its own acceleration).
    Independent,
}

/// What came too close.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pair {
    CameraLight,
    CameraMesh,
    LightMesh,
    CameraWall,
    LightWall,
}

impl std::fmt::Display for Pair {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Pair::CameraLight => "the camera and LED housings",
            Pair::CameraMesh => "the camera housing and the scene's mesh",
            Pair::LightMesh => "the LED housing and the scene's mesh",
            Pair::CameraWall => "the camera housing and the tank's wall",
            Pair::LightWall => "the LED housing and the tank's wall",
        })
    }
}

/// A pose or a move that is not clear, or a model that cannot be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ClearanceError {
    /// Two solids come closer than the clearance; `at` is the fraction of
    /// the move where it was found (1 for a pose: the target).
    #[error("{pair} would be {:.1} mm apart (clearance {:.1} mm) {}", distance_m * 1e3, clearance_m * 1e3, fraction(*at))]
    TooClose {
        pair: Pair,
        distance_m: f64,
        clearance_m: f64,
        at: f64,
    },
    /// A housing's size, offset or tilt is not usable.
    #[error("{which} housing: {message}")]
    BadHousing {
        which: &'static str,
        message: String,
    },
    /// The tank's walls are not a box, or the clearance is not usable.
    #[error("{0}")]
    BadSetting(String),
    /// The mesh could not be turned into a collision mesh.
    #[error("the scene's mesh as a collision mesh: {0}")]
    Mesh(String),
    /// A position or direction is not finite.
    #[error("pose is not finite: {0}")]
    NotFinite(String),
}

fn fraction(at: f64) -> String {
    if at <= 0.0 {
        "at the start".into()
    } else if at >= 1.0 {
        "at the target".into()
    } else {
        format!("{:.0} % of the way", at * 100.0)
    }
}

/// The housings, the scene's mesh, the tank and the clearance.
#[derive(Clone)]
pub struct ClearanceModel {
    pub camera: Housing,
    pub light: Housing,
    pub tank: Option<Tank>,
    pub clearance_m: f64,
    camera_shape: SharedShape,
    light_shape: SharedShape,
    mesh: Option<SharedShape>,
    walls: Vec<(PPose, SharedShape)>,
}

impl std::fmt::Debug for ClearanceModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClearanceModel")
            .field("camera", &self.camera)
            .field("light", &self.light)
            .field("tank", &self.tank)
            .field("clearance_m", &self.clearance_m)
            .field("mesh", &self.mesh.is_some())
            .finish()
    }
}

/// Largest housing dimension, m.
pub const HOUSING_SIZE_MAX_M: f64 = 2.0;
/// Largest clearance, m.
pub const CLEARANCE_MAX_M: f64 = 0.5;

fn check_housing(which: &'static str, h: &Housing) -> Result<SharedShape, ClearanceError> {
    let bad = |m: String| ClearanceError::BadHousing { which, message: m };
    let size_ok = |v: f64| v.is_finite() && v > 0.0 && v <= HOUSING_SIZE_MAX_M;
    let shape = match h.shape {
        HousingShape::Cylinder { radius_m, length_m } => {
            if !size_ok(radius_m) || !size_ok(length_m) {
                return Err(bad(format!(
                    "radius {radius_m} m and length {length_m} m must be in (0, {HOUSING_SIZE_MAX_M}]"
                )));
            }
            SharedShape::cylinder(0.5 * length_m, radius_m)
        }
        HousingShape::Box { size_m } => {
            if !size_m.iter().all(|&v| size_ok(v)) {
                return Err(bad(format!(
                    "size {size_m:?} m: each edge must be in (0, {HOUSING_SIZE_MAX_M}]"
                )));
            }
            SharedShape::cuboid(0.5 * size_m[0], 0.5 * size_m[1], 0.5 * size_m[2])
        }
    };
    let o = h.offset_m;
    if !(o.x.is_finite() && o.y.is_finite() && o.z.is_finite()) || o.norm() > HOUSING_SIZE_MAX_M {
        return Err(bad(format!(
            "offset {:?} m must be finite and at most {HOUSING_SIZE_MAX_M} m",
            [o.x, o.y, o.z]
        )));
    }
    if !h
        .tilt_rad
        .iter()
        .all(|t| t.is_finite() && t.abs() <= 0.5 * std::f64::consts::PI)
    {
        return Err(bad(format!(
            "tilt {:?} rad must be within +-90 degrees",
            h.tilt_rad
        )));
    }
    Ok(shape)
}

fn to_p(v: Vec3) -> PVec {
    PVec::new(v.x, v.y, v.z)
}

impl ClearanceModel {
    /// Check the housings, the tank and the clearance, and build the
    /// collision mesh of `mesh` (world frame, m).
    pub fn new(
        camera: Housing,
        light: Housing,
        mesh: Option<&Mesh>,
        tank: Option<Tank>,
        clearance_m: f64,
    ) -> Result<Self, ClearanceError> {
        let camera_shape = check_housing("camera", &camera)?;
        let light_shape = check_housing("LED", &light)?;
        if !(clearance_m.is_finite() && clearance_m > 0.0 && clearance_m <= CLEARANCE_MAX_M) {
            return Err(ClearanceError::BadSetting(format!(
                "clearance {clearance_m} m must be in (0, {CLEARANCE_MAX_M}]"
            )));
        }
        let mut walls = Vec::new();
        if let Some(t) = tank {
            let v = [t.min_m.x, t.min_m.y, t.min_m.z, t.max_m[0], t.max_m[1]];
            if !v.iter().all(|x| x.is_finite())
                || t.max_m[0] <= t.min_m.x
                || t.max_m[1] <= t.min_m.y
            {
                return Err(ClearanceError::BadSetting(format!(
                    "tank walls: min {:?} m, max {:?} m: need finite values, max above min",
                    [t.min_m.x, t.min_m.y, t.min_m.z],
                    t.max_m
                )));
            }
            // each wall a half-space whose solid side is outside the tank
            let at = |x: f64, y: f64, z: f64| PPose::from_translation(PVec::new(x, y, z));
            walls = vec![
                (at(t.min_m.x, 0.0, 0.0), SharedShape::halfspace(PVec::X)),
                (at(t.max_m[0], 0.0, 0.0), SharedShape::halfspace(-PVec::X)),
                (at(0.0, t.min_m.y, 0.0), SharedShape::halfspace(PVec::Y)),
                (at(0.0, t.max_m[1], 0.0), SharedShape::halfspace(-PVec::Y)),
                (at(0.0, 0.0, t.min_m.z), SharedShape::halfspace(PVec::Z)),
            ];
        }
        let mesh = match mesh {
            None => None,
            Some(m) if m.face_count() == 0 => None,
            Some(m) => Some(
                SharedShape::trimesh(
                    m.vertices().iter().map(|&v| to_p(v)).collect(),
                    m.faces().to_vec(),
                )
                .map_err(|e| ClearanceError::Mesh(format!("{e:?}")))?,
            ),
        };
        Ok(ClearanceModel {
            camera,
            light,
            tank,
            clearance_m,
            camera_shape,
            light_shape,
            mesh,
            walls,
        })
    }

    /// Whether a collision mesh is set.
    pub fn has_mesh(&self) -> bool {
        self.mesh.is_some()
    }
}
