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

use crate::geometry::mesh::FACE_CLUSTER;
use crate::geometry::{Bvh, Mesh, Pose, Ray, SpotLight};
use crate::math::Vec3;
use crate::optics::{LightVisibility, VisRay};
use rayon::prelude::*;

use crate::render::raster::{self, NEAR_M};

/// Distance map from the light.
#[derive(Debug, Clone)]
pub struct LightMap {
    frame: Pose,
    position: Vec3,
    /// Half-extent of the map on the gnomonic plane.
    half_extent: f64,
    /// `size / (2 half_extent)`: texels per unit of the gnomonic plane.
    texels_per_unit: f64,
    size: usize,
    /// Per texel: distance to the first surface along its centre ray,
    /// metres (infinite where the ray escapes), and the index in `planes`
    /// of the face seen there (`u32::MAX`: none). Kept together: one cache
    /// line per lookup.
    texels: Vec<(f32, u32)>,
    /// Minimum of `dist_m` over each BLOCK x BLOCK block (and its one-block
    /// neighbourhood): a point nearer to the light than that is lit without
    /// a look at the fine map. Small enough to stay in cache.
    block_min_m: Vec<f32>,
    blocks: usize,
    /// The smallest distance in the map, metres: every point nearer to the
    /// light is lit by [`LightVisibility::visible`]'s own rule.
    nearest_m: f64,
    /// Optional (see [`LightMap::with_neighbourhood_bounds`]): per texel the
    /// minimum and maximum distance over its 3 x 3 neighbourhood (clamped at
    /// the border), so that [`LightMap::classify_surface`] reads one entry
    /// instead of nine.
    neighbourhood: Option<Vec<(f32, f32)>>,
    /// Per face the map may see (faces inside its frustum), its plane as
    /// (unit normal, offset) oriented so that the light is on the positive
    /// side: `n . p - d > 0` for p on the
    /// light's side.
    planes: Vec<(Vec3, f64)>,
}

/// Side of a block of the coarse minimum map, texels.
const BLOCK: usize = 16;

/// Largest map side built by the serial one-pass rasteriser (faces are then
/// about a texel or less, and the parallel path's binning costs more than
/// it saves).
const SERIAL_MAX_SIZE: usize = 256;

impl LightMap {
    /// Rasterise `mesh` into a `size` x `size` map covering the cone.
    pub fn build(light: &SpotLight, mesh: &Mesh, size: usize) -> Self {
        Self::build_with(light, mesh, size, size <= SERIAL_MAX_SIZE)
    }

