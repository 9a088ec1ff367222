//! Bounding-volume hierarchy over a mesh's faces for fast ray casting.

use crate::geometry::mesh::Mesh;
use crate::geometry::raycast::{cast_brute_force, Hit, Ray};

/// Ray caster over one mesh. (Interim: brute force until the BVH lands.)
#[derive(Debug, Clone)]
pub struct Bvh {
    mesh: Mesh,
}

impl Bvh {
    pub fn new(mesh: &Mesh) -> Self {
        Bvh { mesh: mesh.clone() }
    }
    pub fn mesh(&self) -> &Mesh {
        &self.mesh
    }
    /// Nearest hit with `0 < t < t_max`.
    pub fn cast(&self, ray: &Ray, t_max: f64) -> Option<Hit> {
        cast_brute_force(&self.mesh, ray, t_max)
    }
    /// Whether anything is hit with `0 < t < t_max`.
    pub fn occluded(&self, ray: &Ray, t_max: f64) -> bool {
        self.cast(ray, t_max).is_some()
    }
}
