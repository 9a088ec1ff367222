//! The LED's cone half-angle from the spot's edge on the sheet frames.
//!
//! Every pixel that sees the sheet has an angle `alpha` between the light's
//! axis and the direction from the light to its sheet point. The direct
//! light stops at `alpha = theta_c`, so the image, ordered by `alpha`,
//! steps down there. Per frame, a change-point fit (two straight lines in
//! `alpha`, one each side, with the split chosen to minimise the squared
//! error) locates the step; the frames' estimates are averaged and their
//! spread gives the standard error.

use serde::{Deserialize, Serialize};

use super::medium::{Sheet, SheetFrame};
use super::{CalibrationError, Estimate};

/// The fitted cone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConeFit {
    /// Cone half-angle, radians.
    pub half_angle_rad: Estimate,
    /// Each frame's estimate, radians.
    pub per_frame_rad: Vec<f64>,
}

/// Running sums for least-squares lines over a prefix of the sorted points.
#[derive(Debug, Clone, Copy, Default)]
struct Sums {
    n: f64,
    x: f64,
    xx: f64,
    y: f64,
    xy: f64,
    yy: f64,
}

impl Sums {
    fn add(mut self, x: f64, y: f64) -> Self {
        self.n += 1.0;
        self.x += x;
        self.xx += x * x;
        self.y += y;
        self.xy += x * y;
        self.yy += y * y;
        self
    }
    fn sub(self, o: Sums) -> Sums {
        Sums {
            n: self.n - o.n,
            x: self.x - o.x,
            xx: self.xx - o.xx,
            y: self.y - o.y,
            xy: self.xy - o.xy,
            yy: self.yy - o.yy,
        }
    }
    /// Residual sum of squares of the best line.
    fn sse(&self) -> f64 {
        if self.n < 3.0 {
            return f64::INFINITY;
        }
        let sxx = self.xx - self.x * self.x / self.n;
        let sxy = self.xy - self.x * self.y / self.n;
        let syy = self.yy - self.y * self.y / self.n;
        if sxx <= 0.0 {
            return syy.max(0.0);
        }
        (syy - sxy * sxy / sxx).max(0.0)
    }
}

/// Locate the step in one frame within `window_rad` of the nominal angle.
fn frame_edge(
    sheet: &Sheet,
    f: &SheetFrame,
    window_rad: f64,
    fi: usize,
) -> Result<f64, CalibrationError> {
    let k = &f.camera.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    if f.image_e.len() != w * h {
        return Err(CalibrationError::Input(format!(
            "frame {fi}: {} values for a {w} x {h} camera",
            f.image_e.len()
        )));
    }
    let theta0 = f.light.half_angle_rad;
    let origin = f.camera.position();
    let mut pts: Vec<(f64, f64)> = Vec::new();
    for j in 0..h {
        for i in 0..w {
            let idx = j * w + i;
            let y = f.image_e[idx] as f64;
            if f.saturated.get(idx).copied().unwrap_or(false) || !y.is_finite() {
                continue;
            }
            let Some(dir) = f.camera.ray_dir(i as f64, j as f64) else {
                continue;
            };
            let Some((_, p)) = sheet.intersect(origin, dir) else {
                continue;
            };
            let c = (p - f.light.position)
                .normalized()
                .dot(f.light.direction)
                .clamp(-1.0, 1.0);
            let a = c.acos();
            if (a - theta0).abs() <= window_rad {
                pts.push((a - theta0, y));
            }
        }
    }
    if pts.len() < 20 {
        return Err(CalibrationError::NotEnoughData(format!(
            "frame {fi}: {} pixels near the spot's edge (is the edge on the sheet and in view?)",
            pts.len()
        )));
    }
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut prefix = Vec::with_capacity(pts.len() + 1);
    prefix.push(Sums::default());
    for &(x, y) in &pts {
        let last = *prefix.last().expect("non-empty");
        prefix.push(last.add(x, y));
    }
    let total = *prefix.last().expect("non-empty");
    let mut best = (f64::INFINITY, 0usize);
    for (split, &left) in prefix.iter().enumerate().take(pts.len() - 3).skip(3) {
        let sse = left.sse() + total.sub(left).sse();
        if sse < best.0 {
            best = (sse, split);
        }
    }
    let s = best.1;
    if s == 0 {
        return Err(CalibrationError::Fit(format!(
            "frame {fi}: no step found at the spot's edge"
        )));
    }
    // The step lies between the last point left of the split and the first
    // right of it; it must be a drop (the inside is brighter).
    let mean = |a: usize, b: usize| pts[a..b].iter().map(|p| p.1).sum::<f64>() / (b - a) as f64;
    let nb = 20.min(s).min(pts.len() - s);
    if mean(s - nb, s) <= mean(s, s + nb) {
        return Err(CalibrationError::Fit(format!(
            "frame {fi}: the image does not drop at the fitted edge; is the LED on?"
        )));
    }
    Ok(theta0 + 0.5 * (pts[s - 1].0 + pts[s].0))
}

