//! The geometry pass: what each camera pixel sees. It depends only on the
//! camera pose, so planners compute it once per camera position and reuse it
//! for every light candidate.

use rayon::prelude::*;

use crate::geometry::{Bvh, Camera, Ray};
use crate::math::Vec3;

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

impl PrimaryVisibility {
    /// Cast one ray per pixel centre.
    pub fn compute(camera: &Camera, bvh: &Bvh) -> Self {
        let k = &camera.intrinsics;
        let (w, h) = (k.width as usize, k.height as usize);
        let origin = camera.position();
        let dirs: Vec<Option<Vec3>> = camera
            .normalized_table()
            .into_iter()
            .map(|xy| xy.map(|(x, y)| camera.pose.dir_to_world(Vec3::new(x, y, 1.0)).normalized()))
            .collect();
        let normals = bvh.mesh().normals();
        let hits: Vec<Option<PixelHit>> = dirs
            .par_iter()
            .with_min_len(w)
            .map(|d| {
                let d = (*d)?;
                let hit = bvh.cast(&Ray::new(origin, d), f64::INFINITY)?;
                let n = normals[hit.face as usize];
                Some(PixelHit {
                    face: hit.face,
                    range_m: hit.t,
                    point: origin + d * hit.t,
                    normal: if hit.front { n } else { -n },
                    front: hit.front,
                })
            })
            .collect();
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
