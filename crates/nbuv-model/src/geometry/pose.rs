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

    /// A camera pose from its centre and `R_world_from_cam` (rows as
    /// written: `world = R cam + position`), the camera frame OpenCV's (x
    /// right, y down, z forward). The matrix must be a rotation: finite,
    /// orthonormal to 1e-6 and of determinant +1; the message says which
    /// test failed.
    pub fn from_r_world_from_cam(rows: [[f64; 3]; 3], position: Vec3) -> Result<Pose, String> {
        if rows.iter().flatten().any(|v| !v.is_finite()) {
            return Err(format!("must be finite, got {rows:?}"));
        }
        if !position.is_finite() {
            return Err(format!("the position must be finite, got {position:?}"));
        }
        let r = Mat3::from_rows(
            Vec3::from_array(rows[0]),
            Vec3::from_array(rows[1]),
            Vec3::from_array(rows[2]),
        );
        let rtr = r.transpose().mul_mat(&r);
        let off = (0..3)
            .flat_map(|i| (0..3).map(move |j| (i, j)))
            .map(|(i, j)| (rtr.rows[i][j] - f64::from(u8::from(i == j))).abs())
            .fold(0.0, f64::max);
        if off > 1e-6 {
            return Err(format!(
                "is not a rotation: R^T R differs from the identity by {off:.2e} \
                 (its columns must be the camera's x right, y down, z forward axes in world coordinates)"
            ));
        }
        if r.determinant() < 0.0 {
            return Err(
                "is a reflection (determinant -1): the camera frame is x right, y down, z forward"
                    .into(),
            );
        }
        Ok(Pose::new(r, position))
    }

    /// The image top's world direction (the camera's -y axis).
    pub fn up(&self) -> Vec3 {
        -self.rotation.col(1)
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

    #[test]
    fn r_world_from_cam_is_taken_as_written_and_checked() {
        // straight down, image top toward world +y: x_cam = +x, y_cam = -y
        let rows = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]];
        let p = Pose::from_r_world_from_cam(rows, Vec3::new(0.0, 0.0, 0.2)).unwrap();
        let q = Pose::look_at(Vec3::new(0.0, 0.0, 0.2), Vec3::ZERO, Vec3::Y);
        assert!((p.rotation.col(0) - q.rotation.col(0)).norm() < 1e-15);
        assert!((p.rotation.col(1) - q.rotation.col(1)).norm() < 1e-15);
        assert!((p.up() - Vec3::Y).norm() < 1e-15);
        // a world point 5 cm along +x lies along the camera's +x
        let local = p.to_local(Vec3::new(0.05, 0.0, 0.0));
        assert!((local - Vec3::new(0.05, 0.0, 0.2)).norm() < 1e-15);
        let e = Pose::from_r_world_from_cam(
            [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]],
            Vec3::ZERO,
        )
        .unwrap_err();
        assert!(e.contains("reflection"), "{e}");
        let e = Pose::from_r_world_from_cam(
            [[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            Vec3::ZERO,
        )
        .unwrap_err();
        assert!(e.contains("not a rotation"), "{e}");
        let e = Pose::from_r_world_from_cam(
            [[f64::NAN, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            Vec3::ZERO,
        )
        .unwrap_err();
        assert!(e.contains("finite"), "{e}");
    }
}
