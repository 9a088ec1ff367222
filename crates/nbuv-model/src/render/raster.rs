//! Exact rasterisation of a mesh through a pinhole: for a set of sample
//! directions `(x, y, 1)` of a local frame (z forward), the nearest triangle
//! each sample's ray meets. A central projection maps triangles to
//! triangles, so testing a sample's normalised coordinate against the
//! projected triangle's edge functions is the ray-triangle test; the hit
//! distance comes from the triangle's plane. Triangles crossing the near
//! plane are clipped. The light's distance map and the camera's primary
//! visibility both use it.

use rayon::prelude::*;

use crate::geometry::{Mesh, Pose};
use crate::math::{ceil_f64, floor_f64, Vec3};

/// Near plane of the local frame, metres: geometry closer than this to the
/// frame's xy plane is clipped.
pub const NEAR_M: f64 = 1e-6;

/// A (clipped) triangle projected on the plane z = 1 of a local frame.
#[derive(Debug, Clone)]
pub struct Projected {
    /// Edge functions `a x + b y + c`, non-negative inside (orientation
    /// folded in).
    edges: [(f64, f64, f64); 3],
    /// Plane of the unclipped triangle in the local frame: n . q = d, n
    /// along the face's front normal.
    n: Vec3,
    d: f64,
    /// Face index in the mesh.
    pub face: u32,
    /// Bounds on the projection plane: (x_min, x_max, y_min, y_max).
    pub bounds: (f64, f64, f64, f64),
}

impl Projected {
    /// If the ray through (x, y, 1) meets the triangle: the depth z of the
    /// hit along the local z axis (the distance along the unit ray is
    /// `z |(x, y, 1)|`, so for one sample z orders hits like distance) and
    /// whether it meets the front side.
    #[inline]
    pub fn hit(&self, x: f64, y: f64) -> Option<(f64, bool)> {
        for &(a, b, c) in &self.edges {
            if a * x + b * y + c < 0.0 {
                return None;
            }
        }
        let dir = Vec3::new(x, y, 1.0);
        let denom = self.n.dot(dir);
        if denom == 0.0 {
            return None;
        }
        let z = self.d / denom;
        (z > 0.0).then_some((z, denom < 0.0))
    }
}

/// Project every face of `mesh` into `frame`, clipping at the near plane.
pub fn project_mesh(mesh: &Mesh, frame: &Pose) -> Vec<Projected> {
    (0..mesh.face_count())
        .into_par_iter()
        .flat_map_iter(|f| project_triangle(f, mesh.triangle(f).map(|v| frame.to_local(v))))
        .collect()
}

/// The projected (clipped) parts of face `f` with local corners `[a, b, c]`.
fn project_triangle(f: usize, [a, b, c]: [Vec3; 3]) -> impl Iterator<Item = Projected> {
    let n = (b - a).cross(c - a);
    let d = n.dot(a);
    let (parts, count) = clip_near([a, b, c]);
    parts
        .into_iter()
        .take(count)
        .filter_map(move |poly| project_part(f, n, d, poly))
}

/// Bounds on the projection plane: `(x_min, x_max, y_min, y_max)`.
pub type Bounds2 = (f64, f64, f64, f64);

/// The corners of `poly` (in front of the near plane) projected on z = 1,
/// and their bounds.
#[inline]
fn project_points(poly: &[Vec3; 3]) -> ([(f64, f64); 3], Bounds2) {
    let p = poly.map(|q| (q.x / q.z, q.y / q.z));
    (p, bounds_of(&p))
}

/// Bounds `(x_min, x_max, y_min, y_max)` of three points.
#[inline]
fn bounds_of(p: &[(f64, f64); 3]) -> Bounds2 {
    (
        p[0].0.min(p[1].0).min(p[2].0),
        p[0].0.max(p[1].0).max(p[2].0),
        p[0].1.min(p[1].1).min(p[2].1),
        p[0].1.max(p[1].1).max(p[2].1),
    )
}

/// One clipped part `poly` (in front of the near plane) of face `f`, whose
/// unclipped plane is `n . q = d`.
#[inline]
fn project_part(f: usize, n: Vec3, d: f64, poly: [Vec3; 3]) -> Option<Projected> {
    let (p, bounds) = project_points(&poly);
    finish_part(f, n, d, p, bounds)
}

