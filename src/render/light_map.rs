//! The light's distance map: for a grid of directions inside the cone, the
//! distance from the light to the first mesh surface. It answers the
//! volumetric shadow `vis(z, l)` for points of water and classifies surface
//! points as lit, leaving only the ambiguous ones (near shadow edges) to an
//! exact shadow ray.
//!
//! Directions are laid out on the gnomonic plane z = 1 of the light's frame
//! (z along the aim direction), where triangles stay triangles, so the map
//! is filled by exact rasterisation: texel centre rays are tested against
//! each projected triangle with edge functions and the hit distance is
//! computed on the triangle's plane.

use rayon::prelude::*;

use crate::geometry::{Bvh, Mesh, Pose, Ray, SpotLight};
use crate::math::Vec3;
use crate::optics::LightVisibility;

/// Distance map from the light.
#[derive(Debug, Clone)]
pub struct LightMap {
    frame: Pose,
    position: Vec3,
    /// Half-extent of the map on the gnomonic plane.
    half_extent: f64,
    size: usize,
    /// Distance to the first surface along each texel's centre ray, metres
    /// (infinite where the ray escapes).
    dist_m: Vec<f32>,
    /// Minimum of `dist_m` over each BLOCK x BLOCK block (and its one-block
    /// neighbourhood): a point nearer to the light than that is lit without
    /// a look at the fine map. Small enough to stay in cache.
    block_min_m: Vec<f32>,
    blocks: usize,
}

/// Side of a block of the coarse minimum map, texels.
const BLOCK: usize = 16;

/// Near plane in the light frame, metres: geometry closer than this to the
/// light's plane is clipped.
const NEAR_M: f64 = 1e-6;

impl LightMap {
    /// Rasterise `mesh` into a `size` x `size` map covering the cone.
    pub fn build(light: &SpotLight, mesh: &Mesh, size: usize) -> Self {
        let size = size.max(8);
        let frame = Pose::looking(light.position, light.direction, Vec3::Z);
        let half_extent = light.half_angle_rad.tan() * 1.02 + 1e-9;
        let texel = 2.0 * half_extent / size as f64;
        // Project and clip every triangle once.
        let tris: Vec<ProjTri> = (0..mesh.face_count())
            .into_par_iter()
            .flat_map_iter(|f| {
                let [a, b, c] = mesh.triangle(f);
                let la = frame.to_local(a);
                let lb = frame.to_local(b);
                let lc = frame.to_local(c);
                let n = (lb - la).cross(lc - la);
                let plane_d = n.dot(la);
                clip_near([la, lb, lc]).into_iter().filter_map(move |poly| {
                    ProjTri::new(poly, n, plane_d, half_extent, texel, size)
                })
            })
            .collect();
        // Bin triangles by row band so rows can be filled in parallel.
        let band = 16usize;
        let nbands = size.div_ceil(band);
        let mut bins: Vec<Vec<u32>> = vec![Vec::new(); nbands];
        for (k, t) in tris.iter().enumerate() {
            let (b0, b1) = (t.j0 / band, (t.j1 / band).min(nbands - 1));
            for bin in bins.iter_mut().take(b1 + 1).skip(b0) {
                bin.push(k as u32);
            }
        }
        let mut dist_m = vec![f32::INFINITY; size * size];
        dist_m
            .par_chunks_mut(size * band)
            .enumerate()
            .for_each(|(b, chunk)| {
                let j_base = b * band;
                for &k in &bins[b] {
                    let t = &tris[k as usize];
                    let ja = t.j0.max(j_base);
                    let jb = t.j1.min(j_base + band - 1).min(size - 1);
                    for j in ja..=jb {
                        let y = -half_extent + (j as f64 + 0.5) * texel;
                        let row = &mut chunk[(j - j_base) * size..(j - j_base + 1) * size];
                        for (i, cell) in row.iter_mut().enumerate().take(t.i1 + 1).skip(t.i0) {
                            let x = -half_extent + (i as f64 + 0.5) * texel;
                            if let Some(d) = t.distance(x, y) {
                                if (d as f32) < *cell {
                                    *cell = d as f32;
                                }
                            }
                        }
                    }
                }
            });
        let blocks = size.div_ceil(BLOCK);
        let mut raw = vec![f32::INFINITY; blocks * blocks];
        for j in 0..size {
            for i in 0..size {
                let b = (j / BLOCK) * blocks + i / BLOCK;
                raw[b] = raw[b].min(dist_m[j * size + i]);
            }
        }
        // widen by one block: nearest-texel lookups near a block edge may
        // read the neighbouring block
        let mut block_min_m = raw.clone();
        for bj in 0..blocks {
            for bi in 0..blocks {
                let mut m = f32::INFINITY;
                for nj in bj.saturating_sub(1)..=(bj + 1).min(blocks - 1) {
                    for ni in bi.saturating_sub(1)..=(bi + 1).min(blocks - 1) {
                        m = m.min(raw[nj * blocks + ni]);
                    }
                }
                block_min_m[bj * blocks + bi] = m;
            }
        }
        LightMap {
            frame,
            position: light.position,
            half_extent,
            size,
            dist_m,
            block_min_m,
            blocks,
        }
    }

