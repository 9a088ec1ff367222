//! What the planner knows before it moves: the mesh, the medium, the
//! sensor, the camera's intrinsics, the light's cone and intensity, the
//! operating-point albedo and the desired resolution. A view is a camera
//! pose and a light state.

use crate::estimate::QualityParams;
use crate::geometry::{Bvh, Camera, Intrinsics, Pose, SpotLight, Surface};
use crate::math::Vec3;
use crate::optics::{Medium, Sensor};

/// One camera pose and one light state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// Camera centre, world metres.
    pub camera_position_m: Vec3,
    /// Unit optical axis (world).
    pub camera_forward: Vec3,
    /// World direction of the image top (made orthogonal to the axis; if
    /// parallel to it, world +y, then +x, is used).
    pub camera_up: Vec3,
    /// The light (position, aim, cone, intensity).
    pub light: SpotLight,
}

impl View {
    /// The camera pose: looking along `camera_forward`, image top toward
    /// `camera_up`.
    pub fn camera_pose(&self) -> Pose {
        Pose::looking(self.camera_position_m, self.camera_forward, self.camera_up)
    }

    /// The camera with intrinsics `k`.
    pub fn camera(&self, k: Intrinsics) -> Camera {
        Camera::new(k, self.camera_pose())
    }
}

/// The planner's model of the scan.
pub struct ScanModel<'a> {
    /// Mesh (and, for simulations, ground-truth albedo; the planner itself
    /// only uses the mesh).
    pub surface: &'a Surface,
    pub bvh: &'a Bvh,
    pub medium: Medium,
    pub sensor: Sensor,
    /// Camera intrinsics of the frames.
    pub intrinsics: Intrinsics,
    /// Operating-point albedo rho_bar.
    pub rho_bar: f64,
    /// R_min and eta.
    pub quality: QualityParams,
    /// lambda_k = A_k R_min per face.
    pub lambda: Vec<f64>,
}

impl<'a> ScanModel<'a> {
    /// A model; lambda follows from the mesh and `quality`.
    pub fn new(
        surface: &'a Surface,
        bvh: &'a Bvh,
        medium: Medium,
        sensor: Sensor,
        intrinsics: Intrinsics,
        rho_bar: f64,
        quality: QualityParams,
    ) -> Self {
        let lambda = surface
            .mesh
            .areas_m2()
            .iter()
            .map(|&a| quality.lambda(a))
            .collect();
        ScanModel {
            surface,
            bvh,
            medium,
            sensor,
            intrinsics,
            rho_bar,
            quality,
            lambda,
        }
    }

    /// The model the unit tests use: beta 5 /m, g 0.6, the default sensor,
    /// rho_bar 0.5, R_min 1e4 px/m^2.
    #[cfg(test)]
    pub(crate) fn for_tests(surface: &'a Surface, bvh: &'a Bvh, intrinsics: Intrinsics) -> Self {
        ScanModel::new(
            surface,
            bvh,
            Medium::new(5.0, 0.6),
            Sensor::default(),
            intrinsics,
            0.5,
            QualityParams::new(1e4),
        )
    }

    /// Number of faces.
    pub fn faces(&self) -> usize {
        self.lambda.len()
    }
}

/// R_min for a camera with intrinsics `k` looking straight down from
/// `altitude_m` at a flat floor, times `fraction`: the nadir resolution is
/// `(fx / altitude) (fy / altitude)` px/m^2.
pub fn r_min_from_nadir(k: &Intrinsics, altitude_m: f64, fraction: f64) -> f64 {
    fraction * (k.fx / altitude_m) * (k.fy / altitude_m)
}
