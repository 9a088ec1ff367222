//! The geometry pass: what each camera pixel sees. It depends only on the
//! camera pose, so planners compute it once per camera position and reuse it
//! for every light candidate.

use rayon::prelude::*;

use crate::geometry::{Bvh, Camera, Ray};
use crate::math::{ceil_f64, floor_f64, Vec3};
use crate::render::raster;

/// What one pixel's primary ray hits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelHit {
    /// Face index into the mesh.
    pub face: u32,
    /// Distance from the camera centre along the ray, metres (l_SC).
    pub range_m: f64,
    /// Surface point, world metres.
    pub point: Vec3,
    /// Unit face normal on the side facing the camera.
    pub normal: Vec3,
    /// True if the front side (counter-clockwise side) of the face was hit.
    pub front: bool,
}

/// Per-pixel primary visibility for one camera pose.
#[derive(Debug, Clone)]
pub struct PrimaryVisibility {
    pub width: usize,
    pub height: usize,
    /// Camera centre, world metres.
    pub origin: Vec3,
    /// Unit ray direction per pixel (row-major); `None` where the lens model
    /// is not invertible.
    pub dirs: Vec<Option<Vec3>>,
    /// Hit per pixel, `None` where the ray escapes.
    pub hits: Vec<Option<PixelHit>>,
}

/// Unit world direction of the ray through the centre of pixel (i, j).
#[inline]
fn pixel_dir(camera: &Camera, i: usize, j: usize) -> Option<Vec3> {
    let (x, y) = camera.intrinsics.pixel_to_normalized(i as f64, j as f64)?;
    Some(camera.pose.dir_to_world(Vec3::new(x, y, 1.0)).normalized())
}

