//! `[geometry]`: where the carriages' origins are in the world and which
//! way the camera and the LED look.

use serde::Deserialize;

use super::{CameraConfig, FieldError};
use crate::geometry::SpotLight;
use crate::hw::sim::SimRigGeometry;
use crate::limits;
use crate::math::Vec3;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawGeometry {
    camera_origin_m: [f64; 3],
    light_origin_m: [f64; 3],
    #[serde(default = "down")]
    camera_direction: [f64; 3],
    #[serde(default = "north")]
    camera_up: [f64; 3],
    #[serde(default = "down")]
    light_direction: [f64; 3],
    light_half_angle_deg: f64,
}

fn down() -> [f64; 3] {
    [0.0, 0.0, -1.0]
}
fn north() -> [f64; 3] {
    [0.0, 1.0, 0.0]
}

/// Carriage positions to world poses, for the `camera` (its intrinsics and
/// exposure) and an LED of intensity `c0_full` at full duty.
pub(super) fn check(
    g: &RawGeometry,
    camera: &CameraConfig,
    c0_full: f64,
) -> Result<SimRigGeometry, FieldError> {
    let half = g.light_half_angle_deg;
    if !(half > 0.0 && half.to_radians() <= SpotLight::MAX_HALF_ANGLE_RAD) {
        return Err(FieldError::new(
            "geometry.light_half_angle_deg",
            format!("must be in (0, 80], got {half}"),
        ));
    }
    let geometry = SimRigGeometry {
        camera_origin_m: point("geometry.camera_origin_m", g.camera_origin_m)?,
        light_origin_m: point("geometry.light_origin_m", g.light_origin_m)?,
        camera_direction: unit("geometry.camera_direction", g.camera_direction)?,
        camera_up: unit("geometry.camera_up", g.camera_up)?,
        light_direction: unit("geometry.light_direction", g.light_direction)?,
        intrinsics: camera.intrinsics,
        light_half_angle_rad: half.to_radians(),
        light_c0_full: c0_full,
        reference_exposure_s: camera.exposure_s,
    };
    if geometry.camera_direction.cross(geometry.camera_up).norm() < 1e-6 {
        return Err(FieldError::new(
            "geometry.camera_up",
            "must not be parallel to camera_direction",
        ));
    }
    Ok(geometry)
}

fn unit(field: &str, v: [f64; 3]) -> Result<Vec3, FieldError> {
    let v = Vec3::from_array(v);
    let n = v.norm();
    if n.is_finite() && n > 0.0 {
        Ok(v / n)
    } else {
        Err(FieldError::new(field, "must be a non-zero direction"))
    }
}

fn point(field: &str, v: [f64; 3]) -> Result<Vec3, FieldError> {
    limits::point_m(v)
        .map(Vec3::from_array)
        .map_err(|m| FieldError::new(field, m))
}