    /// Texel coordinates (continuous) of world point `p`, if in front of the
    /// light and inside the map.
    #[inline]
    fn texel_of(&self, p: Vec3) -> Option<(f64, f64)> {
        let q = self.frame.to_local(p);
        if q.z <= NEAR_M {
            return None;
        }
        let scale = 0.5 * self.size as f64 / self.half_extent;
        let inv_z = 1.0 / q.z;
        let x = (q.x * inv_z + self.half_extent) * scale - 0.5;
        let y = (q.y * inv_z + self.half_extent) * scale - 0.5;
        let lim = self.size as f64 - 0.5;
        (x >= -0.5 && y >= -0.5 && x < lim && y < lim).then_some((x, y))
    }

    #[inline]
    fn at(&self, i: usize, j: usize) -> f64 {
        self.dist_m[j * self.size + i] as f64
    }

    /// Distance stored in the texel nearest to the direction of `p`.
    pub fn distance_toward(&self, p: Vec3) -> Option<f64> {
        let (x, y) = self.texel_of(p)?;
        // x, y >= -0.5, so truncation of x + 0.5 rounds to the nearest texel
        let i = ((x + 0.5) as usize).min(self.size - 1);
        let j = ((y + 0.5) as usize).min(self.size - 1);
        Some(self.at(i, j))
    }

    /// Classify a surface point `s` with unit normal `n`: `Some(true)` if
    /// every texel around its direction sees it (or something beyond it),
    /// `Some(false)` if every one sees an occluder clearly in front of it,
    /// `None` if they disagree (a shadow edge, or a surface at grazing
    /// incidence): ask a ray. The margin allows for the same surface seen
    /// through neighbouring texels: their distances differ from `|s - l|` by
    /// about the texel offset times the tangent of the incidence angle.
    pub fn classify_surface(&self, s: Vec3, n: Vec3) -> Option<bool> {
        let (x, y) = self.texel_of(s)?;
        let v = self.position - s;
        let d = v.norm();
        let cos_i = (n.dot(v) / d).abs().max(1e-3);
        let tan_i = (1.0 - cos_i * cos_i).max(0.0).sqrt() / cos_i;
        let texel_angle = 2.0 * self.half_extent / self.size as f64;
        let tol = (4.0 * texel_angle * tan_i + 2e-4).min(0.05);
        let (i0, j0) = (x.floor() as isize, y.floor() as isize);
        let mut lit = 0;
        let mut dark = 0;
        for dj in -1..=2 {
            for di in -1..=2 {
                let i = (i0 + di).clamp(0, self.size as isize - 1) as usize;
                let j = (j0 + dj).clamp(0, self.size as isize - 1) as usize;
                let t = self.at(i, j);
                if t >= d * (1.0 - tol) {
                    lit += 1;
                } else if t < d * (1.0 - 2.0 * tol) - 1e-4 {
                    dark += 1;
                }
            }
        }
        if lit == 16 {
            Some(true)
        } else if dark == 16 {
            Some(false)
        } else {
            None
        }
    }