    // long: the light map's rasteriser: the serial and binned paths share the texel and plane closures and must give the same map; a split waits for an A/B in benches/render.rs on an idle machine
    /// [`LightMap::build`] by the serial one-pass rasteriser or by the
    /// parallel binned one (the same map).
    fn build_with(light: &SpotLight, mesh: &Mesh, size: usize, serial: bool) -> Self {
        let size = size.max(8);
        let frame = Pose::looking(light.position, light.direction, Vec3::Z);
        let half_extent = light.half_angle_rad.tan() * 1.02 + 1e-9;
        let texel = 2.0 * half_extent / size as f64;
        let he = half_extent;
        let window = (-he, he, -he, he);
        let grid = raster::AffineGrid {
            x0: -half_extent + 0.5 * texel,
            dx: texel,
            y0: -half_extent + 0.5 * texel,
            dy: texel,
        };
        let coord = |i: usize, j: usize| {
            Some((
                -half_extent + (i as f64 + 0.5) * texel,
                -half_extent + (j as f64 + 0.5) * texel,
            ))
        };
        let per_texel = 1.0 / texel;
        let top = size as f64 - 1.0;
        let to_texel = |x: f64| ((x + half_extent) * per_texel - 0.5).clamp(0.0, top);
        // The texels a projected triangle may cover (clamped to the map), or
        // none: only texels within the cone (and a margin) are ever read, so
        // triangles whose bounds lie outside the disc of radius
        // `half_extent` (the cone's tangent plus 2%) are skipped.
        let span_of = |&(x0, x1, y0, y1): &raster::Bounds2| {
            let nearest_to_axis = |lo: f64, hi: f64| {
                if lo > 0.0 {
                    lo
                } else if hi < 0.0 {
                    hi
                } else {
                    0.0
                }
            };
            let (cx, cy) = (nearest_to_axis(x0, x1), nearest_to_axis(y0, y1));
            if cx * cx + cy * cy > half_extent * half_extent {
                return None;
            }
            // to_texel is in [0, size - 1] (NaN casts to 0): truncation
            // floors, and ceil_f64 / floor_f64 would give the same
            let floor = |x: f64| x as usize;
            let ceil = |x: f64| {
                let t = x as usize;
                t + ((t as f64) < x) as usize
            };
            let (i0, i1) = (ceil(to_texel(x0)), floor(to_texel(x1)));
            if i0 > i1 {
                return None;
            }
            let (j0, j1) = (ceil(to_texel(y0)), floor(to_texel(y1)));
            (j0 <= j1).then_some((i0, i1, j0, j1))
        };
        let span = |t: &raster::Projected| span_of(&t.bounds);
        // Face f's plane oriented so that the light is on its positive side.
        let plane_of = |f: usize| {
            let n = mesh.normals()[f];
            let d = n.dot(mesh.triangle(f)[0]);
            if n.dot(light.position) - d >= 0.0 {
                (n, d)
            } else {
                (-n, -d)
            }
        };
        let (mut texels, planes) = if serial {
            // Small maps (the view predictor builds one per candidate light,
            // many in parallel): one pass over the faces that projects each
            // and writes its few texels at once, in face order, so the
            // result equals the parallel path's. Runs of faces whose bounds
            // lie beyond a side of the frustum are skipped whole.
            let mut texels = vec![(f32::INFINITY, u32::MAX); size * size];
            let mut planes: Vec<(Vec3, f64)> = Vec::new();
            let mut local = Vec::with_capacity(3 * FACE_CLUSTER);
            let v = mesh.vertices();
            for cl in mesh.clusters() {
                if raster::box_outside_frustum(&frame, window, cl.lo, cl.hi) {
                    continue;
                }
                local.clear();
                local.extend(
                    cl.vertices
                        .iter()
                        .map(|&k| raster::local_vertex(&frame, window, v[k as usize])),
                );
                for (k, corners) in cl.corners.iter().enumerate() {
                    let (f, face) = (cl.first_face + k, corners.map(u32::from));
                    raster::project_face_in_frustum(
                        f,
                        &face,
                        &local,
                        window,
                        span_of,
                        |t, rect| {
                            // the part's plane, once it is seen by a texel
                            let mut index = None;
                            raster::for_each_hit(&t, rect, Some(&grid), &coord, |i, j, z, _| {
                                let cell = &mut texels[j * size + i];
                                if z < cell.0 as f64 {
                                    let k = *index.get_or_insert_with(|| {
                                        planes.push(plane_of(f));
                                        planes.len() as u32 - 1
                                    });
                                    *cell = (z as f32, k);
                                }
                            });
                        },
                    );
                }
            }
            (texels, planes)
        } else {
            // only faces that can meet a texel's ray; each keeps the index
            // of its plane in `planes` in place of its face index
            let mut tris = raster::project_mesh_in_frustum(mesh, &frame, window);
            let planes: Vec<(Vec3, f64)> = tris
                .iter_mut()
                .enumerate()
                .map(|(k, t)| {
                    let f = t.face as usize;
                    t.face = k as u32;
                    plane_of(f)
                })
                .collect();
            let texels = raster::rasterize(
                &tris,
                size,
                size,
                coord,
                Some(grid),
                span,
                (f32::INFINITY, u32::MAX),
                |z, f, _| (z as f32, f),
                |d| d.0 as f64,
            );
            (texels, planes)
        };
        // depth along the light's axis to distance along each texel's ray
        texels
            .par_chunks_mut(size)
            .enumerate()
            .for_each(|(j, row)| {
                let y = -half_extent + (j as f64 + 0.5) * texel;
                for (i, t) in row.iter_mut().enumerate() {
                    if t.0.is_finite() {
                        let x = -half_extent + (i as f64 + 0.5) * texel;
                        t.0 = (t.0 as f64 * (x * x + y * y + 1.0).sqrt()) as f32;
                    }
                }
            });
        let blocks = size.div_ceil(BLOCK);
        let raw: Vec<f32> = (0..blocks * blocks)
            .into_par_iter()
            .map(|b| {
                let (bi, bj) = (b % blocks, b / blocks);
                let mut m = f32::INFINITY;
                for j in bj * BLOCK..((bj + 1) * BLOCK).min(size) {
                    for t in &texels[j * size + bi * BLOCK..j * size + ((bi + 1) * BLOCK).min(size)]
                    {
                        m = m.min(t.0);
                    }
                }
                m
            })
            .collect();
        // widen by one block (conservative for lookups near block edges)
        let block_min_m: Vec<f32> = (0..blocks * blocks)
            .map(|b| {
                let (bi, bj) = (b % blocks, b / blocks);
                let mut m = f32::INFINITY;
                for nj in bj.saturating_sub(1)..=(bj + 1).min(blocks - 1) {
                    for ni in bi.saturating_sub(1)..=(bi + 1).min(blocks - 1) {
                        m = m.min(raw[nj * blocks + ni]);
                    }
                }
                m
            })
            .collect();
        let nearest_m = raw.iter().copied().fold(f32::INFINITY, f32::min) as f64;
        LightMap {
            frame,
            nearest_m,
            position: light.position,
            half_extent,
            texels_per_unit: 0.5 * size as f64 / half_extent,
            size,
            texels,
            block_min_m,
            blocks,
            neighbourhood: None,
            planes,
        }
    }

