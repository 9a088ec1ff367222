//! A move as clear legs: the direct straight move if it is clear; else
//! one carriage first and then the other (each leg moves one carriage, so
//! its timing does not matter); else a detour: one carriage steps aside
//! (across the line along which the housings would meet, by 6, 12 or
//! 20 cm, inside the travel envelope), the move is made with that offset,
//! and the carriage steps back onto its target. The direct move's refusal
//! if none is clear.

use super::{ClearanceError, ClearanceModel, DeviceState, RigState, Timing};
use crate::math::Vec3;

/// The poses reached after each leg; the last is the target.
#[derive(Debug, Clone, PartialEq)]
pub struct Route {
    pub waypoints: Vec<RigState>,
}

/// Side steps of a detour, m.
pub const DETOUR_STEPS_M: [f64; 3] = [0.06, 0.12, 0.2];

/// Clear legs from `from` to `to`, with every waypoint `allowed` (the
/// travel envelope). With `parked`, the rig stands where the housings may
/// be closer than the clearance (both carriages on the same home corner):
/// the first leg checks the housings at its end only.
pub fn route(
    model: &ClearanceModel,
    from: &RigState,
    to: &RigState,
    timing: Timing,
    parked: bool,
    allowed: &dyn Fn(&RigState) -> bool,
) -> Result<Route, ClearanceError> {
    model.check_pose(to)?;
    let direct = model.check_move_with(from, to, timing, !parked);
    if direct.is_ok() {
        return Ok(Route {
            waypoints: vec![*to],
        });
    }
    if let Some(w) = two_legs(model, from, to, timing, parked) {
        return Ok(Route { waypoints: w });
    }
    // detours: across the relative displacement of the two devices
    let rel = |s: &RigState| s.light.position_m - s.camera.position_m;
    let d = rel(to) - rel(from);
    let across = Vec3::new(-d.y, d.x, 0.0);
    let across = if across.norm() > 1e-9 {
        across.normalized()
    } else {
        Vec3::Y
    };
    for step in DETOUR_STEPS_M {
        for sign in [1.0, -1.0] {
            for light_steps in [true, false] {
                let shift = |s: &RigState| {
                    let mut w = *s;
                    let dev: &mut DeviceState = if light_steps {
                        &mut w.light
                    } else {
                        &mut w.camera
                    };
                    dev.position_m += across * (sign * step);
                    w
                };
                let (w1, w2) = (shift(from), shift(to));
                let ok = allowed(&w1)
                    && allowed(&w2)
                    && model.check_pose(&w1).is_ok()
                    && model.check_pose(&w2).is_ok()
                    && model.check_move_with(from, &w1, timing, !parked).is_ok()
                    && model.check_move(&w1, &w2, timing).is_ok()
                    && model.check_move(&w2, to, timing).is_ok();
                if ok {
                    return Ok(Route {
                        waypoints: vec![w1, w2, *to],
                    });
                }
            }
        }
    }
    direct.map(|_| Route {
        waypoints: vec![*to],
    })
}

/// One carriage, then the other: the waypoints, if clear.
fn two_legs(
    model: &ClearanceModel,
    from: &RigState,
    to: &RigState,
    timing: Timing,
    parked: bool,
) -> Option<Vec<RigState>> {
    let mid = |camera: DeviceState, light: DeviceState| RigState { camera, light };
    for first in [mid(to.camera, from.light), mid(from.camera, to.light)] {
        if first == *from || first == *to {
            continue;
        }
        let ok = model.check_pose(&first).is_ok()
            && model.check_move_with(from, &first, timing, !parked).is_ok()
            && model.check_move(&first, to, timing).is_ok();
        if ok {
            return Some(vec![first, *to]);
        }
    }
    None
}