    /// Whether surface point `s` (with unit normal `n`) sees the light:
    /// the map where it is unambiguous, an exact shadow ray otherwise.
    pub fn surface_lit(&self, bvh: &Bvh, s: Vec3, n: Vec3) -> bool {
        match self.classify_surface(s, n) {
            Some(v) => v,
            None => exact_surface_lit(bvh, self.position, s, n),
        }
    }
}

/// Exact shadow test by a ray from the surface point toward the light.
pub fn exact_surface_lit(bvh: &Bvh, light_pos: Vec3, s: Vec3, n: Vec3) -> bool {
    let o = s + n * 1e-7;
    let v = light_pos - o;
    let d = v.norm();
    !bvh.occluded(&Ray::new(o, v / d), d)
}

impl LightVisibility for LightMap {
    #[inline]
    fn visible(&self, p: Vec3) -> bool {
        // outside the map: outside the cone, the caller's cone test decides
        let Some((x, y)) = self.texel_of(p) else {
            return true;
        };
        let d = (p - self.position).norm();
        let i = ((x + 0.5) as usize).min(self.size - 1);
        let j = ((y + 0.5) as usize).min(self.size - 1);
        if d < self.block_min_m[(j / BLOCK) * self.blocks + i / BLOCK] as f64 {
            return true;
        }
        d <= self.at(i, j) * (1.0 + 1e-4)
    }
}

/// Exact volumetric shadow by a ray per query: the reference for tests.
pub struct ExactVisibility<'a> {
    pub bvh: &'a Bvh,
    pub light_pos: Vec3,
}

impl LightVisibility for ExactVisibility<'_> {
    fn visible(&self, p: Vec3) -> bool {
        let v = p - self.light_pos;
        let d = v.norm();
        if d <= 0.0 {
            return true;
        }
        !self.bvh.occluded(&Ray::new(self.light_pos, v / d), d)
    }
}

/// A triangle projected on the gnomonic plane, with its texel bounds.
struct ProjTri {
    p: [(f64, f64); 3],
    area2: f64,
    /// Plane of the (unclipped) triangle in the light frame: n . q = d.
    n: Vec3,
    d: f64,
    i0: usize,
    i1: usize,
    j0: usize,
    j1: usize,
}

impl ProjTri {
    fn new(poly: [Vec3; 3], n: Vec3, d: f64, half: f64, texel: f64, size: usize) -> Option<Self> {
        let p = poly.map(|q| (q.x / q.z, q.y / q.z));
        let area2 = (p[1].0 - p[0].0) * (p[2].1 - p[0].1) - (p[2].0 - p[0].0) * (p[1].1 - p[0].1);
        if area2.abs() < 1e-300 || !area2.is_finite() {
            return None;
        }
        let (mut xmin, mut xmax, mut ymin, mut ymax) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for (x, y) in p {
            xmin = xmin.min(x);
            xmax = xmax.max(x);
            ymin = ymin.min(y);
            ymax = ymax.max(y);
        }
        if xmax < -half || xmin > half || ymax < -half || ymin > half {
            return None;
        }
        let to_i = |x: f64| ((x + half) / texel - 0.5).clamp(0.0, size as f64 - 1.0);
        Some(ProjTri {
            p,
            area2,
            n,
            d,
            i0: to_i(xmin).ceil() as usize,
            i1: to_i(xmax).floor() as usize,
            j0: to_i(ymin).ceil() as usize,
            j1: to_i(ymax).floor() as usize,
        })
    }

    /// Distance along the ray through (x, y, 1) to the triangle, if inside.
    #[inline]
    fn distance(&self, x: f64, y: f64) -> Option<f64> {
        let e = |a: (f64, f64), b: (f64, f64)| (b.0 - a.0) * (y - a.1) - (b.1 - a.1) * (x - a.0);
        let s = self.area2.signum();
        let w0 = e(self.p[1], self.p[2]) * s;
        let w1 = e(self.p[2], self.p[0]) * s;
        let w2 = e(self.p[0], self.p[1]) * s;
        if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
            return None;
        }
        let dir = Vec3::new(x, y, 1.0);
        let denom = self.n.dot(dir);
        if denom == 0.0 {
            return None;
        }
        let z = self.d / denom;
        (z > 0.0).then(|| z * dir.norm())
    }
}