    /// This map with the 3 x 3 neighbourhood bounds of every texel, for
    /// callers that classify many surface points per map (the view
    /// predictor). The classification is the same with or without them.
    pub fn with_neighbourhood_bounds(mut self) -> Self {
        let n = self.size;
        // separable: along rows, then along columns (clamped at the border)
        let mut rows = Vec::with_capacity(n * n);
        for row in self.texels.chunks_exact(n) {
            for i in 0..n {
                let (l, c, r) = (
                    row[i.saturating_sub(1)].0,
                    row[i].0,
                    row[(i + 1).min(n - 1)].0,
                );
                rows.push((l.min(c).min(r), l.max(c).max(r)));
            }
        }
        let mut bounds = Vec::with_capacity(n * n);
        for j in 0..n {
            let up = &rows[j.saturating_sub(1) * n..][..n];
            let mid = &rows[j * n..][..n];
            let down = &rows[(j + 1).min(n - 1) * n..][..n];
            for ((u, m), d) in up.iter().zip(mid).zip(down) {
                bounds.push((u.0.min(m.0).min(d.0), u.1.max(m.1).max(d.1)));
            }
        }
        self.neighbourhood = Some(bounds);
        self
    }

    /// Texel coordinates (continuous) of world point `p`, if in front of the
    /// light and inside the map.
    #[inline]
    fn texel_of(&self, p: Vec3) -> Option<(f64, f64)> {
        self.texel_of_local(self.frame.to_local(p))
    }

    /// [`LightMap::texel_of`] for a point `q` in the light's frame.
    #[inline]
    fn texel_of_local(&self, q: Vec3) -> Option<(f64, f64)> {
        if q.z <= NEAR_M {
            return None;
        }
        let scale = self.texels_per_unit;
        let inv_z = 1.0 / q.z;
        let x = (q.x * inv_z + self.half_extent) * scale - 0.5;
        let y = (q.y * inv_z + self.half_extent) * scale - 0.5;
        let lim = self.size as f64 - 0.5;
        (x >= -0.5 && y >= -0.5 && x < lim && y < lim).then_some((x, y))
    }

    #[inline]
    fn at(&self, i: usize, j: usize) -> f64 {
        self.texels[j * self.size + i].0 as f64
    }

    /// Distance stored in the texel nearest to the direction of `p`
    /// (infinite where the texel sees no surface; texels outside the cone's
    /// disc, plus a 2% margin, are left empty).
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
        // the 3 x 3 texels around the nearest one hold the bilinear footprint
        let (i0, j0) = ((x + 0.5) as isize, (y + 0.5) as isize);
        let (lit_above, dark_below) = (d * (1.0 - tol), d * (1.0 - 2.0 * tol) - 1e-4);
        if let Some(bounds) = &self.neighbourhood {
            // all nine lit iff their minimum is, all nine dark iff their
            // maximum is
            let (i, j) = (
                (i0.clamp(0, self.size as isize - 1)) as usize,
                (j0.clamp(0, self.size as isize - 1)) as usize,
            );
            let (lo, hi) = bounds[j * self.size + i];
            return if lo as f64 >= lit_above {
                Some(true)
            } else if (hi as f64) < dark_below {
                Some(false)
            } else {
                None
            };
        }
        // all lit, all dark, or mixed (stop at the first disagreement)
        let mut state: Option<bool> = None;
        let last = self.size as isize - 1;
        for dj in -1..=1 {
            let j = (j0 + dj).clamp(0, last) as usize;
            let row = &self.texels[j * self.size..(j + 1) * self.size];
            for di in -1..=1 {
                let t = row[(i0 + di).clamp(0, last) as usize].0 as f64;
                let here = if t >= lit_above {
                    true
                } else if t < dark_below {
                    false
                } else {
                    return None;
                };
                match state {
                    None => state = Some(here),
                    Some(s) if s != here => return None,
                    Some(_) => {}
                }
            }
        }
        state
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
        self.visible_local(self.frame.to_local(p), || p)
    }

    fn lit_within_m(&self) -> f64 {
        self.nearest_m
    }

    fn ray(&self, origin: Vec3, dir: Vec3) -> VisRay {
        VisRay {
            origin,
            dir,
            local_origin: self.frame.to_local(origin),
            local_dir: self.frame.rotation.transpose_mul_vec(dir),
        }
    }

    #[inline]
    fn visible_on(&self, ray: &VisRay, r: f64) -> bool {
        self.visible_local(ray.local_origin + ray.local_dir * r, || {
            ray.origin + ray.dir * r
        })
    }
}

