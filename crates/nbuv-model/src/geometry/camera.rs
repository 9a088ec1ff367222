//! Pinhole camera with OpenCV's distortion model (k1, k2, p1, p2, k3).
//!
//! Pixel coordinates follow OpenCV: the centre of pixel (column i, row j) is
//! at (u, v) = (i, j); the camera frame has x right, y down, z forward.

use crate::geometry::pose::Pose;
use crate::math::Vec3;

/// OpenCV's five-coefficient distortion (radial k1 k2 k3, tangential p1 p2).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Distortion {
    #[serde(default)]
    pub k1: f64,
    #[serde(default)]
    pub k2: f64,
    #[serde(default)]
    pub p1: f64,
    #[serde(default)]
    pub p2: f64,
    #[serde(default)]
    pub k3: f64,
}

impl Distortion {
    pub fn is_zero(&self) -> bool {
        *self == Distortion::default()
    }

    /// Distort normalised image coordinates (x, y) = (X/Z, Y/Z).
    #[inline]
    pub fn apply(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
        (xd, yd)
    }

    /// Jacobian of [`Distortion::apply`] at (x, y): ((dxd/dx, dxd/dy), (dyd/dx, dyd/dy)).
    fn jacobian(&self, x: f64, y: f64) -> [[f64; 2]; 2] {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        // d radial / d r2
        let dr = self.k1 + r2 * (2.0 * self.k2 + 3.0 * r2 * self.k3);
        let dxx = radial + x * dr * 2.0 * x + 2.0 * self.p1 * y + self.p2 * 6.0 * x;
        let dxy = x * dr * 2.0 * y + 2.0 * self.p1 * x + self.p2 * 2.0 * y;
        let dyx = y * dr * 2.0 * x + self.p1 * 2.0 * x + 2.0 * self.p2 * y;
        let dyy = radial + y * dr * 2.0 * y + self.p1 * 6.0 * y + 2.0 * self.p2 * x;
        [[dxx, dxy], [dyx, dyy]]
    }

    /// Invert the distortion by Newton's method. Returns `None` if it does not
    /// converge to 1e-12 (outside the region where the model is invertible).
    pub fn remove(&self, xd: f64, yd: f64) -> Option<(f64, f64)> {
        if self.is_zero() {
            return Some((xd, yd));
        }
        let (mut x, mut y) = (xd, yd);
        for _ in 0..50 {
            let (fx, fy) = self.apply(x, y);
            let (ex, ey) = (fx - xd, fy - yd);
            if ex.abs() < 1e-13 && ey.abs() < 1e-13 {
                return Some((x, y));
            }
            let j = self.jacobian(x, y);
            let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            if !det.is_finite() || det.abs() < 1e-12 {
                return None;
            }
            x -= (j[1][1] * ex - j[0][1] * ey) / det;
            y -= (-j[1][0] * ex + j[0][0] * ey) / det;
        }
        None
    }
}

/// Intrinsic parameters, pixels.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intrinsics {
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels (OpenCV convention: pixel centres at integers).
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Lens distortion (OpenCV model); zero if absent.
    #[serde(default)]
    pub distortion: Distortion,
}

impl Intrinsics {
    /// An ideal pinhole with square pixels, principal point at the image
    /// centre and the given horizontal field of view.
    pub fn from_hfov(width: u32, height: u32, hfov_rad: f64) -> Self {
        let fx = 0.5 * width as f64 / (0.5 * hfov_rad).tan();
        Intrinsics {
            fx,
            fy: fx,
            cx: 0.5 * (width as f64 - 1.0),
            cy: 0.5 * (height as f64 - 1.0),
            width,
            height,
            distortion: Distortion::default(),
        }
    }

