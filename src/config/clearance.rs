//! `[clearance]` of `rig.toml`: the camera's and the LED's housings, the
//! tank's walls and the clearance every pose and move must keep (checked by
//! [`crate::clearance`]).

use serde::Deserialize;

use crate::clearance::{ClearanceModel, Housing, HousingShape, Tank};
use crate::geometry::Mesh;
use crate::math::Vec3;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawClearance {
    clearance_m: f64,
    tank_min_m: Option<[f64; 3]>,
    tank_max_m: Option<[f64; 2]>,
    camera_housing: RawHousing,
    light_housing: RawHousing,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHousing {
    #[serde(deserialize_with = "super::named")]
    shape: ShapeKind,
    radius_m: Option<f64>,
    length_m: Option<f64>,
    size_m: Option<[f64; 3]>,
    #[serde(default)]
    offset_m: [f64; 3],
    #[serde(default)]
    tilt_deg: [f64; 2],
}

/// The checked `[clearance]` section.
#[derive(Debug, Clone, PartialEq)]
pub struct ClearanceConfig {
    pub camera: Housing,
    pub light: Housing,
    pub tank: Option<Tank>,
    pub clearance_m: f64,
}

impl ClearanceConfig {
    /// The clearance model with the scene's `mesh`.
    pub fn model(
        &self,
        mesh: Option<&Mesh>,
    ) -> Result<ClearanceModel, crate::clearance::ClearanceError> {
        ClearanceModel::new(self.camera, self.light, mesh, self.tank, self.clearance_m)
    }
}

/// `clearance.*_housing.shape` as written: which [`HousingShape`] it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ShapeKind {
    Cylinder,
    Box,
}

impl std::str::FromStr for ShapeKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "cylinder" => Ok(ShapeKind::Cylinder),
            "box" => Ok(ShapeKind::Box),
            other => Err(format!(
                "unknown shape {other:?}: use \"cylinder\" or \"box\""
            )),
        }
    }
}

fn housing(field: &str, h: &RawHousing) -> Result<Housing, (String, String)> {
    let f = |s: &str| format!("clearance.{field}.{s}");
    let shape = match h.shape {
        ShapeKind::Cylinder => match (h.radius_m, h.length_m, h.size_m) {
            (Some(radius_m), Some(length_m), None) => HousingShape::Cylinder { radius_m, length_m },
            _ => {
                return Err((
                    f("shape"),
                    "a cylinder needs radius_m and length_m (and no size_m)".into(),
                ))
            }
        },
        ShapeKind::Box => match (h.radius_m, h.length_m, h.size_m) {
            (None, None, Some(size_m)) => HousingShape::Box { size_m },
            _ => {
                return Err((
                    f("shape"),
                    "a box needs size_m = [x, y, z] (and no radius_m, length_m)".into(),
                ))
            }
        },
    };
    Ok(Housing {
        shape,
        offset_m: Vec3::new(h.offset_m[0], h.offset_m[1], h.offset_m[2]),
        tilt_rad: [h.tilt_deg[0].to_radians(), h.tilt_deg[1].to_radians()],
    })
}

/// Check the raw section; an error is `(field, message)`.
pub(super) fn check(raw: &RawClearance) -> Result<ClearanceConfig, (String, String)> {
    let camera = housing("camera_housing", &raw.camera_housing)?;
    let light = housing("light_housing", &raw.light_housing)?;
    let tank = match (raw.tank_min_m, raw.tank_max_m) {
        (Some(min), Some(max)) => Some(Tank {
            min_m: Vec3::new(min[0], min[1], min[2]),
            max_m: max,
        }),
        (None, None) => None,
        _ => {
            return Err((
                "clearance.tank_min_m".into(),
                "give both tank_min_m = [x, y, floor z] and tank_max_m = [x, y], or neither".into(),
            ))
        }
    };
    let c = ClearanceConfig {
        camera,
        light,
        tank,
        clearance_m: raw.clearance_m,
    };
    // the same checks as the model's, without the mesh
    c.model(None).map_err(|e| {
        let field = match &e {
            crate::clearance::ClearanceError::BadHousing {
                which: "camera", ..
            } => "clearance.camera_housing",
            crate::clearance::ClearanceError::BadHousing { .. } => "clearance.light_housing",
            _ => "clearance",
        };
        (field.to_string(), e.to_string())
    })?;
    Ok(c)
}