/// Clip a light-frame triangle to z >= NEAR_M; returns up to two triangles.
fn clip_near(t: [Vec3; 3]) -> Vec<[Vec3; 3]> {
    let inside: Vec<bool> = t.iter().map(|q| q.z >= NEAR_M).collect();
    let count = inside.iter().filter(|&&b| b).count();
    match count {
        3 => vec![t],
        0 => vec![],
        _ => {
            let mut poly = Vec::with_capacity(4);
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                let (ia, ib) = (inside[k], inside[(k + 1) % 3]);
                if ia {
                    poly.push(a);
                }
                if ia != ib {
                    let s = (NEAR_M - a.z) / (b.z - a.z);
                    poly.push(a + (b - a) * s);
                }
            }
            (1..poly.len() - 1)
                .map(|k| [poly[0], poly[k], poly[k + 1]])
                .collect()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene() -> Mesh {
        // floor 1 m x 1 m at z = 0 and a floating square occluder at z = 0.1
        let v = vec![
            Vec3::new(-0.5, -0.5, 0.0),
            Vec3::new(0.5, -0.5, 0.0),
            Vec3::new(0.5, 0.5, 0.0),
            Vec3::new(-0.5, 0.5, 0.0),
            Vec3::new(0.0, -0.05, 0.1),
            Vec3::new(0.1, -0.05, 0.1),
            Vec3::new(0.1, 0.05, 0.1),
            Vec3::new(0.0, 0.05, 0.1),
        ];
        Mesh::new(v, vec![[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]], "occ").unwrap()
    }

    #[test]
    fn map_distances_and_shadows_match_rays() {
        let mesh = scene();
        let bvh = Bvh::new(&mesh);
        let light = SpotLight::new(Vec3::new(0.02, 0.0, 0.3), -Vec3::Z, 40f64.to_radians(), 1.0);
        let map = LightMap::build(&light, &mesh, 512);
        // straight down: floor at 0.3 m
        let d = map.distance_toward(Vec3::new(0.02, 0.0, 0.0)).unwrap();
        // directly below the light is the occluder (x from 0 to 0.1) at 0.2 m
        assert!((d - 0.2).abs() < 1e-4, "{d}");
        let d = map.distance_toward(Vec3::new(-0.1, 0.1, 0.0)).unwrap();
        let expect = (Vec3::new(-0.1, 0.1, 0.0) - light.position).norm();
        assert!((d - expect).abs() < 2e-3 * expect, "{d} vs {expect}");
        // surface classification agrees with exact rays on a grid
        let mut ambiguous = 0;
        let mut n = 0;
        for i in 0..60 {
            for j in 0..60 {
                let s = Vec3::new(-0.2 + i as f64 * 0.007, -0.2 + j as f64 * 0.007, 0.0);
                let exact = exact_surface_lit(&bvh, light.position, s, Vec3::Z);
                match map.classify_surface(s, Vec3::Z) {
                    Some(v) => assert_eq!(v, exact, "at {s:?}"),
                    None => ambiguous += 1,
                }
                assert_eq!(map.surface_lit(&bvh, s, Vec3::Z), exact);
                n += 1;
            }
        }
        assert!(
            ambiguous < n / 10,
            "only edges are ambiguous: {ambiguous}/{n}"
        );
        // water below the occluder is dark, beside it lit
        assert!(!map.visible(Vec3::new(0.05, 0.0, 0.05)));
        assert!(map.visible(Vec3::new(-0.1, 0.0, 0.05)));
    }

    #[test]
    fn clipping_keeps_the_part_in_front() {
        let t = [
            Vec3::new(0.0, 0.0, -1.0),
            Vec3::new(1.0, 0.0, 1.0),
            Vec3::new(0.0, 1.0, 1.0),
        ];
        let parts = clip_near(t);
        assert_eq!(parts.len(), 2);
        for p in parts {
            for q in p {
                assert!(q.z >= NEAR_M - 1e-15);
            }
        }
    }
}