/// Fit the cone half-angle from sheet frames. The lights' configured
/// half-angles are the starting guess; the edge is searched within
/// `window_rad` of it.
pub fn fit_cone(
    sheet: &Sheet,
    frames: &[SheetFrame],
    window_rad: f64,
) -> Result<ConeFit, CalibrationError> {
    if frames.is_empty() {
        return Err(CalibrationError::Input("no sheet frames".into()));
    }
    let per: Vec<f64> = frames
        .iter()
        .enumerate()
        .map(|(fi, f)| frame_edge(sheet, f, window_rad, fi))
        .collect::<Result<_, _>>()?;
    let n = per.len() as f64;
    let mean = per.iter().sum::<f64>() / n;
    // Spread of the frames; with one frame, a floor of a hundredth of a degree.
    let floor = 0.01f64.to_radians();
    let se = if per.len() > 1 {
        let var = per.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
        (var / n).sqrt().max(floor / n.sqrt())
    } else {
        floor
    };
    Ok(ConeFit {
        half_angle_rad: Estimate::new(mean, se),
        per_frame_rad: per,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Albedo, Bvh, Camera, Intrinsics, Pose, SpotLight, Surface};
    use crate::math::Vec3;
    use crate::optics::{Medium, Sensor};
    use crate::render::{render, RenderSettings, Scene};

    #[test]
    fn finds_the_cone_of_the_rendered_spot() {
        let sheet = Sheet {
            center_m: [0.0, 0.0, 0.0],
            half_size_m: [0.3, 0.3],
            albedo: 0.9,
        };
        let mesh = crate::scenes::plane(Vec3::ZERO, 0.6, 0.6, 2, 2);
        let surface = Surface::new(mesh.clone(), Albedo::Uniform(0.9));
        let bvh = Bvh::new(&mesh);
        let scene = Scene {
            surface: &surface,
            bvh: &bvh,
            medium: Medium::new(4.0, 0.7),
        };
        let cam = Camera::new(
            Intrinsics::from_hfov(240, 180, 70f64.to_radians()),
            Pose::looking(Vec3::new(0.0, 0.0, 0.2), -Vec3::Z, Vec3::Y),
        );
        let truth = 22f64.to_radians();
        let frames: Vec<SheetFrame> = [0.02, 0.05, 0.08]
            .iter()
            .enumerate()
            .map(|(k, &b)| {
                let l = SpotLight::new(Vec3::new(b, 0.01, 0.2), -Vec3::Z, truth, 2500.0);
                let f = render(&scene, &cam, &l, &RenderSettings::default());
                let e = f.expose(&Sensor::default(), k as u64);
                // the fit starts from a nominal angle 2 deg off
                let nominal = SpotLight {
                    half_angle_rad: truth + 2f64.to_radians(),
                    ..l
                };
                SheetFrame {
                    camera: cam.clone(),
                    light: nominal,
                    image_e: e.electrons,
                    saturated: e.saturated,
                    frames_averaged: 1,
                    relative_intensity: 1.0,
                    noise_var_e2: None,
                }
            })
            .collect();
        let fit = fit_cone(&sheet, &frames, 5f64.to_radians()).unwrap();
        let err_deg = (fit.half_angle_rad.value - truth).to_degrees();
        assert!(err_deg.abs() < 0.05, "error {err_deg} deg: {fit:?}");
        assert!(
            (fit.half_angle_rad.value - truth).abs() < 3.0 * fit.half_angle_rad.std_error + 1e-4,
            "{fit:?}"
        );
        // an LED switched off gives an error, not a number
        let mut dark = frames[0].clone();
        dark.image_e.iter_mut().for_each(|v| *v = 0.0);
        assert!(fit_cone(&sheet, &[dark], 5f64.to_radians()).is_err());
    }
}
