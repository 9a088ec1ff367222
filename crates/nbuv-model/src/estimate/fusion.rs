//! Scalar per-face fusion of the views of a scan.
//!
//! [`FaceFusion`]: maximum likelihood (inverse-variance weighting, paper
//! eq. "estimator") with a prior: albedo uniform on [0, 1] has mean
//! [`RHO_PRIOR`] = 0.5 and variance 1/12, so `Q_prior = 12` per patch and
//! `Q_k^ML = Q_prior + sum_t Q_k(t)`, `rho_k^ML = (Q_prior rho_prior +
//! sum_t Q_k(t) rho_hat_k(t)) / Q_k^ML`, `sigma_k^ML = Q_k^ML^(-1/2)`.
//! Faces never seen keep the prior: finite gain, honest uncertainty.
//!
//! [`AveragingFusion`]: the "traditional" baseline, plain averaging of the
//! views' `rho_hat`; its per-patch variance is `sum_t sigma_t^2 / n^2`.
//! Faces never seen keep the prior.

use super::quality::ViewQuality;
use super::EstimateError;

/// Prior quality per patch: 1 / (1/12), albedo uniform on [0, 1].
pub const Q_PRIOR: f64 = 12.0;
/// Prior mean albedo.
pub const RHO_PRIOR: f64 = 0.5;

/// Maximum-likelihood fusion per face.
#[derive(Debug, Clone, PartialEq)]
pub struct FaceFusion {
    /// Patches per face, lambda_k = A_k R_min.
    pub lambda: Vec<f64>,
    /// sum_t Q_k(t) (prior excluded).
    pub q_sum: Vec<f64>,
    /// sum_t Q_k(t) rho_hat_k(t).
    pub q_rho_sum: Vec<f64>,
    /// Views fused so far.
    pub views: usize,
}

impl FaceFusion {
    /// Nothing fused yet: every face at the prior.
    pub fn new(lambda: Vec<f64>) -> Self {
        let n = lambda.len();
        FaceFusion {
            lambda,
            q_sum: vec![0.0; n],
            q_rho_sum: vec![0.0; n],
            views: 0,
        }
    }

    /// Fuse one view.
    pub fn add_view(&mut self, v: &ViewQuality) -> Result<(), EstimateError> {
        if v.faces.len() != self.lambda.len() {
            return Err(EstimateError::FaceCountMismatch {
                what: "the view's qualities",
                len: v.faces.len(),
                faces: self.lambda.len(),
            });
        }
        for (k, f) in v.faces.iter().enumerate() {
            if f.q > 0.0 && f.q.is_finite() && f.rho_hat.is_finite() {
                self.q_sum[k] += f.q;
                self.q_rho_sum[k] += f.q * f.rho_hat;
            }
        }
        self.views += 1;
        Ok(())
    }

    /// Q_k^ML including the prior, per face.
    pub fn q_ml(&self) -> Vec<f64> {
        self.q_sum.iter().map(|q| Q_PRIOR + q).collect()
    }

    /// The fused albedo per face.
    pub fn rho_ml(&self) -> Vec<f64> {
        self.q_sum
            .iter()
            .zip(&self.q_rho_sum)
            .map(|(q, qr)| (Q_PRIOR * RHO_PRIOR + qr) / (Q_PRIOR + q))
            .collect()
    }

    /// The fused per-patch standard deviation sigma_k^ML per face.
    pub fn sigma_ml(&self) -> Vec<f64> {
        self.q_ml().iter().map(|q| 1.0 / q.sqrt()).collect()
    }
}

/// Plain averaging per face (the fixed-baseline "traditional" process).
#[derive(Debug, Clone, PartialEq)]
pub struct AveragingFusion {
    pub lambda: Vec<f64>,
    /// Views that saw each face.
    pub count: Vec<u32>,
    /// sum_t rho_hat_k(t).
    pub rho_sum: Vec<f64>,
    /// sum_t sigma_k^2(t), per patch.
    pub variance_sum: Vec<f64>,
}

impl AveragingFusion {
    pub fn new(lambda: Vec<f64>) -> Self {
        let n = lambda.len();
        AveragingFusion {
            lambda,
            count: vec![0; n],
            rho_sum: vec![0.0; n],
            variance_sum: vec![0.0; n],
        }
    }

    /// Average in one view.
    pub fn add_view(&mut self, v: &ViewQuality) -> Result<(), EstimateError> {
        if v.faces.len() != self.lambda.len() {
            return Err(EstimateError::FaceCountMismatch {
                what: "the view's qualities",
                len: v.faces.len(),
                faces: self.lambda.len(),
            });
        }
        for (k, f) in v.faces.iter().enumerate() {
            if f.q > 0.0 && f.q.is_finite() && f.rho_hat.is_finite() {
                self.count[k] += 1;
                self.rho_sum[k] += f.rho_hat;
                self.variance_sum[k] += 1.0 / f.q;
            }
        }
        Ok(())
    }

    /// The averaged albedo (prior mean where never seen).
    pub fn rho(&self) -> Vec<f64> {
        self.count
            .iter()
            .zip(&self.rho_sum)
            .map(|(&c, &s)| if c > 0 { s / c as f64 } else { RHO_PRIOR })
            .collect()
    }

    /// Per-patch standard deviation of the average, `sqrt(sum sigma^2) / n`
    /// (the prior's where never seen).
    pub fn sigma(&self) -> Vec<f64> {
        self.count
            .iter()
            .zip(&self.variance_sum)
            .map(|(&c, &v)| {
                if c > 0 {
                    v.sqrt() / c as f64
                } else {
                    (1.0 / Q_PRIOR).sqrt()
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimate::quality::FaceQuality;

    fn view(q: &[f64], rho: &[f64]) -> ViewQuality {
        ViewQuality {
            faces: q
                .iter()
                .zip(rho)
                .map(|(&q, &r)| FaceQuality {
                    pixels: (q > 0.0) as u32,
                    rho_hat: r,
                    mean_pixel_variance: 0.0,
                    gamma: 1.0,
                    q,
                })
                .collect(),
        }
    }

    #[test]
    fn ml_is_inverse_variance_weighting_with_the_prior() {
        let mut f = FaceFusion::new(vec![1.0, 2.0]);
        f.add_view(&view(&[100.0, 0.0], &[0.2, 0.0])).unwrap();
        f.add_view(&view(&[300.0, 0.0], &[0.6, 0.0])).unwrap();
        let rho = f.rho_ml();
        // (12 * 0.5 + 100 * 0.2 + 300 * 0.6) / 412
        assert!((rho[0] - (6.0 + 20.0 + 180.0) / 412.0).abs() < 1e-12);
        assert!((f.sigma_ml()[0] - 1.0 / 412f64.sqrt()).abs() < 1e-12);
        // unseen face: the prior
        assert_eq!(rho[1], 0.5);
        assert!((f.sigma_ml()[1] - (1.0f64 / 12.0).sqrt()).abs() < 1e-12);
        assert!(f.add_view(&view(&[1.0], &[0.0])).is_err());
    }

    #[test]
    fn averaging_variance_is_sum_over_n_squared() {
        let mut a = AveragingFusion::new(vec![1.0]);
        a.add_view(&view(&[100.0], &[0.2])).unwrap();
        a.add_view(&view(&[25.0], &[0.6])).unwrap();
        assert!((a.rho()[0] - 0.4).abs() < 1e-12);
        // (0.01 + 0.04) / 4
        assert!((a.sigma()[0].powi(2) - 0.0125).abs() < 1e-12);
    }
}