/// The projected part from its projected corners `p` and their `bounds`
/// (`None` if degenerate).
#[inline]
fn finish_part(
    f: usize,
    n: Vec3,
    d: f64,
    p: [(f64, f64); 3],
    bounds: Bounds2,
) -> Option<Projected> {
    let area2 = (p[1].0 - p[0].0) * (p[2].1 - p[0].1) - (p[2].0 - p[0].0) * (p[1].1 - p[0].1);
    if !area2.is_finite() || area2 == 0.0 {
        return None;
    }
    // (b - a) x (q - a) for edge a -> b, as a x + b y + c
    let sign = area2.signum();
    let edge = |a: (f64, f64), b: (f64, f64)| {
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        (-dy * sign, dx * sign, (dy * a.0 - dx * a.1) * sign)
    };
    Some(Projected {
        edges: [edge(p[1], p[2]), edge(p[2], p[0]), edge(p[0], p[1])],
        n,
        d,
        face: f as u32,
        bounds,
    })
}

/// [`project_mesh`] restricted to the triangles that can meet a ray
/// through `(x, y, 1)` with `(x, y)` in `window = (x_min, x_max, y_min,
/// y_max)` on the projection plane: a face whose three corners lie beyond
/// one side plane of that frustum (or behind the near plane) is left out
/// before it is clipped and projected, and a projected part whose bounds
/// miss the window after. Rasterising samples inside the window gives the
/// same result as with [`project_mesh`].
pub fn project_mesh_in_frustum(
    mesh: &Mesh,
    frame: &Pose,
    window: (f64, f64, f64, f64),
) -> Vec<Projected> {
    let local = frustum_vertices(mesh, frame, window);
    // chunks of faces into plain vectors: fewer moves of the 144-byte
    // triangles than a flattening parallel collect
    const CHUNK: usize = 4096;
    let faces = mesh.faces();
    let parts: Vec<Vec<Projected>> = faces
        .par_chunks(CHUNK)
        .enumerate()
        .map(|(c, chunk)| {
            let mut out = Vec::new();
            for (k, face) in chunk.iter().enumerate() {
                project_face_in_frustum(
                    c * CHUNK + k,
                    face,
                    &local,
                    window,
                    |_| Some(()),
                    |t, ()| out.push(t),
                );
            }
            out
        })
        .collect();
    parts.concat()
}

/// A mesh vertex in a frame's local coordinates, with its projection on
/// z = 1 (meaningful in front of the near plane) and the frustum planes it
/// lies beyond (bits: near, +x, -x, +y, -y).
#[derive(Debug, Clone, Copy)]
pub(crate) struct LocalVertex {
    q: Vec3,
    p: (f64, f64),
    code: u8,
}

/// Each vertex of `mesh` in `frame`'s local coordinates (see
/// [`LocalVertex`]) against the frustum of `window`.
pub(crate) fn frustum_vertices(
    mesh: &Mesh,
    frame: &Pose,
    window: (f64, f64, f64, f64),
) -> Vec<LocalVertex> {
    mesh.vertices()
        .par_iter()
        .with_min_len(4096)
        .map(|&v| local_vertex(frame, window, v))
        .collect()
}

/// How far local point `q` lies beyond each plane of the frustum of
/// `window` (near, +x, -x, +y, -y; positive: beyond).
#[inline]
fn beyond_planes(q: Vec3, (x0, x1, y0, y1): (f64, f64, f64, f64)) -> [f64; 5] {
    [
        NEAR_M - q.z,
        q.x - x1 * q.z,
        x0 * q.z - q.x,
        q.y - y1 * q.z,
        y0 * q.z - q.y,
    ]
}

/// World point `v` as a [`LocalVertex`] of `frame` against the frustum of
/// `window`.
#[inline]
pub(crate) fn local_vertex(frame: &Pose, window: (f64, f64, f64, f64), v: Vec3) -> LocalVertex {
    let q = frame.to_local(v);
    let code = beyond_planes(q, window)
        .iter()
        .enumerate()
        .fold(0u8, |c, (k, &d)| c | ((d > 0.0) as u8) << k);
    LocalVertex {
        q,
        p: (q.x / q.z, q.y / q.z),
        code,
    }
}