impl LightMap {
    /// Visibility of the point `q` of the light's frame, whose world
    /// position `world()` is only needed near surfaces.
    #[inline]
    fn visible_local(&self, q: Vec3, world: impl FnOnce() -> Vec3) -> bool {
        // outside the map: outside the cone, the caller's cone test decides
        let Some((x, y)) = self.texel_of_local(q) else {
            return true;
        };
        // squared distance from the light (the frame's origin): no square
        // root on this hot path
        let d2 = q.norm2();
        let i = ((x + 0.5) as usize).min(self.size - 1);
        let j = ((y + 0.5) as usize).min(self.size - 1);
        let block_min = self.block_min_m[(j / BLOCK) * self.blocks + i / BLOCK] as f64;
        if d2 < block_min * block_min {
            return true;
        }
        // Lit if on the light's side of the plane of the face the texel
        // sees. Exact for points in front of a surface at any incidence (a
        // depth comparison would shadow the water just in front of surfaces
        // the light grazes); at silhouettes the usual half-texel
        // uncertainty remains.
        match self.texels[j * self.size + i].1 {
            u32::MAX => true,
            f => {
                let (n, off) = self.planes[f as usize];
                n.dot(world()) - off >= -1e-9
            }
        }
    }
}

/// Exact volumetric shadow by a ray per query: the reference for tests.
pub struct ExactVisibility<'a> {
    bvh: &'a Bvh,
    light_pos: Vec3,
    /// A lower bound of the distance from the light to the mesh, metres.
    nearest_m: f64,
}

impl<'a> ExactVisibility<'a> {
    /// Shadow rays from the light at `light_pos` against `bvh`.
    pub fn new(bvh: &'a Bvh, light_pos: Vec3) -> Self {
        // the distance to the nearest face's bounding box bounds the
        // distance to the nearest face from below
        let mesh = bvh.mesh();
        let nearest_m = (0..mesh.face_count())
            .map(|f| {
                let [a, b, c] = mesh.triangle(f);
                let gap = |p: f64, x: f64, y: f64, z: f64| {
                    let (lo, hi) = (x.min(y).min(z), x.max(y).max(z));
                    (lo - p).max(p - hi).max(0.0)
                };
                let q = light_pos;
                let d = Vec3::new(
                    gap(q.x, a.x, b.x, c.x),
                    gap(q.y, a.y, b.y, c.y),
                    gap(q.z, a.z, b.z, c.z),
                );
                d.norm()
            })
            .fold(f64::INFINITY, f64::min);
        ExactVisibility {
            bvh,
            light_pos,
            nearest_m,
        }
    }
}