impl PrimaryVisibility {
    // long: the camera's primary visibility: the pixel-span and distortion closures feed one rasteriser call; a hot loop of the renderer, a split waits for an A/B in benches/render.rs on an idle machine
    /// Cast one ray per pixel centre.
    /// Exact rasterisation of the mesh through the camera (see
    /// [`crate::render::raster`]): the same answer as one ray per pixel
    /// centre ([`PrimaryVisibility::compute_ray_cast`]), several times
    /// faster.
    pub fn compute(camera: &Camera, bvh: &Bvh) -> Self {
        let k = &camera.intrinsics;
        let (w, h) = (k.width as usize, k.height as usize);
        let origin = camera.position();
        let distorted = !k.distortion.is_zero();
        // Normalised coordinates of the pixel centres: stored only with
        // distortion (its inverse is iterative); otherwise computed on use.
        let stored: Vec<Option<(f64, f64)>> = if distorted {
            (0..w * h)
                .into_par_iter()
                .with_min_len(w)
                .map(|p| k.pixel_to_normalized((p % w) as f64, (p / w) as f64))
                .collect()
        } else {
            Vec::new()
        };
        let coord = |i: usize, j: usize| -> Option<(f64, f64)> {
            if distorted {
                stored[j * w + i]
            } else {
                k.pixel_to_normalized(i as f64, j as f64)
            }
        };
        // Normalised extent of the image: clamping a triangle's bounds to it
        // keeps the distortion in its invertible region and loses no pixel.
        let ext = (0..h)
            .into_par_iter()
            .map(|j| {
                (0..w).filter_map(|i| coord(i, j)).fold(
                    (
                        f64::INFINITY,
                        f64::NEG_INFINITY,
                        f64::INFINITY,
                        f64::NEG_INFINITY,
                    ),
                    |a, (x, y)| (a.0.min(x), a.1.max(x), a.2.min(y), a.3.max(y)),
                )
            })
            .reduce(
                || {
                    (
                        f64::INFINITY,
                        f64::NEG_INFINITY,
                        f64::INFINITY,
                        f64::NEG_INFINITY,
                    )
                },
                |a, b| (a.0.min(b.0), a.1.max(b.1), a.2.min(b.2), a.3.max(b.3)),
            );
        let span = |t: &raster::Projected| -> Option<(usize, usize, usize, usize)> {
            let (x0, x1, y0, y1) = t.bounds;
            if x1 < ext.0 || x0 > ext.1 || y1 < ext.2 || y0 > ext.3 {
                return None;
            }
            let (x0, x1, y0, y1) = (x0.max(ext.0), x1.min(ext.1), y0.max(ext.2), y1.min(ext.3));
            let (mut u0, mut u1, mut v0, mut v1) = (
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
            );
            // Without distortion the map is affine: the corners bound it.
            // With it, sample the boundary densely and add a margin.
            let n = if distorted { 16 } else { 1 };
            for s in 0..=n {
                let f = s as f64 / n as f64;
                let (xa, ya) = (x0 + (x1 - x0) * f, y0 + (y1 - y0) * f);
                for (x, y) in [(xa, y0), (xa, y1), (x0, ya), (x1, ya)] {
                    let (u, v) = k.normalized_to_pixel(x, y);
                    u0 = u0.min(u);
                    u1 = u1.max(u);
                    v0 = v0.min(v);
                    v1 = v1.max(v);
                }
            }
            let m = if distorted { 1.5 } else { 1e-9 };
            let lo = |v: f64| ceil_f64(v - m).max(0.0) as usize;
            let hi = |v: f64| floor_f64(v + m);
            let (iu1, iv1) = (hi(u1), hi(v1));
            if iu1 < 0.0 || iv1 < 0.0 {
                return None;
            }
            Some((lo(u0), iu1 as usize, lo(v0), iv1 as usize))
        };
        let tris = raster::project_mesh_in_frustum(bvh.mesh(), &camera.pose, ext);
        let nearest = raster::rasterize(
            &tris,
            w,
            h,
            coord,
            // without distortion, x = (u - cx) / fx and y = (v - cy) / fy
            (!distorted && k.fx > 0.0).then_some(raster::AffineGrid {
                x0: -k.cx / k.fx,
                dx: 1.0 / k.fx,
                y0: -k.cy / k.fy,
                dy: 1.0 / k.fy,
            }),
            span,
            (f64::INFINITY, u32::MAX, false),
            |r, f, front| (r, f, front),
            |c| c.0,
        );
        let normals = bvh.mesh().normals();
        let (dirs, hits): (Vec<Option<Vec3>>, Vec<Option<PixelHit>>) = nearest
            .par_iter()
            .enumerate()
            .with_min_len(w)
            .map(|(p, &(z, face, front))| {
                let xy = coord(p % w, p / w);
                let local = xy.map(|(x, y)| Vec3::new(x, y, 1.0));
                let d = local.map(|v| camera.pose.dir_to_world(v).normalized());
                let hit = match (d, local) {
                    (Some(d), Some(v)) if face != u32::MAX => {
                        let r = z * v.norm();
                        let n = normals[face as usize];
                        Some(PixelHit {
                            face,
                            range_m: r,
                            point: origin + d * r,
                            normal: if front { n } else { -n },
                            front,
                        })
                    }
                    _ => None,
                };
                (d, hit)
            })
            .unzip();
        PrimaryVisibility {
            width: w,
            height: h,
            origin,
            dirs,
            hits,
        }
    }

    /// One BVH ray per pixel centre: the reference for [`PrimaryVisibility::compute`].
    pub fn compute_ray_cast(camera: &Camera, bvh: &Bvh) -> Self {
        let k = &camera.intrinsics;
        let (w, h) = (k.width as usize, k.height as usize);
        let origin = camera.position();
        let normals = bvh.mesh().normals();
        let (dirs, hits): (Vec<Option<Vec3>>, Vec<Option<PixelHit>>) = (0..w * h)
            .into_par_iter()
            .with_min_len(w)
            .map(|k| {
                let d = pixel_dir(camera, k % w, k / w);
                let hit = d.and_then(|d| {
                    let hit = bvh.cast(&Ray::new(origin, d), f64::INFINITY)?;
                    let n = normals[hit.face as usize];
                    Some(PixelHit {
                        face: hit.face,
                        range_m: hit.t,
                        point: origin + d * hit.t,
                        normal: if hit.front { n } else { -n },
                        front: hit.front,
                    })
                });
                (d, hit)
            })
            .unzip();
        PrimaryVisibility {
            width: w,
            height: h,
            origin,
            dirs,
            hits,
        }
    }

