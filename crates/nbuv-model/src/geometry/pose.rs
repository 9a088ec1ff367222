//! Rigid poses (camera-to-world), metres.

use crate::math::{Mat3, Vec3};

/// A rigid transform from a local frame to the world frame: `p_world =
/// rotation * p_local + position`. For a camera the local frame is OpenCV's:
/// x right, y down, z along the optical axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Columns are the local axes expressed in world coordinates.
    pub rotation: Mat3,
    /// Origin of the local frame in world coordinates, metres.
    pub position: Vec3,
}

impl Pose {
    pub fn new(rotation: Mat3, position: Vec3) -> Self {
        Pose { rotation, position }
    }

    /// A pose at `eye` whose +z axis points at `target`, with local -y as
    /// close to `up` as possible (OpenCV camera convention). `up` must not be
    /// parallel to the viewing direction; if it is, world +y is used, then +x.
    pub fn look_at(eye: Vec3, target: Vec3, up: Vec3) -> Self {
        let z = (target - eye).normalized();
        let mut x = z.cross(up);
        if x.norm() < 1e-9 {
            x = z.cross(Vec3::Y);
        }
        if x.norm() < 1e-9 {
            x = z.cross(Vec3::X);
        }
        let x = x.normalized();
        let y = z.cross(x);
        Pose::new(Mat3::from_cols(x, y, z), eye)
    }

    /// A pose at `eye` looking along `dir`, see [`Pose::look_at`].
    pub fn looking(eye: Vec3, dir: Vec3, up: Vec3) -> Self {
        Pose::look_at(eye, eye + dir, up)
    }

    /// Local point to world.
    #[inline]
    pub fn to_world(&self, p_local: Vec3) -> Vec3 {
        self.rotation.mul_vec(p_local) + self.position
    }
    /// Local direction to world.
    #[inline]
    pub fn dir_to_world(&self, d_local: Vec3) -> Vec3 {
        self.rotation.mul_vec(d_local)
    }
    /// World point to local.
    #[inline]
    pub fn to_local(&self, p_world: Vec3) -> Vec3 {
        self.rotation.transpose_mul_vec(p_world - self.position)
    }
    /// The local +z axis in world coordinates (a camera's optical axis).
    pub fn forward(&self) -> Vec3 {
        self.rotation.col(2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn look_down_maps_image_top_to_world_plus_y() {
        let p = Pose::look_at(Vec3::new(0.1, 0.2, 0.5), Vec3::new(0.1, 0.2, 0.0), Vec3::Y);
        assert!((p.forward() - (-Vec3::Z)).norm() < 1e-12);
        // image x to world +x, image y (down) to world -y
        assert!((p.dir_to_world(Vec3::X) - Vec3::X).norm() < 1e-12);
        assert!((p.dir_to_world(Vec3::Y) + Vec3::Y).norm() < 1e-12);
        let q = Vec3::new(0.3, -0.1, 0.05);
        assert!((p.to_local(p.to_world(q)) - q).norm() < 1e-12);
        assert!((p.rotation.determinant() - 1.0).abs() < 1e-12);
    }
}
