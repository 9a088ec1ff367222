//! Camera rays: where in its pixel a sample starts (the pixel filter) and
//! the world direction through that image point (OpenCV intrinsics and
//! distortion, as [`Camera::ray_dir`]).

use rand::Rng;

use crate::geometry::Camera;
use crate::math::Vec3;

/// What a pixel measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PixelFilter {
    /// The radiance along the ray through the pixel's centre (as the
    /// image-formation model renders; pixel by pixel comparable with it).
    #[default]
    Center,
    /// The mean radiance over the pixel's square `[i - 1/2, i + 1/2] x
    /// [j - 1/2, j + 1/2]` (what a sensor pixel integrates, and what the
    /// Mitsuba reference frames hold).
    Box,
}

impl std::str::FromStr for PixelFilter {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "center" => Ok(PixelFilter::Center),
            "box" => Ok(PixelFilter::Box),
            other => Err(format!(
                "unknown pixel filter {other:?}: use \"center\" or \"box\""
            )),
        }
    }
}

/// Generates the camera rays of a frame.
pub struct CameraRays<'a> {
    camera: &'a Camera,
    filter: PixelFilter,
    /// Ray direction through each pixel's centre (`None` where the
    /// distortion is not invertible), row-major.
    centers: Vec<Option<Vec3>>,
}

impl<'a> CameraRays<'a> {
    pub fn new(camera: &'a Camera, filter: PixelFilter) -> Self {
        let k = &camera.intrinsics;
        let mut centers = Vec::with_capacity(k.pixel_count());
        for j in 0..k.height {
            for i in 0..k.width {
                centers.push(camera.ray_dir(i as f64, j as f64));
            }
        }
        CameraRays {
            camera,
            filter,
            centers,
        }
    }

    /// Centre of projection, world metres.
    pub fn origin(&self) -> Vec3 {
        self.camera.position()
    }

    /// The unit world direction of one sample of pixel (column `i`, row
    /// `j`); `None` where the image point has no ray (distortion not
    /// invertible there). The box filter draws the image point uniformly
    /// over the pixel's square.
    #[inline]
    pub fn sample(&self, i: usize, j: usize, rng: &mut impl Rng) -> Option<Vec3> {
        let at = (rng.gen(), rng.gen());
        self.sample_at(i, j, at)
    }

    /// The direction through the point `(du, dv)` (each in [0, 1)) of pixel
    /// `(i, j)`'s square with the box filter (`(1/2, 1/2)` is the centre);
    /// the centre whatever `(du, dv)` with the centre filter.
    #[inline]
    pub fn sample_at(&self, i: usize, j: usize, (du, dv): (f64, f64)) -> Option<Vec3> {
        let w = self.camera.intrinsics.width as usize;
        match self.filter {
            PixelFilter::Center => self.centers[j * w + i],
            PixelFilter::Box => self
                .camera
                .ray_dir(i as f64 + du - 0.5, j as f64 + dv - 0.5),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Intrinsics, Pose};
    use rand::SeedableRng;

    #[test]
    fn box_samples_cover_the_pixel_square_and_centre_samples_the_centre() {
        let k = Intrinsics {
            fx: 100.0,
            fy: 100.0,
            cx: 8.0,
            cy: 8.0,
            width: 16,
            height: 16,
            distortion: Default::default(),
        };
        let cam = Camera::new(k, Pose::looking(Vec3::ZERO, Vec3::Z, -Vec3::Y));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let c = CameraRays::new(&cam, PixelFilter::Center);
        let d = c.sample(3, 5, &mut rng).unwrap();
        let (u, v) = cam.project(d).unwrap();
        assert!((u - 3.0).abs() < 1e-9 && (v - 5.0).abs() < 1e-9);
        let b = CameraRays::new(&cam, PixelFilter::Box);
        let (mut lo, mut hi, mut sum) = ([f64::MAX; 2], [f64::MIN; 2], [0.0; 2]);
        let n = 4000;
        for _ in 0..n {
            let (u, v) = cam.project(b.sample(3, 5, &mut rng).unwrap()).unwrap();
            for (a, x) in [u - 3.0, v - 5.0].into_iter().enumerate() {
                lo[a] = lo[a].min(x);
                hi[a] = hi[a].max(x);
                sum[a] += x;
            }
        }
        for a in 0..2 {
            assert!(lo[a] >= -0.5 && lo[a] < -0.49, "{lo:?}");
            assert!(hi[a] <= 0.5 && hi[a] > 0.49, "{hi:?}");
            // mean of U(-1/2, 1/2): 0 with sd 0.29 / sqrt(n) = 0.0046
            assert!((sum[a] / n as f64).abs() < 0.02, "{sum:?}");
        }
    }
}
