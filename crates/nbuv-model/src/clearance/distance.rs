//! The clearances of one pose: between the two housings, from each housing
//! to the scene's mesh and to the tank's walls (parry's distance query;
//! 0 where solids touch or overlap).

use parry3d_f64::math::Pose as PPose;
use parry3d_f64::query;
use parry3d_f64::shape::SharedShape;

use super::pose::{housing_pose, is_finite};
use super::{ClearanceError, ClearanceModel, DeviceState, Pair, RigState};

/// One of the two devices.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Device {
    Camera,
    Light,
}

/// Distance between two placed shapes, m; a pair parry cannot measure
/// counts as touching (never as clear).
fn dist(p1: &PPose, g1: &SharedShape, p2: &PPose, g2: &SharedShape) -> f64 {
    query::distance(p1, g1.as_ref(), p2, g2.as_ref()).map_or(0.0, |d| d.distance.max(0.0))
}

impl ClearanceModel {
    fn housing(&self, which: Device) -> (&super::Housing, &SharedShape) {
        match which {
            Device::Camera => (&self.camera, &self.camera_shape),
            Device::Light => (&self.light, &self.light_shape),
        }
    }

    /// Distance between the camera's and the LED's housings, m.
    pub fn housings_distance_m(&self, camera: &DeviceState, light: &DeviceState) -> f64 {
        dist(
            &housing_pose(&self.camera, camera),
            &self.camera_shape,
            &housing_pose(&self.light, light),
            &self.light_shape,
        )
    }

    /// Distance from a housing to the scene's mesh, m (`None`: no mesh).
    pub fn mesh_distance_m(&self, which: Device, d: &DeviceState) -> Option<f64> {
        let mesh = self.mesh.as_ref()?;
        let (h, g) = self.housing(which);
        Some(dist(&housing_pose(h, d), g, &PPose::IDENTITY, mesh))
    }

    /// Distance from a housing to the nearest wall or the floor of the
    /// tank, m (`None`: no tank).
    pub fn wall_distance_m(&self, which: Device, d: &DeviceState) -> Option<f64> {
        if self.walls.is_empty() {
            return None;
        }
        let (h, g) = self.housing(which);
        let p = housing_pose(h, d);
        self.walls
            .iter()
            .map(|(wp, w)| dist(&p, g, wp, w))
            .reduce(f64::min)
    }

    /// Whether pose `s` keeps every pair at least the clearance apart.
    pub fn check_pose(&self, s: &RigState) -> Result<(), ClearanceError> {
        for (name, d) in [("camera", &s.camera), ("LED", &s.light)] {
            if !is_finite(d) {
                return Err(ClearanceError::NotFinite(format!(
                    "{name} at {:?}, direction {:?}",
                    d.position_m, d.direction
                )));
            }
        }
        let c = self.clearance_m;
        let too_close = |pair, distance_m| ClearanceError::TooClose {
            pair,
            distance_m,
            clearance_m: c,
            at: 1.0,
        };
        let d = self.housings_distance_m(&s.camera, &s.light);
        if d < c {
            return Err(too_close(Pair::CameraLight, d));
        }
        for (which, dev, mesh_pair, wall_pair) in [
            (
                Device::Camera,
                &s.camera,
                Pair::CameraMesh,
                Pair::CameraWall,
            ),
            (Device::Light, &s.light, Pair::LightMesh, Pair::LightWall),
        ] {
            if let Some(d) = self.mesh_distance_m(which, dev).filter(|&d| d < c) {
                return Err(too_close(mesh_pair, d));
            }
            if let Some(d) = self.wall_distance_m(which, dev).filter(|&d| d < c) {
                return Err(too_close(wall_pair, d));
            }
        }
        Ok(())
    }
}
