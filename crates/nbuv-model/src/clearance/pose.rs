//! Where a housing is: its world pose for a device's optical centre and
//! direction, the devices between two poses of a move, and how fast a
//! housing's points can move along it.

use parry3d_f64::math::{Pose as PPose, Rot3, Vector as PVec};

use super::{DeviceState, Housing, HousingShape};
use crate::math::Vec3;
use crate::plan::path::{direction_from_tilts, tilts_from_direction};

/// The rotation taking straight down (-z) to `direction`: tilt about world
/// x, then about world y (no roll, as in the path optimiser).
pub fn device_rotation(direction: Vec3) -> Rot3 {
    let (tx, ty) = tilts_from_direction(direction);
    Rot3::from_rotation_y(ty) * Rot3::from_rotation_x(tx)
}

/// The housing's rotation in the device's frame: the mount's tilt, and for
/// a cylinder parry's y axis turned onto the housing's z axis.
fn housing_rotation(h: &Housing) -> Rot3 {
    let mount = Rot3::from_rotation_y(h.tilt_rad[1]) * Rot3::from_rotation_x(h.tilt_rad[0]);
    match h.shape {
        HousingShape::Cylinder { .. } => mount * Rot3::from_rotation_x(0.5 * std::f64::consts::PI),
        HousingShape::Box { .. } => mount,
    }
}

/// World pose of housing `h` on the device `d`.
pub fn housing_pose(h: &Housing, d: &DeviceState) -> PPose {
    let p = d.position_m;
    let dev = PPose::from_parts(PVec::new(p.x, p.y, p.z), device_rotation(d.direction));
    let o = h.offset_m;
    let local = PPose::from_parts(PVec::new(o.x, o.y, o.z), housing_rotation(h));
    dev * local
}

/// How far the housing's points reach from the device's optical centre, m.
pub fn reach_m(h: &Housing) -> f64 {
    let r = match h.shape {
        HousingShape::Cylinder { radius_m, length_m } => radius_m.hypot(0.5 * length_m),
        HousingShape::Box { size_m } => {
            0.5 * (size_m[0].powi(2) + size_m[1].powi(2) + size_m[2].powi(2)).sqrt()
        }
    };
    h.offset_m.norm() + r
}

/// The device a fraction `u` of the way from `a` to `b`: position along
/// the straight segment, tilts linear in `u`.
pub fn lerp(a: &DeviceState, b: &DeviceState, u: f64) -> DeviceState {
    let (ax, ay) = tilts_from_direction(a.direction);
    let (bx, by) = tilts_from_direction(b.direction);
    let direction = if a.direction == b.direction {
        a.direction
    } else {
        direction_from_tilts(ax + u * (bx - ax), ay + u * (by - ay))
    };
    DeviceState {
        position_m: a.position_m + (b.position_m - a.position_m) * u,
        direction,
    }
}

/// A bound on how far any point of a housing reaching `reach` from its
/// device moves per unit of `u` from `a` to `b`, m: the translation plus
/// the reach times the tilt rates (a rotation about x then y moves a point
/// at distance r by at most r times the sum of the angle changes).
pub fn speed_bound_m(a: &DeviceState, b: &DeviceState, reach: f64) -> f64 {
    let (ax, ay) = tilts_from_direction(a.direction);
    let (bx, by) = tilts_from_direction(b.direction);
    let turn = if a.direction == b.direction {
        0.0
    } else {
        (bx - ax).abs() + (by - ay).abs()
    };
    (b.position_m - a.position_m).norm() + reach * turn
}

/// Whether every coordinate of the device is finite.
pub fn is_finite(d: &DeviceState) -> bool {
    let f = |v: Vec3| v.x.is_finite() && v.y.is_finite() && v.z.is_finite();
    f(d.position_m) && f(d.direction) && d.direction.norm() > 1e-9
}