    /// Check the parameters; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        if self.width == 0 || self.height == 0 {
            return Err(format!(
                "image size must be positive, got {}x{}",
                self.width, self.height
            ));
        }
        use crate::limits::{FOCAL_MAX_PX, IMAGE_PIXELS_MAX, IMAGE_SIDE_MAX_PX};
        if self.width > IMAGE_SIDE_MAX_PX
            || self.height > IMAGE_SIDE_MAX_PX
            || self.width as u64 * self.height as u64 > IMAGE_PIXELS_MAX
        {
            return Err(format!(
                "image size {}x{} is larger than any camera (at most {IMAGE_SIDE_MAX_PX} a side, {IMAGE_PIXELS_MAX} pixels)",
                self.width, self.height
            ));
        }
        for (name, v) in [("fx", self.fx), ("fy", self.fy)] {
            if !(v.is_finite() && v > 0.0 && v <= FOCAL_MAX_PX) {
                return Err(format!(
                    "{name} must be a positive number of pixels up to {FOCAL_MAX_PX:e}, got {v}"
                ));
            }
        }
        for (name, v) in [("cx", self.cx), ("cy", self.cy)] {
            if !(v.is_finite() && v.abs() <= FOCAL_MAX_PX) {
                return Err(format!(
                    "{name} must be finite and within {FOCAL_MAX_PX:e} pixels, got {v}"
                ));
            }
        }
        let d = self.distortion;
        for (name, v) in [
            ("k1", d.k1),
            ("k2", d.k2),
            ("p1", d.p1),
            ("p2", d.p2),
            ("k3", d.k3),
        ] {
            if !v.is_finite() {
                return Err(format!("distortion {name} must be finite, got {v}"));
            }
        }
        // The distortion must be invertible over the whole image: check the
        // corners and edge midpoints round-trip.
        let (w, h) = (self.width as f64 - 1.0, self.height as f64 - 1.0);
        for (u, v) in [
            (0.0, 0.0),
            (w, 0.0),
            (0.0, h),
            (w, h),
            (0.5 * w, 0.0),
            (0.0, 0.5 * h),
            (w, 0.5 * h),
            (0.5 * w, h),
        ] {
            let ok = self.pixel_to_normalized(u, v).and_then(|(x, y)| {
                let (u2, v2) = self.normalized_to_pixel(x, y);
                ((u2 - u).abs() < 1e-6 && (v2 - v).abs() < 1e-6).then_some(())
            });
            if ok.is_none() {
                return Err(format!(
                    "the distortion coefficients are not invertible at pixel ({u}, {v}); check k1..k3, p1, p2"
                ));
            }
        }
        Ok(())
    }

    /// Undistorted normalised coordinates of pixel position (u, v).
    pub fn pixel_to_normalized(&self, u: f64, v: f64) -> Option<(f64, f64)> {
        let xd = (u - self.cx) / self.fx;
        let yd = (v - self.cy) / self.fy;
        self.distortion.remove(xd, yd)
    }

    /// Pixel position of undistorted normalised coordinates (x, y).
    #[inline]
    pub fn normalized_to_pixel(&self, x: f64, y: f64) -> (f64, f64) {
        let (xd, yd) = self.distortion.apply(x, y);
        (self.fx * xd + self.cx, self.fy * yd + self.cy)
    }

    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

/// A camera: intrinsics plus a camera-to-world pose.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    pub intrinsics: Intrinsics,
    pub pose: Pose,
}

impl Camera {
    pub fn new(intrinsics: Intrinsics, pose: Pose) -> Self {
        Camera { intrinsics, pose }
    }

    /// Centre of projection, world metres.
    pub fn position(&self) -> Vec3 {
        self.pose.position
    }

    /// Pixel position of a world point, `None` if behind the camera.
    pub fn project(&self, p_world: Vec3) -> Option<(f64, f64)> {
        let p = self.pose.to_local(p_world);
        if p.z <= 0.0 {
            return None;
        }
        Some(self.intrinsics.normalized_to_pixel(p.x / p.z, p.y / p.z))
    }

    /// Unit world direction of the ray through pixel position (u, v).
    pub fn ray_dir(&self, u: f64, v: f64) -> Option<Vec3> {
        let (x, y) = self.intrinsics.pixel_to_normalized(u, v)?;
        Some(self.pose.dir_to_world(Vec3::new(x, y, 1.0)).normalized())
    }

    /// Undistorted normalised coordinates (x, y) of every pixel centre, row
    /// major. `None` entries mark pixels where the distortion is not
    /// invertible. This is the camera's ray table: ray = R (x, y, 1).
    pub fn normalized_table(&self) -> Vec<Option<(f64, f64)>> {
        let k = &self.intrinsics;
        let mut out = Vec::with_capacity(k.pixel_count());
        for j in 0..k.height {
            for i in 0..k.width {
                out.push(k.pixel_to_normalized(i as f64, j as f64));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn distorted() -> Intrinsics {
        Intrinsics {
            fx: 520.0,
            fy: 515.0,
            cx: 321.5,
            cy: 238.2,
            width: 640,
            height: 480,
            distortion: Distortion {
                k1: -0.28,
                k2: 0.09,
                p1: 0.001,
                p2: -0.0007,
                k3: -0.01,
            },
        }
    }

    #[test]
    fn distortion_round_trips_over_the_image() {
        let k = distorted();
        assert!(k.validate().is_ok());
        for (u, v) in [(0.0, 0.0), (639.0, 479.0), (100.0, 400.0), (321.5, 238.2)] {
            let (x, y) = k.pixel_to_normalized(u, v).unwrap();
            let (u2, v2) = k.normalized_to_pixel(x, y);
            assert!(
                (u2 - u).abs() < 1e-8 && (v2 - v).abs() < 1e-8,
                "{u},{v} -> {u2},{v2}"
            );
        }
    }

    #[test]
    fn projection_inverts_ray() {
        let cam = Camera::new(
            distorted(),
            Pose::look_at(Vec3::new(0.0, 0.0, 0.3), Vec3::ZERO, Vec3::Y),
        );
        let d = cam.ray_dir(50.0, 70.0).unwrap();
        let p = cam.position() + d * 0.25;
        let (u, v) = cam.project(p).unwrap();
        assert!((u - 50.0).abs() < 1e-8 && (v - 70.0).abs() < 1e-8);
        assert!(cam.project(Vec3::new(0.0, 0.0, 1.0)).is_none());
    }

    #[test]
    fn bad_intrinsics_are_named() {
        let mut k = distorted();
        k.fx = -1.0;
        assert!(k.validate().unwrap_err().contains("fx"));
        let mut k = distorted();
        k.distortion.k1 = 5.0;
        k.distortion.k2 = -40.0;
        assert!(k.validate().unwrap_err().contains("distortion"));
    }
}