/// Whether the world box `lo..hi` lies wholly beyond one plane of the
/// frustum of `window` in `frame` (near plane included), by a margin far
/// above rounding: then every face inside it is beyond that plane too, and
/// [`project_face_in_frustum`] would drop each one.
pub(crate) fn box_outside_frustum(
    frame: &Pose,
    window: (f64, f64, f64, f64),
    lo: Vec3,
    hi: Vec3,
) -> bool {
    const MARGIN: f64 = 1e-9;
    let mut beyond = [true; 5];
    for k in 0..8 {
        let c = Vec3::new(
            if k & 1 == 0 { lo.x } else { hi.x },
            if k & 2 == 0 { lo.y } else { hi.y },
            if k & 4 == 0 { lo.z } else { hi.z },
        );
        let out = beyond_planes(frame.to_local(c), window);
        for (b, v) in beyond.iter_mut().zip(out) {
            *b &= v > MARGIN;
        }
    }
    beyond.iter().any(|&b| b)
}

/// The projected parts of face `f` (corner indices `face`, local corners
/// and codes in `local` from [`frustum_vertices`]) that can meet a ray of
/// `window` and whose bounds `keep` accepts, passed to `emit` with what
/// `keep` made of them: none if its corners all lie beyond one plane of the
/// frustum, and only parts whose bounds overlap the window. `keep` sees a
/// part's bounds before the rest of it is set up (most small faces of a
/// fine mesh meet no sample).
#[inline]
pub(crate) fn project_face_in_frustum<K>(
    f: usize,
    face: &[u32; 3],
    local: &[LocalVertex],
    (x0, x1, y0, y1): (f64, f64, f64, f64),
    keep: impl Fn(&Bounds2) -> Option<K>,
    mut emit: impl FnMut(Projected, K),
) {
    let [a, b, d] = face.map(|i| local[i as usize]);
    if a.code & b.code & d.code != 0 {
        return;
    }
    let wanted = |bounds: &Bounds2| {
        let (a0, a1, b0, b1) = *bounds;
        if a1 < x0 || a0 > x1 || b1 < y0 || b0 > y1 {
            None
        } else {
            keep(bounds)
        }
    };
    if (a.code | b.code | d.code) & 1 == 0 {
        // wholly in front of the near plane: no clipping, and the corners'
        // projections are at hand
        let p = [a.p, b.p, d.p];
        let bounds = bounds_of(&p);
        let Some(k) = wanted(&bounds) else {
            return;
        };
        let n = (b.q - a.q).cross(d.q - a.q);
        if let Some(t) = finish_part(f, n, n.dot(a.q), p, bounds) {
            emit(t, k);
        }
    } else {
        for t in project_triangle(f, [a.q, b.q, d.q]) {
            if let Some(k) = wanted(&t.bounds) {
                emit(t, k);
            }
        }
    }
}

/// A sample grid whose coordinates are affine in the indices:
/// sample (i, j) is at `(x0 + i dx, y0 + j dy)` up to rounding, `dx > 0`.
/// Lets the rasteriser narrow each row of a triangle's rectangle to the
/// samples its edges can contain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AffineGrid {
    pub x0: f64,
    pub dx: f64,
    pub y0: f64,
    pub dy: f64,
}

impl AffineGrid {
    /// The inclusive range of sample columns in `[i0, i1]` that may lie
    /// inside triangle `t` on row `j` (conservative: every sample in it is
    /// still tested exactly), or `None`.
    #[inline]
    fn row_span(&self, t: &Projected, j: usize, i0: usize, i1: usize) -> Option<(usize, usize)> {
        let y = self.y0 + j as f64 * self.dy;
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        for &(a, b, c) in &t.edges {
            // a x + b y + c >= 0, loosened far beyond the rounding of the
            // samples' coordinates (normalised coordinates are O(1))
            let tol = 1e-9 * (a.abs() + b.abs() + c.abs());
            let rest = b * y + c + tol;
            if a > 0.0 {
                lo = lo.max(-rest / a);
            } else if a < 0.0 {
                hi = hi.min(-rest / a);
            } else if rest < 0.0 {
                return None;
            }
        }
        // (a NaN bound fails this too)
        if lo.partial_cmp(&hi).is_none_or(|o| o.is_gt()) {
            return None;
        }
        let to_i = |x: f64| (x - self.x0) / self.dx;
        let (ul, uh) = (floor_f64(to_i(lo)), ceil_f64(to_i(hi)));
        let a = if ul > i0 as f64 { ul as usize } else { i0 };
        if uh < a as f64 {
            return None;
        }
        let b = if uh < i1 as f64 { uh as usize } else { i1 };
        (a <= b).then_some((a, b))
    }
}

