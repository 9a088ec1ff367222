//! Whether the straight move between two poses is clear, by conservative
//! advancement: at a sample `u` of the move with distance `d(u)` above the
//! clearance `c`, no pair can come closer than `c` before
//! `u + (d(u) - c) / v`, where `v` bounds how fast the housings' points
//! move per unit of `u` ([`super::pose::speed_bound_m`]); the next sample
//! is taken there. A sample closer than `c` + [`STEP_MARGIN_M`] refuses
//! the move, which also bounds the number of samples by `v /
//! STEP_MARGIN_M`. Every point of an accepted move is therefore clear,
//! not only its samples.
//!
//! With [`Timing::Independent`] the pair's distance depends on both
//! carriages' progress `(s, t)`; the slower carriage's segment is sampled
//! at `n` points so that any `t` lies within `v_t / (2 n)` of a sample
//! (at most a quarter of the clearance) and the other carriage's segment
//! is advanced along against the clearance plus that margin.

use super::distance::Device;
use super::pose::{is_finite, lerp, reach_m, speed_bound_m};
use super::{ClearanceError, ClearanceModel, DeviceState, Pair, RigState, Timing};

/// A sample closer than the clearance plus this refuses the move, m.
pub const STEP_MARGIN_M: f64 = 1e-4;

/// Advance along `u` in [0, 1] while `d(u)` stays above `target`; the
/// first failing sample `(u, d)`.
fn advance(mut d: impl FnMut(f64) -> f64, speed: f64, target: f64) -> Result<(), (f64, f64)> {
    let mut u = 0.0;
    loop {
        let du = d(u);
        // also refuses NaN
        if du.is_nan() || du < target + STEP_MARGIN_M {
            return Err((u, du));
        }
        if u >= 1.0 || speed <= 0.0 {
            return Ok(());
        }
        u = (u + (du - target) / speed).min(1.0);
    }
}

impl ClearanceModel {
    /// Whether the straight move from `from` to `to` (both carriages on
    /// their segments, with `timing`) keeps every pair at least the
    /// clearance apart at every point.
    pub fn check_move(
        &self,
        from: &RigState,
        to: &RigState,
        timing: Timing,
    ) -> Result<(), ClearanceError> {
        self.check_move_with(from, to, timing, true)
    }

    // long: one move's check in order (finite poses, each housing against mesh and walls, the housings against each other per timing), each step a few lines sharing the interpolation closures
    /// As [`ClearanceModel::check_move`]; with `pair_along = false` the
    /// two housings are checked at the end pose only (a move out of a
    /// parking pose where they already stand closer than the clearance);
    /// mesh and walls are checked all along.
    pub fn check_move_with(
        &self,
        from: &RigState,
        to: &RigState,
        timing: Timing,
        pair_along: bool,
    ) -> Result<(), ClearanceError> {
        for (name, d) in [
            ("camera", &from.camera),
            ("LED", &from.light),
            ("camera", &to.camera),
            ("LED", &to.light),
        ] {
            if !is_finite(d) {
                return Err(ClearanceError::NotFinite(format!(
                    "{name} at {:?}, direction {:?}",
                    d.position_m, d.direction
                )));
            }
        }
        let c = self.clearance_m;
        let too_close = |pair, (at, distance_m): (f64, f64)| ClearanceError::TooClose {
            pair,
            distance_m,
            clearance_m: c,
            at,
        };
        let rc = reach_m(&self.camera);
        let rl = reach_m(&self.light);
        let vc = speed_bound_m(&from.camera, &to.camera, rc);
        let vl = speed_bound_m(&from.light, &to.light, rl);
        let cam = |u: f64| lerp(&from.camera, &to.camera, u);
        let led = |u: f64| lerp(&from.light, &to.light, u);
        // each housing against the mesh and the walls, along its own move
        for (which, v, at, mesh_pair, wall_pair) in [
            (
                Device::Camera,
                vc,
                &cam as &dyn Fn(f64) -> DeviceState,
                Pair::CameraMesh,
                Pair::CameraWall,
            ),
            (Device::Light, vl, &led, Pair::LightMesh, Pair::LightWall),
        ] {
            if self.has_mesh() {
                advance(
                    |u| self.mesh_distance_m(which, &at(u)).unwrap_or(f64::INFINITY),
                    v,
                    c,
                )
                .map_err(|e| too_close(mesh_pair, e))?;
            }
            if !self.walls.is_empty() {
                advance(
                    |u| self.wall_distance_m(which, &at(u)).unwrap_or(f64::INFINITY),
                    v,
                    c,
                )
                .map_err(|e| too_close(wall_pair, e))?;
            }
        }
        // the two housings
        if !pair_along {
            let d = self.housings_distance_m(&to.camera, &to.light);
            return if d >= c {
                Ok(())
            } else {
                Err(too_close(Pair::CameraLight, (1.0, d)))
            };
        }
        let pair = |cs: &DeviceState, ls: &DeviceState| self.housings_distance_m(cs, ls);
        if timing == Timing::Together || vc == 0.0 || vl == 0.0 {
            return advance(|u| pair(&cam(u), &led(u)), vc + vl, c)
                .map_err(|e| too_close(Pair::CameraLight, e));
        }
        // independent: sample the slower carriage, advance along the other
        let (v_slow, v_fast) = if vc <= vl { (vc, vl) } else { (vl, vc) };
        let n = (v_slow / (0.5 * c)).ceil().max(1.0) as usize;
        let margin = v_slow / (2.0 * n as f64);
        for j in 0..=n {
            let t = j as f64 / n as f64;
            let r = if vc <= vl {
                let cs = cam(t);
                advance(|u| pair(&cs, &led(u)), v_fast, c + margin)
            } else {
                let ls = led(t);
                advance(|u| pair(&cam(u), &ls), v_fast, c + margin)
            };
            r.map_err(|e| too_close(Pair::CameraLight, e))?;
        }
        Ok(())
    }
}
