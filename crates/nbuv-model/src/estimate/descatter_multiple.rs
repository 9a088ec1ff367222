//! Descattering of one frame with the multiple-scattering image model
//! ([`crate::render::multiple`]):
//!
//! `I = B_total + rho E_total + blur rho_bar`,
//!
//! where `rho_bar` is the albedo of the pixel's neighbourhood, through
//! which the light of neighbouring points enters the pixel. That makes the
//! descattering a small inverse problem per frame, solved by a fixed-point
//! iteration: from a first `rho_bar` (the frame's mean albedo), `rho_hat =
//! (I - B_total - blur rho_bar) / E_total`, then `rho_bar` again as the
//! average of `rho_hat` (signal-weighted per block, clamped to [0, 1.5], so
//! shadows and outliers cannot run away) over the blocks the traced blur
//! came from ([`MultipleView::neighbourhood`]). Shadows weigh little in
//! `rho_bar` (their signal is small), so the iteration stays stable there
//! and at depth edges.
//!
//! The per-pixel variance counts photon and read noise (at the operating
//! point, as [`super::descatter`]), the Monte Carlo noise of the traced
//! model parts, and a model error: `(epsilon I_model)^2`, with the relative
//! error `epsilon` found in situ from the calibration's residual. Pixels
//! whose albedo the model cannot tell from the medium's own light (the
//! model's own uncertainty above [`MultipleDescatterOptions::max_model_sigma`]
//! in albedo) are masked, not fused.

use super::descatter::{DescatterOptions, Descattered};
use super::{check_len, EstimateError};
use crate::render::multiple::MultipleView;

/// Options of [`descatter_multiple`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MultipleDescatterOptions {
    /// Operating point, read noise and the unlit threshold, as the single
    /// model's descattering.
    pub base: DescatterOptions,
    /// Fixed-point iterations.
    pub iterations: usize,
    /// Relative error of the model's image (from the calibration residual).
    pub model_rel_error: f64,
    /// Pixels whose albedo the model's own uncertainty (Monte Carlo and
    /// model error, without the photon noise) exceeds this are masked.
    pub max_model_sigma: f64,
}

impl MultipleDescatterOptions {
    /// Defaults around `base`: 8 iterations, no
    /// model error, masking at an albedo uncertainty of 0.25.
    pub fn new(base: DescatterOptions) -> Self {
        MultipleDescatterOptions {
            base,
            iterations: 8,
            model_rel_error: 0.0,
            max_model_sigma: 0.25,
        }
    }

    fn validate(&self) -> Result<(), EstimateError> {
        let bad = |name, value, message| {
            Err(EstimateError::BadParameter {
                name,
                value,
                message,
            })
        };
        if self.iterations > 100 {
            return bad("iterations", self.iterations as f64, "must be at most 100");
        }
        if !(self.model_rel_error.is_finite() && (0.0..1.0).contains(&self.model_rel_error)) {
            return bad("model_rel_error", self.model_rel_error, "must be in [0, 1)");
        }
        if !(self.max_model_sigma.is_finite() && self.max_model_sigma > 0.0) {
            return bad("max_model_sigma", self.max_model_sigma, "must be > 0");
        }
        Ok(())
    }
}

/// Descatter one frame with the multiple-scattering model `view` of its
/// view. `image_e`: measured image, e-; `saturated`: pixels at the full
/// well.
// long: one solve in order (usable pixels, the fixed-point iteration, the variance at the operating point) over the view's arrays; the steps are a few lines each
pub fn descatter_multiple(
    image_e: &[f32],
    view: &MultipleView,
    saturated: &[bool],
    opts: &MultipleDescatterOptions,
) -> Result<Descattered, EstimateError> {
    opts.validate()?;
    let (width, height) = (view.width, view.height);
    check_len("the image", image_e.len(), width, height)?;
    check_len("the saturation mask", saturated.len(), width, height)?;
    let n = width * height;
    let base = &opts.base;
    let usable: Vec<bool> = (0..n)
        .map(|k| {
            let (e, b, u, i) = (
                view.signal[k],
                view.backscatter[k],
                view.blur[k],
                image_e[k] as f64,
            );
            !saturated[k]
                && e.is_finite()
                && b.is_finite()
                && u.is_finite()
                && i.is_finite()
                && e > base.min_signal_e
        })
        .collect();
    // the first neighbourhood albedo: the frame's mean
    let (mut num, mut den) = (0.0, 0.0);
    for k in (0..n).filter(|&k| usable[k]) {
        num += image_e[k] as f64 - view.backscatter[k];
        den += view.signal[k] + view.blur[k];
    }
    let mean = if den > 0.0 {
        (num / den).clamp(0.0, 1.0)
    } else {
        base.rho_bar
    };
    let mut rho_bar = vec![mean; n];
    let mut rho = vec![0.0; n];
    let weight: Vec<f64> = (0..n)
        .map(|k| if usable[k] { view.signal[k] } else { 0.0 })
        .collect();
    for _ in 0..opts.iterations.max(1) {
        for k in 0..n {
            rho[k] = if usable[k] {
                (image_e[k] as f64 - view.backscatter[k] - view.blur[k] * rho_bar[k])
                    / view.signal[k]
            } else {
                0.0
            };
        }
        rho_bar = view.neighbourhood(&rho, &weight, mean);
    }
    let mut rho_hat = vec![0f32; n];
    let mut variance = vec![f32::INFINITY; n];
    let mut valid = vec![false; n];
    let mut model_variance = vec![0f32; n];
    let rn2 = base.read_noise_e * base.read_noise_e;
    for k in (0..n).filter(|&k| usable[k]) {
        let e = view.signal[k];
        let veil = view.backscatter[k] + view.blur[k] * rho_bar[k];
        let photons = base.rho_bar * e + veil.max(0.0) + rn2;
        let r = rho[k];
        // at the operating point, not at this pixel's estimate: a variance
        // that followed the estimate would weight low estimates up and bias
        // the fusion
        let op = base.rho_bar;
        let model_image = veil + op * e;
        let mc = view.backscatter_var[k]
            + op * op * view.signal_var[k]
            + rho_bar[k] * rho_bar[k] * view.blur_var[k];
        let model = mc + (opts.model_rel_error * model_image).powi(2);
        if model.sqrt() / e > opts.max_model_sigma {
            continue;
        }
        let v = (photons + model) / (e * e);
        if r.is_finite() && v.is_finite() && (v as f32).is_finite() {
            rho_hat[k] = r as f32;
            variance[k] = v as f32;
            model_variance[k] = (model / (e * e)) as f32;
            valid[k] = true;
        }
    }
    Ok(Descattered {
        width,
        height,
        rho_hat,
        variance,
        valid,
        model_variance,
    })
}

#[cfg(test)]
mod tests;
