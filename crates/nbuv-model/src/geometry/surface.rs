//! A surface to image: a mesh plus its (ground-truth) albedo.

use std::fmt;
use std::sync::Arc;

use crate::geometry::mesh::Mesh;
use crate::math::Vec3;

/// Lambertian albedo over a surface, in [0, 1].
#[derive(Clone)]
pub enum Albedo {
    /// The same albedo everywhere.
    Uniform(f64),
    /// One value per face, indexed like [`Mesh::faces`].
    PerFace(Arc<Vec<f64>>),
    /// A procedural texture evaluated at world points (metres), with a name
    /// for reports. Used by the built-in scenes for fine ground-truth detail.
    Procedural {
        name: String,
        f: Arc<dyn Fn(Vec3) -> f64 + Send + Sync>,
    },
}

impl fmt::Debug for Albedo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Albedo::Uniform(v) => write!(f, "Uniform({v})"),
            Albedo::PerFace(v) => write!(f, "PerFace({} faces)", v.len()),
            Albedo::Procedural { name, .. } => write!(f, "Procedural({name})"),
        }
    }
}

impl Albedo {
    /// Albedo at world point `p` on face `face`.
    #[inline]
    pub fn at(&self, p: Vec3, face: u32) -> f64 {
        match self {
            Albedo::Uniform(v) => *v,
            Albedo::PerFace(v) => v[face as usize],
            Albedo::Procedural { f, .. } => f(p),
        }
    }
}

/// A mesh and its albedo.
#[derive(Debug, Clone)]
pub struct Surface {
    pub mesh: Mesh,
    pub albedo: Albedo,
}

impl Surface {
    pub fn new(mesh: Mesh, albedo: Albedo) -> Self {
        Surface { mesh, albedo }
    }

    /// Mean albedo of face `f`, by a 16-point rule over the triangle
    /// (exact for linear albedo; a good estimate for textures finer than a
    /// face is the mean of the texels, which the estimator works with).
    pub fn face_mean_albedo(&self, f: usize) -> f64 {
        match &self.albedo {
            Albedo::Uniform(v) => *v,
            Albedo::PerFace(v) => v[f],
            Albedo::Procedural { f: func, .. } => {
                let [a, b, c] = self.mesh.triangle(f);
                mean_over_triangle(|u, v| func(a + (b - a) * u + (c - a) * v))
            }
        }
    }
}

/// The mean of `f(u, v)` over the triangle `u, v >= 0, u + v <= 1`
/// (`point = a + (b - a) u + (c - a) v`), by its subdivision into 16
/// congruent triangles, each at its centroid (exact for linear `f`).
pub fn mean_over_triangle(f: impl Fn(f64, f64) -> f64) -> f64 {
    let n = 4;
    let nn = n as f64;
    let mut s = 0.0;
    let mut count = 0;
    for i in 0..n {
        for j in 0..(n - i) {
            let (fi, fj) = (i as f64, j as f64);
            // upward triangle centroid
            s += f((fi + 1.0 / 3.0) / nn, (fj + 1.0 / 3.0) / nn);
            count += 1;
            if i + j + 1 < n {
                s += f((fi + 2.0 / 3.0) / nn, (fj + 2.0 / 3.0) / nn);
                count += 1;
            }
        }
    }
    s / count as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn face_mean_of_linear_albedo_is_centroid_value() {
        let m = Mesh::new(
            vec![
                Vec3::ZERO,
                Vec3::new(1.0, 0.0, 0.0),
                Vec3::new(0.0, 1.0, 0.0),
            ],
            vec![[0, 1, 2]],
            "t",
        )
        .unwrap();
        let s = Surface::new(
            m,
            Albedo::Procedural {
                name: "ramp".into(),
                f: Arc::new(|p: Vec3| 0.2 + 0.3 * p.x + 0.1 * p.y),
            },
        );
        let expect = 0.2 + 0.3 / 3.0 + 0.1 / 3.0;
        assert!((s.face_mean_albedo(0) - expect).abs() < 1e-12);
    }
}