/// Rasterise `tris` onto a `w` x `h` grid of samples. `coord(i, j)` is the
/// normalised coordinate of sample (i, j) (`None`: no ray), `span(t)` the
/// inclusive sample rectangle `(i0, i1, j0, j1)` that may contain triangle
/// `t`'s samples (conservative), and each sample keeps the nearest hit as
/// `make(depth_z, face, front)` starting from `empty`; `depth(&T)` reads a
/// kept depth back. Depths are along the local z axis: multiply by
/// `|(x, y, 1)|` for the distance along the ray. `affine`, if the
/// coordinates are affine in the indices, lets rows skip samples outside
/// a triangle without testing them (same result).
#[allow(clippy::too_many_arguments)]
pub fn rasterize<T, C, S, M, D>(
    tris: &[Projected],
    w: usize,
    h: usize,
    coord: C,
    affine: Option<AffineGrid>,
    span: S,
    empty: T,
    make: M,
    depth: D,
) -> Vec<T>
where
    T: Copy + Send + Sync,
    C: Fn(usize, usize) -> Option<(f64, f64)> + Sync,
    S: Fn(&Projected) -> Option<(usize, usize, usize, usize)> + Sync,
    M: Fn(f64, u32, bool) -> T + Sync,
    D: Fn(&T) -> f64 + Sync,
{
    let band = 16usize;
    let nbands = h.div_ceil(band).max(1);
    let spans: Vec<Option<(usize, usize, usize, usize)>> = tris
        .par_iter()
        .map(|t| {
            span(t)
                .map(|(i0, i1, j0, j1)| (i0, i1.min(w - 1), j0, j1.min(h - 1)))
                .filter(|s| s.0 <= s.1 && s.2 <= s.3)
        })
        .collect();
    let mut bins: Vec<Vec<u32>> = vec![Vec::new(); nbands];
    for (k, s) in spans.iter().enumerate() {
        if let Some((_, _, j0, j1)) = *s {
            for bin in bins.iter_mut().take(j1 / band + 1).skip(j0 / band) {
                bin.push(k as u32);
            }
        }
    }
    let mut out = vec![empty; w * h];
    out.par_chunks_mut(w * band)
        .enumerate()
        .for_each(|(b, chunk)| {
            let j_base = b * band;
            for &k in &bins[b] {
                let t = &tris[k as usize];
                let (i0, i1, j0, j1) = spans[k as usize].expect("binned triangles have spans");
                let rows = (i0, i1, j0.max(j_base), j1.min(j_base + band - 1));
                for_each_hit(t, rows, affine.as_ref(), &coord, |i, j, z, front| {
                    let cell = &mut chunk[(j - j_base) * w + i];
                    if z < depth(cell) {
                        *cell = make(z, t.face, front);
                    }
                });
            }
        });
    out
}

/// Every sample `(i, j)` of the inclusive rectangle `(i0, i1, j0, j1)`
/// whose ray meets triangle `t`, with the hit's depth and side, in row
/// order. `affine` narrows each row first (same result).
#[inline]
pub(crate) fn for_each_hit<C>(
    t: &Projected,
    (i0, i1, j0, j1): (usize, usize, usize, usize),
    affine: Option<&AffineGrid>,
    coord: &C,
    mut visit: impl FnMut(usize, usize, f64, bool),
) where
    C: Fn(usize, usize) -> Option<(f64, f64)>,
{
    // narrow rectangles (small triangles) test their few samples directly
    let affine = affine.filter(|_| i1 > i0 + 2);
    for j in j0..=j1 {
        let (i0, i1) = match affine {
            Some(g) => match g.row_span(t, j, i0, i1) {
                Some(r) => r,
                None => continue,
            },
            None => (i0, i1),
        };
        for i in i0..=i1 {
            let Some((x, y)) = coord(i, j) else { continue };
            if let Some((z, front)) = t.hit(x, y) {
                visit(i, j, z, front);
            }
        }
    }
}