    #[inline]
    pub fn hit(&self, i: usize, j: usize) -> Option<&PixelHit> {
        self.hits[j * self.width + i].as_ref()
    }

    /// Face id per pixel (the mesh's own index, whichever side is seen),
    /// -1 where the ray escapes.
    pub fn face_ids(&self) -> Vec<i32> {
        self.hits
            .iter()
            .map(|h| h.map_or(-1, |h| h.face as i32))
            .collect()
    }

    /// Depth along the optical axis (camera-frame z), metres; NaN for no hit.
    pub fn depth_z(&self, axis: Vec3) -> Vec<f32> {
        self.hits
            .iter()
            .map(|h| match h {
                Some(h) => ((h.point - self.origin).dot(axis)) as f32,
                None => f32::NAN,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Distortion, Intrinsics, Pose};

    /// Rasterised and ray-cast primary visibility agree: same face wherever
    /// the hits are not a tie on a shared edge (same range), same range.
    fn agree(camera: &Camera, bvh: &Bvh) {
        let a = PrimaryVisibility::compute(camera, bvh);
        let b = PrimaryVisibility::compute_ray_cast(camera, bvh);
        let mut mismatched = 0;
        let mut seen = 0;
        for (k, (x, y)) in a.hits.iter().zip(&b.hits).enumerate() {
            match (x, y) {
                (Some(x), Some(y)) => {
                    seen += 1;
                    assert!(
                        (x.range_m - y.range_m).abs() < 1e-9 * y.range_m,
                        "pixel {k}: {x:?} vs {y:?}"
                    );
                    if x.face != y.face {
                        mismatched += 1;
                    } else {
                        assert_eq!(x.front, y.front, "pixel {k}");
                    }
                }
                (None, None) => {}
                // a ray exactly through the mesh's outer boundary
                _ => mismatched += 1,
            }
        }
        assert!(seen > a.hits.len() / 2, "the mesh fills the view: {seen}");
        assert!(
            mismatched * 2000 < seen,
            "{mismatched} of {seen} pixels differ beyond edge ties"
        );
    }

    #[test]
    fn rasterised_visibility_equals_ray_casting() {
        let cube = crate::scenes::builtin("cube").unwrap();
        let bvh = Bvh::new(&cube.surface.mesh);
        let oblique = Pose::look_at(Vec3::new(0.5, -0.4, 0.7), Vec3::new(0.0, 0.0, 0.1), Vec3::Z);
        let mut k = Intrinsics::from_hfov(320, 240, 60f64.to_radians());
        agree(&Camera::new(k, oblique), &bvh);
        k.distortion = Distortion {
            k1: -0.25,
            k2: 0.08,
            p1: 0.001,
            p2: -0.0005,
            k3: 0.0,
        };
        agree(&Camera::new(k, oblique), &bvh);
        let tank = crate::scenes::builtin("tank").unwrap();
        let bvh = Bvh::new(&tank.surface.mesh);
        let down = Pose::looking(Vec3::new(0.02, 0.01, 0.2), -Vec3::Z, Vec3::Y);
        agree(&Camera::new(k, down), &bvh);
        // a camera inside the scene's bounding box, looking along the floor:
        // triangles cross its near plane
        let low = Pose::look_at(
            Vec3::new(-0.3, 0.0, 0.02),
            Vec3::new(0.3, 0.0, 0.0),
            Vec3::Z,
        );
        let cube = crate::scenes::builtin("cube").unwrap();
        let bvh = Bvh::new(&cube.surface.mesh);
        agree(
            &Camera::new(Intrinsics::from_hfov(200, 150, 90f64.to_radians()), low),
            &bvh,
        );
    }
}
