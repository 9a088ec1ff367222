//! Per-face quality of one view (paper, "Variable Resolution" and
//! "Information Gain Calculation").
//!
//! Segments are mesh faces `k` of area `A_k`. `T_k(t)`: the valid pixels of
//! view `t` whose face id is `k`. Resolution `R_k = |T_k| / A_k` [px/m^2],
//! `gamma_k = R_k / R_min`, patches per face `lambda_k = A_k R_min`. With
//! `m_k` the mean per-pixel variance over `T_k`, the per-patch variance is
//! `m_k / gamma_k` for `gamma_k >= 1` (spatial averaging) and
//! `m_k exp(eta (1/gamma_k - 1))` for `gamma_k < 1` (the resolution
//! penalty, `eta = 10`); `Q_k = 1 / sigma_k^2`, 0 for faces not seen.
//!
//! For `gamma >= 1` the mean of `rho_hat` over `T_k` has variance
//! `m_k / |T_k| = sigma_k^2 / lambda_k`: the face's `lambda_k` patches are
//! independent measurements of quality `Q_k` each.

use super::{Descattered, EstimateError};

/// Parameters of the per-face quality.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct QualityParams {
    /// The desired resolution R_min, pixels per m^2 of surface.
    pub r_min_px_per_m2: f64,
    /// Penalty exponent eta for gamma < 1 (the paper's 10).
    pub eta: f64,
}

impl QualityParams {
    /// The paper's eta = 10 with the given `R_min`.
    pub fn new(r_min_px_per_m2: f64) -> Self {
        QualityParams {
            r_min_px_per_m2,
            eta: 10.0,
        }
    }

    /// Patches of a face of area `area_m2`: `lambda = A R_min`.
    #[inline]
    pub fn lambda(&self, area_m2: f64) -> f64 {
        area_m2 * self.r_min_px_per_m2
    }

    pub(crate) fn validate(&self) -> Result<(), EstimateError> {
        if !(self.r_min_px_per_m2.is_finite() && self.r_min_px_per_m2 > 0.0) {
            return Err(EstimateError::BadParameter {
                name: "r_min_px_per_m2",
                value: self.r_min_px_per_m2,
                message: "must be a positive number of pixels per m^2",
            });
        }
        if !(self.eta.is_finite() && self.eta >= 0.0) {
            return Err(EstimateError::BadParameter {
                name: "eta",
                value: self.eta,
                message: "must be >= 0",
            });
        }
        Ok(())
    }
}

/// Per-patch variance of a face seen at relative resolution `gamma` whose
/// pixels have mean variance `mean_pixel_variance`: spatial averaging for
/// `gamma >= 1`, the `exp(eta (1/gamma - 1))` penalty below. Infinite for
/// `gamma <= 0`.
#[inline]
pub fn patch_variance(mean_pixel_variance: f64, gamma: f64, eta: f64) -> f64 {
    if gamma.is_nan() || gamma <= 0.0 || !mean_pixel_variance.is_finite() {
        f64::INFINITY
    } else if gamma >= 1.0 {
        mean_pixel_variance / gamma
    } else {
        mean_pixel_variance * (eta * (1.0 / gamma - 1.0)).exp()
    }
}

/// What one view says about one face.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FaceQuality {
    /// |T_k|: valid pixels of the face.
    pub pixels: u32,
    /// Mean descattered albedo over those pixels.
    pub rho_hat: f64,
    /// m_k: mean per-pixel variance over them.
    pub mean_pixel_variance: f64,
    /// gamma_k = R_k / R_min.
    pub gamma: f64,
    /// Q_k = 1 / sigma_k^2, per patch (0: not seen).
    pub q: f64,
}

/// Per-face qualities of one view, indexed like the mesh's faces.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewQuality {
    pub faces: Vec<FaceQuality>,
}

impl ViewQuality {
    /// Per-patch quality Q_k of every face.
    pub fn q(&self) -> Vec<f64> {
        self.faces.iter().map(|f| f.q).collect()
    }

    /// Quality from a descattered frame and its face-id buffer (`-1`: no
    /// face). `areas_m2`: the mesh's face areas.
    pub fn from_frame(
        face_id: &[i32],
        d: &Descattered,
        areas_m2: &[f64],
        params: &QualityParams,
    ) -> Result<ViewQuality, EstimateError> {
        params.validate()?;
        super::check_len("the face-id buffer", face_id.len(), d.width, d.height)?;
        let nf = areas_m2.len();
        let mut count = vec![0u32; nf];
        let mut sum_rho = vec![0f64; nf];
        let mut sum_var = vec![0f64; nf];
        let mut sum_model = vec![0f64; nf];
        for (k, &f) in face_id.iter().enumerate() {
            if f < 0 || !d.valid[k] {
                continue;
            }
            let f = f as usize;
            if f >= nf {
                return Err(EstimateError::FaceCountMismatch {
                    what: "a face id in the face-id buffer",
                    len: f + 1,
                    faces: nf,
                });
            }
            count[f] += 1;
            sum_rho[f] += d.rho_hat[k] as f64;
            let model = d.model_variance.get(k).map_or(0.0, |&m| m as f64);
            sum_var[f] += d.variance[k] as f64 - model;
            sum_model[f] += model;
        }
        let faces = (0..nf)
            .map(|f| {
                let mut q = Self::face(count[f], sum_rho[f], sum_var[f], areas_m2[f], params);
                if q.q > 0.0 && sum_model[f] > 0.0 {
                    // the model's error is one error for the whole face
                    let v = 1.0 / q.q + sum_model[f] / count[f] as f64;
                    q.q = 1.0 / v;
                }
                q
            })
            .collect();
        Ok(ViewQuality { faces })
    }