/// Clip a local-frame triangle to z >= NEAR_M: up to two triangles, the
/// first `count` of the array.
pub fn clip_near(t: [Vec3; 3]) -> ([[Vec3; 3]; 2], usize) {
    let inside = t.map(|q| q.z >= NEAR_M);
    let none = [[Vec3::ZERO; 3]; 2];
    match inside.iter().filter(|&&b| b).count() {
        3 => ([t, t], 1),
        0 => (none, 0),
        _ => {
            let mut poly = [Vec3::ZERO; 4];
            let mut n = 0;
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                let (ia, ib) = (inside[k], inside[(k + 1) % 3]);
                if ia {
                    poly[n] = a;
                    n += 1;
                }
                if ia != ib {
                    let s = (NEAR_M - a.z) / (b.z - a.z);
                    poly[n] = a + (b - a) * s;
                    n += 1;
                }
            }
            // a triangle cut by a plane leaves 3 or 4 corners
            (
                [[poly[0], poly[1], poly[2]], [poly[0], poly[2], poly[3]]],
                n - 2,
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boxes_beyond_a_frustum_plane_hold_only_vertices_beyond_it() {
        // a mesh's face clusters against frames looking at part of it: a
        // culled cluster's vertices all lie beyond one plane (so each of its
        // faces would be dropped), and clusters are culled at all
        let mesh = crate::scenes::heightfield(
            -0.5,
            -0.4,
            1.0,
            0.8,
            60,
            48,
            |x, y| 0.05 * (9.0 * x).sin() * (7.0 * y).cos(),
            "bumps",
        );
        let window = (-0.3, 0.3, -0.3, 0.3);
        for (pos, aim) in [
            (Vec3::new(0.05, 0.0, 0.3), Vec3::new(0.1, 0.0, -1.0)),
            (Vec3::new(-0.2, 0.1, 0.04), Vec3::new(1.0, 0.2, -0.3)),
        ] {
            let frame = Pose::looking(pos, aim, Vec3::Z);
            let local = frustum_vertices(&mesh, &frame, window);
            let mut culled = 0;
            for cl in mesh.clusters() {
                if !box_outside_frustum(&frame, window, cl.lo, cl.hi) {
                    continue;
                }
                culled += 1;
                let common = cl
                    .vertices
                    .iter()
                    .fold(0x1f, |c, &v| c & local[v as usize].code);
                assert_ne!(common, 0, "a culled cluster has vertices inside");
            }
            assert!(
                culled * 4 > mesh.clusters().len(),
                "{culled} of {} culled",
                mesh.clusters().len()
            );
        }
    }

    #[test]
    fn frustum_culled_projection_rasterises_like_the_full_one() {
        // a bumpy floor seen from a frame tilted so that some faces lie
        // behind it, some cross its near plane and many are outside the
        // frustum
        let mesh = crate::scenes::heightfield(
            -0.5,
            -0.4,
            1.0,
            0.8,
            40,
            32,
            |x, y| 0.05 * (9.0 * x).sin() * (7.0 * y).cos(),
            "bumps",
        );
        for (pos, aim, he) in [
            (Vec3::new(0.05, 0.0, 0.3), Vec3::new(0.1, 0.0, -1.0), 0.4),
            (Vec3::new(-0.2, 0.1, 0.04), Vec3::new(1.0, 0.2, -0.3), 0.7),
        ] {
            let frame = Pose::looking(pos, aim, Vec3::Z);
            let size = 96;
            let texel = 2.0 * he / size as f64;
            let run = |tris: &[Projected]| {
                rasterize(
                    tris,
                    size,
                    size,
                    |i, j| {
                        Some((
                            -he + (i as f64 + 0.5) * texel,
                            -he + (j as f64 + 0.5) * texel,
                        ))
                    },
                    None,
                    |_| Some((0, size - 1, 0, size - 1)),
                    (f64::INFINITY, u32::MAX),
                    |z, f, _| (z, f),
                    |d| d.0,
                )
            };
            let all = project_mesh(&mesh, &frame);
            let culled = project_mesh_in_frustum(&mesh, &frame, (-he, he, -he, he));
            assert!(
                culled.len() < all.len() / 2,
                "{} of {}",
                culled.len(),
                all.len()
            );
            let (a, b) = (run(&all), run(&culled));
            assert!(a.iter().filter(|t| t.1 != u32::MAX).count() > size * size / 2);
            assert_eq!(a, b);
        }
    }

    #[test]
    fn clipping_keeps_the_part_in_front() {
        let t = [
            Vec3::new(0.0, 0.0, -1.0),
            Vec3::new(1.0, 0.0, 1.0),
            Vec3::new(0.0, 1.0, 1.0),
        ];
        let (parts, count) = clip_near(t);
        assert_eq!(count, 2);
        for p in parts {
            for q in p {
                assert!(q.z >= NEAR_M - 1e-15);
            }
        }
    }
}
