//! Ray-triangle intersection and the brute-force reference caster.
//!
//! [`crate::geometry::bvh::Bvh`] is the fast caster; this module holds the
//! shared ray and hit types and an O(faces) reference that tests compare
//! the BVH against.

use crate::geometry::mesh::Mesh;
use crate::math::Vec3;

/// A ray `origin + t * dir`, `dir` a unit vector, `t` in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    pub origin: Vec3,
    pub dir: Vec3,
}

impl Ray {
    pub fn new(origin: Vec3, dir: Vec3) -> Self {
        Ray { origin, dir }
    }
    #[inline]
    pub fn at(&self, t: f64) -> Vec3 {
        self.origin + self.dir * t
    }
}

/// The nearest intersection of a ray with a mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the ray, metres.
    pub t: f64,
    /// Index of the face hit, into [`Mesh::faces`]. Always the mesh's own
    /// index, whichever side was hit.
    pub face: u32,
    /// Barycentric coordinates of the hit: p = (1-u-v) v0 + u v1 + v v2.
    pub u: f64,
    pub v: f64,
    /// True if the ray hit the face's front side (`dir . normal < 0`).
    pub front: bool,
}

/// Tolerance on barycentric coordinates in [`intersect_triangle`].
pub const BARY_EPS: f64 = 1e-10;

/// Möller–Trumbore intersection of a ray with triangle (a, b, c), both sides.
/// Returns (t, u, v, front) for `t_min < t < t_max`.
#[inline]
pub fn intersect_triangle(
    ray: &Ray,
    a: Vec3,
    b: Vec3,
    c: Vec3,
    t_min: f64,
    t_max: f64,
) -> Option<(f64, f64, f64, bool)> {
    let e1 = b - a;
    let e2 = c - a;
    let p = ray.dir.cross(e2);
    let det = e1.dot(p);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let inv = 1.0 / det;
    let s = ray.origin - a;
    // A small tolerance on the barycentric bounds closes the cracks that
    // rounding opens along shared edges (a closest-hit query does not mind
    // the overlap it creates).
    let u = s.dot(p) * inv;
    if !(-BARY_EPS..=1.0 + BARY_EPS).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = ray.dir.dot(q) * inv;
    if v < -BARY_EPS || u + v > 1.0 + BARY_EPS {
        return None;
    }
    let t = e2.dot(q) * inv;
    if t > t_min && t < t_max {
        // det = e1 . (dir x e2) = -dir . (e1 x e2): det > 0 means front.
        Some((t, u, v, det > 0.0))
    } else {
        None
    }
}

/// Nearest hit by testing every face: the reference for the BVH.
pub fn cast_brute_force(mesh: &Mesh, ray: &Ray, t_max: f64) -> Option<Hit> {
    let mut best: Option<Hit> = None;
    let mut t_best = t_max;
    for f in 0..mesh.face_count() {
        let [a, b, c] = mesh.triangle(f);
        if let Some((t, u, v, front)) = intersect_triangle(ray, a, b, c, 0.0, t_best) {
            t_best = t;
            best = Some(Hit {
                t,
                face: f as u32,
                u,
                v,
                front,
            });
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hits_front_and_back() {
        let m = Mesh::new(
            vec![
                Vec3::new(-1.0, -1.0, 0.0),
                Vec3::new(1.0, -1.0, 0.0),
                Vec3::new(0.0, 1.0, 0.0),
            ],
            vec![[0, 1, 2]],
            "tri",
        )
        .unwrap();
        let down = Ray::new(Vec3::new(0.0, 0.0, 1.0), -Vec3::Z);
        let h = cast_brute_force(&m, &down, 10.0).unwrap();
        assert!((h.t - 1.0).abs() < 1e-12 && h.front && h.face == 0);
        let up = Ray::new(Vec3::new(0.0, 0.0, -2.0), Vec3::Z);
        let h = cast_brute_force(&m, &up, 10.0).unwrap();
        assert!((h.t - 2.0).abs() < 1e-12 && !h.front && h.face == 0);
        assert!(cast_brute_force(&m, &up, 1.5).is_none());
        let miss = Ray::new(Vec3::new(5.0, 0.0, 1.0), -Vec3::Z);
        assert!(cast_brute_force(&m, &miss, 10.0).is_none());
    }
}