impl LightVisibility for ExactVisibility<'_> {
    fn lit_within_m(&self) -> f64 {
        self.nearest_m
    }

    fn visible(&self, p: Vec3) -> bool {
        let v = p - self.light_pos;
        let d = v.norm();
        if d <= 0.0 {
            return true;
        }
        !self.bvh.occluded(&Ray::new(self.light_pos, v / d), d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn visibility_along_a_ray_equals_visibility_at_its_points() {
        let mesh = scene();
        let light = SpotLight::new(Vec3::new(0.05, 0.0, 0.3), -Vec3::Z, 40f64.to_radians(), 1.0);
        let map = LightMap::build(&light, &mesh, 256);
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let mut rand = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut shadowed, mut compared) = (0, 0);
        for _ in 0..2000 {
            let o = Vec3::new(rand() * 0.4 - 0.2, rand() * 0.4 - 0.2, rand() * 0.25);
            let d = Vec3::new(rand() - 0.5, rand() - 0.5, rand() - 0.5).normalized();
            let ray = map.ray(o, d);
            for k in 0..20 {
                let r = 0.02 * k as f64;
                let p = o + d * r;
                if p.z <= 0.0 {
                    continue;
                }
                let v = map.visible(p);
                assert_eq!(map.visible_on(&ray, r), v, "o {o:?} d {d:?} r {r}");
                shadowed += !v as usize;
                compared += 1;
            }
        }
        // the floating square shadows part of the water below it
        assert!(
            shadowed > 100 && compared > 10_000,
            "{shadowed} of {compared}"
        );
    }

    #[test]
    fn serial_and_parallel_builds_give_the_same_map() {
        let tank = crate::scenes::builtin("tank").unwrap();
        let mesh = &tank.surface.mesh;
        for (pos, aim, size) in [
            (Vec3::new(0.06, 0.0, 0.20), -Vec3::Z, 128),
            (Vec3::new(-0.1, 0.05, 0.12), Vec3::new(0.4, -0.2, -1.0), 200),
            // grazing: faces cross the near plane and are clipped
            (Vec3::new(-0.3, 0.0, 0.03), Vec3::new(1.0, 0.0, -0.1), 96),
        ] {
            let light = SpotLight::new(pos, aim, 35f64.to_radians(), 1.0);
            let a = LightMap::build_with(&light, mesh, size, true);
            let b = LightMap::build_with(&light, mesh, size, false);
            let plane = |m: &LightMap, k: usize| match m.texels[k].1 {
                u32::MAX => None,
                f => Some(m.planes[f as usize]),
            };
            let seen = (0..size * size)
                .filter(|&k| a.texels[k].1 != u32::MAX)
                .count();
            assert!(seen > size * size / 3, "texels that see a face: {seen}");
            for k in 0..size * size {
                assert_eq!(
                    a.texels[k].0.to_bits(),
                    b.texels[k].0.to_bits(),
                    "texel {k}"
                );
                assert_eq!(plane(&a, k), plane(&b, k), "texel {k}");
            }
            assert_eq!(a.block_min_m, b.block_min_m);
        }
    }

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
        // the neighbourhood bounds give the same classification, also at
        // the map's border and near the occluder's edges
        let fast = map.clone().with_neighbourhood_bounds();
        let mut compared = 0;
        for i in 0..120 {
            for j in 0..120 {
                let s = Vec3::new(-0.3 + i as f64 * 0.005, -0.3 + j as f64 * 0.005, 0.0);
                for n in [Vec3::Z, Vec3::new(0.6, 0.0, 0.8)] {
                    let a = map.classify_surface(s, n);
                    assert_eq!(fast.classify_surface(s, n), a, "at {s:?}");
                    compared += a.is_some() as usize;
                }
            }
        }
        assert!(compared > 10_000);
        // water below the occluder is dark, beside it lit
        assert!(!map.visible(Vec3::new(0.05, 0.0, 0.05)));
        assert!(map.visible(Vec3::new(-0.1, 0.0, 0.05)));
    }

    #[test]
    fn water_in_front_of_a_grazed_surface_is_lit() {
        // a floor seen by the light at 80 degrees incidence
        let mesh = Mesh::new(
            vec![
                Vec3::new(-1.0, -1.0, 0.0),
                Vec3::new(3.0, -1.0, 0.0),
                Vec3::new(3.0, 1.0, 0.0),
                Vec3::new(-1.0, 1.0, 0.0),
            ],
            vec![[0, 1, 2], [0, 2, 3]],
            "floor",
        )
        .unwrap();
        let light = SpotLight::aimed_at(
            Vec3::new(0.0, 0.0, 0.1),
            Vec3::new(0.567, 0.0, 0.0),
            8f64.to_radians(),
            1.0,
        );
        let map = LightMap::build(&light, &mesh, 256);
        let (mut lit_above, mut n) = (0, 0);
        for k in 0..200 {
            let x = 0.45 + 0.25 * k as f64 / 200.0;
            let y = 0.01 * ((k % 7) as f64 - 3.0);
            // 0.05 mm above the floor: the texel's depth differs from the
            // point's by far more than that at this incidence
            let p = Vec3::new(x, y, 5e-5);
            if light.in_cone(p) {
                n += 1;
                lit_above += map.visible(p) as usize;
                assert!(
                    !map.visible(Vec3::new(x, y, -5e-5)),
                    "below the floor is dark"
                );
            }
        }
        assert!(n > 50);
        assert_eq!(lit_above, n, "water just above a grazed floor is lit");
    }
}