    /// One face's quality from its pixel count and sums of `rho_hat` and of
    /// the per-pixel variance.
    pub fn face(
        pixels: u32,
        sum_rho_hat: f64,
        sum_variance: f64,
        area_m2: f64,
        params: &QualityParams,
    ) -> FaceQuality {
        if pixels == 0 || area_m2.is_nan() || area_m2 <= 0.0 {
            return FaceQuality::default();
        }
        let n = pixels as f64;
        let m = sum_variance / n;
        let gamma = n / area_m2 / params.r_min_px_per_m2;
        let v = patch_variance(m, gamma, params.eta);
        FaceQuality {
            pixels,
            rho_hat: sum_rho_hat / n,
            mean_pixel_variance: m,
            gamma,
            q: if v.is_finite() && v > 0.0 {
                1.0 / v
            } else {
                0.0
            },
        }
    }
}

/// Mean of `values` over the pixels of each face (with `valid` pixels
/// only); faces without pixels get `None`. Used for per-face ground truth.
pub fn face_means(
    face_id: &[i32],
    valid: &[bool],
    values: &[f64],
    faces: usize,
) -> Vec<Option<f64>> {
    let mut s = vec![0.0; faces];
    let mut c = vec![0u32; faces];
    for k in 0..face_id.len() {
        let f = face_id[k];
        if f >= 0 && (f as usize) < faces && valid[k] {
            s[f as usize] += values[k];
            c[f as usize] += 1;
        }
    }
    s.iter()
        .zip(&c)
        .map(|(&s, &c)| (c > 0).then(|| s / c as f64))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn penalty_and_averaging_rules() {
        // gamma = 4: spatial averaging divides by 4
        assert!((patch_variance(1.0, 4.0, 10.0) - 0.25).abs() < 1e-15);
        // continuous at gamma = 1
        assert!((patch_variance(2.0, 1.0, 10.0) - 2.0).abs() < 1e-15);
        assert!((patch_variance(2.0, 1.0 - 1e-9, 10.0) - 2.0).abs() < 1e-6);
        // gamma = 0.5: exp(10 (2 - 1)) = e^10
        assert!((patch_variance(1.0, 0.5, 10.0) / 10f64.exp() - 1.0).abs() < 1e-12);
        assert!(patch_variance(1.0, 0.0, 10.0).is_infinite());
    }

    #[test]
    fn quality_from_a_tiny_frame() {
        // faces 0 (area 1e-4 m^2) sees 4 pixels, face 1 one pixel, one pixel invalid.
        let face_id = [0, 0, 0, 0, 1, 1, -1, 0];
        let d = Descattered {
            width: 4,
            height: 2,
            rho_hat: vec![0.2, 0.4, 0.6, 0.8, 0.5, 9.0, 0.0, 0.0],
            variance: vec![
                1e-3,
                2e-3,
                3e-3,
                2e-3,
                4e-3,
                1.0,
                f32::INFINITY,
                f32::INFINITY,
            ],
            valid: vec![true, true, true, true, true, false, false, false],
            model_variance: vec![0.0; 8],
        };
        let p = QualityParams::new(1e4); // 1 px per cm^2
        let v = ViewQuality::from_frame(&face_id, &d, &[1e-4, 1e-4, 1e-4], &p).unwrap();
        let f0 = v.faces[0];
        assert_eq!(f0.pixels, 4);
        assert!((f0.rho_hat - 0.5).abs() < 1e-7);
        assert!((f0.gamma - 4.0).abs() < 1e-12);
        // m = 2e-3, sigma^2 = 2e-3 / 4
        assert!((f0.q - 2000.0).abs() < 1e-3, "{}", f0.q);
        let f1 = v.faces[1];
        assert_eq!(f1.pixels, 1);
        assert!((f1.gamma - 1.0).abs() < 1e-12);
        assert!((f1.q - 250.0).abs() < 1e-3);
        assert_eq!(v.faces[2].q, 0.0);
        assert!(ViewQuality::from_frame(&face_id, &d, &[1e-4], &p).is_err());
        // the same pixels, half of each variance the model's error: the
        // noise half averages over the 4 pixels, the model's does not
        let mut d = d;
        for k in 0..8 {
            d.model_variance[k] = d.variance[k] / 2.0;
        }
        let v = ViewQuality::from_frame(&face_id, &d, &[1e-4, 1e-4, 1e-4], &p).unwrap();
        // 1e-3 / 4 + 1e-3
        let want = 1.0 / (1e-3 / 4.0 + 1e-3);
        assert!(
            (v.faces[0].q - want).abs() < 1e-6 * want,
            "{}",
            v.faces[0].q
        );
    }
}
