//! The medium fitted in situ on a flat white sheet (paper, "Experiment"):
//! camera and LED in known states above a sheet of known albedo, then
//!
//! `argmin over (beta, g, C0 [, omega, offset]) of || rho_s E + B + offset - I ||^2`
//!
//! weighted by each pixel's noise variance. C0 (and `C0 omega`, the offset)
//! enter the model linearly, so for each trial `(beta, g)` they are solved
//! for exactly (variable projection) and Levenberg–Marquardt runs over the
//! two nonlinear parameters only. Standard errors come from the full
//! Jacobian at the solution, inflated by the reduced chi-square when the
//! residual exceeds the noise; a residual far above the noise raises a
//! warning instead of passing silently.
//!
//! The model is the renderer's: D, A (ambient quadrature with nothing
//! occluding: the sheet is flat) and B along each camera ray, per unit C0.

use std::f64::consts::PI;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::linalg::{inverse_spd, solve_spd, weighted_lstsq};
use super::{CalibrationError, Estimate};
use crate::geometry::{Camera, SpotLight};
use crate::math::Vec3;
use crate::optics::{
    ambient_irradiance, direct_irradiance, inscattered_radiance, AmbientQuadrature, LineQuadrature,
    Medium, NoOccluder, Unoccluded,
};

/// The flat calibration sheet: horizontal, facing up (+z), axis-aligned.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sheet {
    /// Centre of the sheet, world metres.
    pub center_m: [f64; 3],
    /// Half extents along world x and y, metres.
    pub half_size_m: [f64; 2],
    /// Albedo of the sheet (about 1 for white paper).
    pub albedo: f64,
}

impl Sheet {
    /// Where the ray `origin + t dir` meets the sheet, as `(t, point)`, or
    /// `None` if it misses (parallel, behind, or outside the extent).
    pub fn intersect(&self, origin: Vec3, dir: Vec3) -> Option<(f64, Vec3)> {
        if dir.z.abs() < 1e-12 {
            return None;
        }
        let t = (self.center_m[2] - origin.z) / dir.z;
        if !(t > 0.0 && t.is_finite()) {
            return None;
        }
        let p = origin + dir * t;
        let inside = (p.x - self.center_m[0]).abs() <= self.half_size_m[0]
            && (p.y - self.center_m[1]).abs() <= self.half_size_m[1];
        inside.then_some((t, p))
    }
}

/// One calibration state: where camera and light were, and what was seen.
#[derive(Debug, Clone)]
pub struct SheetFrame {
    pub camera: Camera,
    /// The light as placed; its `c0` is ignored (it is fitted).
    pub light: SpotLight,
    /// LED-on minus LED-off (dark) frame, e- per pixel, row-major.
    pub image_e: Vec<f32>,
    /// Pixels saturated in either frame: no information.
    pub saturated: Vec<bool>,
    /// Frames averaged into `image_e` (its noise variance is divided by it).
    pub frames_averaged: u32,
}

/// How the medium is fitted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MediumFitOptions {
    /// Starting extinction, 1/m. Default 3.
    pub initial_beta_per_m: f64,
    /// Starting anisotropy. Default 0.5.
    pub initial_g: f64,
    /// Also fit the single-scattering albedo omega. Default false (omega = 1).
    pub fit_omega: bool,
    /// Also fit a constant offset, e- (residual black level). Default false.
    pub fit_offset: bool,
    /// Pixels used per frame, evenly spread over the usable ones. Default 500.
    pub pixels_per_frame: usize,
    /// Pixels whose sheet point lies within this angle of the cone's edge
    /// (seen from the light) are left out: the edge's exact position is the
    /// cone fit's business. Radians, default 1.5 deg.
    pub cone_margin_rad: f64,
    /// Read noise of the sensor, e- RMS (weights). Default 13.1.
    pub read_noise_e: f64,
    /// Pixels below this many noise standard deviations carry (almost) no
    /// light and are left out ("unlit"). Default 3.
    pub min_snr: f64,
    /// Levenberg–Marquardt iterations at most. Default 40.
    pub max_iterations: usize,
    /// A reduced chi-square above this raises a warning. Default 2.
    pub warn_reduced_chi2: f64,
    /// Quadrature of A in the model.
    pub ambient: AmbientQuadrature,
    /// Quadrature of B in the model.
    pub backscatter: LineQuadrature,
}

impl Default for MediumFitOptions {
    fn default() -> Self {
        MediumFitOptions {
            initial_beta_per_m: 3.0,
            initial_g: 0.5,
            fit_omega: false,
            fit_offset: false,
            pixels_per_frame: 500,
            cone_margin_rad: 1.5f64.to_radians(),
            read_noise_e: 13.1,
            min_snr: 3.0,
            max_iterations: 40,
            warn_reduced_chi2: 2.0,
            ambient: AmbientQuadrature::DEFAULT,
            backscatter: LineQuadrature::BACKSCATTER,
        }
    }
}

/// The fitted medium and how far to trust it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MediumFit {
    /// Extinction beta, 1/m.
    pub beta_per_m: Estimate,
    /// Henyey–Greenstein anisotropy g.
    pub g: Estimate,
    /// Source intensity C0 with the camera constant folded in, e- m^2/sr.
    pub c0: Estimate,
    /// Single-scattering albedo, when fitted.
    pub omega: Option<Estimate>,
    /// Constant offset, e-, when fitted.
    pub offset_e: Option<Estimate>,
    /// Names of the parameters, in the order of `correlation`.
    pub parameters: Vec<String>,
    /// Correlation matrix of the parameters, row-major.
    pub correlation: Vec<f64>,
    /// RMS of the residual I - model over the pixels used, e-.
    pub residual_rms_e: f64,
    /// RMS of the residual relative to the measured value.
    pub residual_rms_relative: f64,
    /// Weighted sum of squared residuals per degree of freedom (1 when the
    /// residual is noise).
    pub reduced_chi2: f64,
    /// Pixels the fit used.
    pub pixels_used: usize,
    /// Levenberg–Marquardt iterations taken.
    pub iterations: usize,
    /// Reasons to distrust the numbers; empty when the fit looks sound.
    pub warnings: Vec<String>,
}

impl MediumFit {
    /// The fitted medium (omega 1 unless fitted).
    pub fn medium(&self) -> Medium {
        Medium {
            beta_per_m: self.beta_per_m.value,
            g: self.g.value,
            omega: self.omega.map_or(1.0, |o| o.value),
        }
    }
}

/// A pixel the fit uses, with its fixed geometry.
#[derive(Debug, Clone, Copy)]
struct Sample {
    frame: usize,
    point: Vec3,
    dir: Vec3,
    range_m: f64,
    y_e: f64,
    weight: f64,
}

/// The model's two parts per unit C0 at one pixel: the direct surface term
/// `rho D exp(-beta l) / pi` and the scattered part `rho A exp(-beta l) / pi
/// + B`, both for omega = 1 (the scattered part is proportional to omega).
fn pixel_parts(
    sheet: &Sheet,
    light: &SpotLight,
    medium: &Medium,
    origin: Vec3,
    s: &Sample,
    opts: &MediumFitOptions,
) -> (f64, f64) {
    let unit = SpotLight { c0: 1.0, ..*light };
    let n = Vec3::Z;
    let t = (-medium.beta_per_m * s.range_m).exp() / PI;
    let d = direct_irradiance(&unit, medium, s.point, n, true);
    let a = ambient_irradiance(
        &unit,
        medium,
        &Unoccluded,
        &NoOccluder,
        s.point,
        n,
        opts.ambient,
    );
    let b = inscattered_radiance(
        &unit,
        medium,
        &Unoccluded,
        origin,
        s.dir,
        s.range_m,
        opts.backscatter,
    );
    (sheet.albedo * d * t, sheet.albedo * a * t + b)
}

/// Pick the usable pixels of every frame.
fn select_samples(
    sheet: &Sheet,
    frames: &[SheetFrame],
    opts: &MediumFitOptions,
) -> Result<Vec<Sample>, CalibrationError> {
    let mut out = Vec::new();
    for (fi, f) in frames.iter().enumerate() {
        let k = &f.camera.intrinsics;
        let (w, h) = (k.width as usize, k.height as usize);
        if f.image_e.len() != w * h || f.saturated.len() != w * h {
            return Err(CalibrationError::Input(format!(
                "frame {fi}: image has {} values and the mask {}, the camera {w} x {h} = {} pixels",
                f.image_e.len(),
                f.saturated.len(),
                w * h
            )));
        }
        let n_avg = f.frames_averaged.max(1) as f64;
        let cos_lo = (f.light.half_angle_rad + opts.cone_margin_rad).cos();
        let cos_hi = (f.light.half_angle_rad - opts.cone_margin_rad)
            .max(0.0)
            .cos();
        let origin = f.camera.position();
        let mut usable = Vec::new();
        for j in 0..h {
            for i in 0..w {
                let idx = j * w + i;
                let y = f.image_e[idx] as f64;
                if f.saturated[idx] || !y.is_finite() {
                    continue;
                }
                let Some(dir) = f.camera.ray_dir(i as f64, j as f64) else {
                    continue;
                };
                let Some((t, p)) = sheet.intersect(origin, dir) else {
                    continue;
                };
                let cos_axis = (p - f.light.position).normalized().dot(f.light.direction);
                if cos_axis > cos_lo && cos_axis < cos_hi {
                    continue;
                }
                let var = (y.max(0.0) + 2.0 * opts.read_noise_e.powi(2)) / n_avg;
                if y < opts.min_snr * var.sqrt() {
                    continue;
                }
                usable.push(Sample {
                    frame: fi,
                    point: p,
                    dir,
                    range_m: t,
                    y_e: y,
                    weight: 1.0 / var,
                });
            }
        }
        if usable.is_empty() {
            return Err(CalibrationError::NotEnoughData(format!(
                "frame {fi}: no pixel sees the sheet with usable light"
            )));
        }
        let stride = (usable.len() as f64 / opts.pixels_per_frame.max(1) as f64).max(1.0);
        let mut x = 0.0;
        while (x as usize) < usable.len() {
            out.push(usable[x as usize]);
            x += stride;
        }
    }
    Ok(out)
}

/// The per-pixel parts for a trial medium.
fn parts(
    sheet: &Sheet,
    frames: &[SheetFrame],
    samples: &[Sample],
    medium: &Medium,
    opts: &MediumFitOptions,
) -> Vec<(f64, f64)> {
    samples
        .par_iter()
        .map(|s| {
            let f = &frames[s.frame];
            pixel_parts(sheet, &f.light, medium, f.camera.position(), s, opts)
        })
        .collect()
}

/// Regressors of the linear parameters: `[C0]`, or `[C0, C0 omega]`, plus
/// the offset's column.
fn design(p: &[(f64, f64)], opts: &MediumFitOptions) -> Vec<Vec<f64>> {
    p.iter()
        .map(|&(d, s)| {
            let mut row = if opts.fit_omega {
                vec![d, s]
            } else {
                vec![d + s]
            };
            if opts.fit_offset {
                row.push(1.0);
            }
            row
        })
        .collect()
}

/// Weighted residuals after solving the linear parameters exactly.
fn projected(
    samples: &[Sample],
    p: &[(f64, f64)],
    opts: &MediumFitOptions,
) -> Option<(Vec<f64>, Vec<f64>)> {
    let x = design(p, opts);
    let y: Vec<f64> = samples.iter().map(|s| s.y_e).collect();
    let w: Vec<f64> = samples.iter().map(|s| s.weight).collect();
    let (lin, _) = weighted_lstsq(&x, &y, &w)?;
    let r = x
        .iter()
        .zip(samples)
        .map(|(row, s)| {
            let m: f64 = row.iter().zip(&lin).map(|(a, b)| a * b).sum();
            (s.y_e - m) * s.weight.sqrt()
        })
        .collect();
    Some((r, lin))
}

const G_MAX: f64 = 0.95;

fn clamp_params(beta: f64, g: f64) -> (f64, f64) {
    (beta.clamp(1e-3, 1e3), g.clamp(-G_MAX, G_MAX))
}

/// Levenberg–Marquardt over (beta, g) on the projected residual, from
/// `(beta0, g0)`; returns the solution and the iterations taken.
fn levenberg_marquardt(
    sheet: &Sheet,
    frames: &[SheetFrame],
    samples: &[Sample],
    opts: &MediumFitOptions,
    beta0: f64,
    g0: f64,
) -> Result<(f64, f64, usize), CalibrationError> {
    let cost_at = |beta: f64, g: f64| -> Option<(f64, Vec<f64>)> {
        let p = parts(sheet, frames, samples, &Medium::new(beta, g), opts);
        let (r, _) = projected(samples, &p, opts)?;
        Some((r.iter().map(|v| v * v).sum(), r))
    };
    let (mut beta, mut g) = clamp_params(beta0, g0);
    let (mut cost, mut r) = cost_at(beta, g)
        .ok_or_else(|| CalibrationError::Fit("singular linear sub-problem at the start".into()))?;
    let mut lambda = 1e-3;
    let mut iterations = 0;
    for it in 0..opts.max_iterations {
        iterations = it + 1;
        // Forward-difference Jacobian of the projected residual.
        let hb = 1e-4 * beta.max(1e-2);
        let hg = if g + 1e-4 > G_MAX { -1e-4 } else { 1e-4 };
        let (_, rb) = cost_at(beta + hb, g)
            .ok_or_else(|| CalibrationError::Fit("singular linear sub-problem".into()))?;
        let (_, rg) = cost_at(beta, g + hg)
            .ok_or_else(|| CalibrationError::Fit("singular linear sub-problem".into()))?;
        let jb: Vec<f64> = rb.iter().zip(&r).map(|(a, b)| (a - b) / hb).collect();
        let jg: Vec<f64> = rg.iter().zip(&r).map(|(a, b)| (a - b) / hg).collect();
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        let jtj = [dot(&jb, &jb), dot(&jb, &jg), dot(&jg, &jg)];
        let jtr = [dot(&jb, &r), dot(&jg, &r)];
        let mut improved = false;
        for _ in 0..12 {
            let a = [
                jtj[0] * (1.0 + lambda),
                jtj[1],
                jtj[1],
                jtj[2] * (1.0 + lambda),
            ];
            let Some(step) = solve_spd(&a, &[-jtr[0], -jtr[1]]) else {
                lambda *= 10.0;
                continue;
            };
            let (nb, ng) = clamp_params(beta + step[0], g + step[1]);
            match cost_at(nb, ng) {
                Some((c, nr)) if c < cost => {
                    let rel = (cost - c) / cost.max(1e-300);
                    let moved = ((nb - beta) / beta).abs().max((ng - g).abs());
                    beta = nb;
                    g = ng;
                    cost = c;
                    r = nr;
                    lambda = (lambda * 0.3).max(1e-9);
                    improved = true;
                    if rel < 1e-10 || moved < 1e-7 {
                        lambda = f64::INFINITY; // converged
                    }
                    break;
                }
                _ => lambda *= 10.0,
            }
        }
        if !improved || !lambda.is_finite() {
            break;
        }
    }

    Ok((beta, g, iterations))
}

/// Fit the medium to the sheet frames.
pub fn fit_medium(
    sheet: &Sheet,
    frames: &[SheetFrame],
    opts: &MediumFitOptions,
) -> Result<MediumFit, CalibrationError> {
    if frames.is_empty() {
        return Err(CalibrationError::Input("no sheet frames".into()));
    }
    if !(sheet.albedo > 0.0 && sheet.albedo.is_finite()) {
        return Err(CalibrationError::Input(format!(
            "sheet albedo must be > 0, got {}",
            sheet.albedo
        )));
    }
    let samples = select_samples(sheet, frames, opts)?;
    let n_lin = 1 + usize::from(opts.fit_omega) + usize::from(opts.fit_offset);
    let n_par = 2 + n_lin;
    if samples.len() < 4 * n_par {
        return Err(CalibrationError::NotEnoughData(format!(
            "{} usable pixels for {n_par} parameters",
            samples.len()
        )));
    }
    // Weights from the measured values first, then (Pearson) from the
    // model at the first solution: weighting by the noisy measurement
    // biases the fit low by about one count per pixel.
    let mut samples = samples;
    let (b0, g0) = clamp_params(opts.initial_beta_per_m, opts.initial_g);
    let (mut beta, mut g, mut iterations) =
        levenberg_marquardt(sheet, frames, &samples, opts, b0, g0)?;
    for _ in 0..2 {
        let p = parts(sheet, frames, &samples, &Medium::new(beta, g), opts);
        let (_, lin) = projected(&samples, &p, opts)
            .ok_or_else(|| CalibrationError::Fit("singular linear sub-problem".into()))?;
        let x = design(&p, opts);
        for (s, row) in samples.iter_mut().zip(&x) {
            let m: f64 = row.iter().zip(&lin).map(|(a, b)| a * b).sum();
            let n_avg = frames[s.frame].frames_averaged.max(1) as f64;
            s.weight = n_avg / (m.max(0.0) + 2.0 * opts.read_noise_e.powi(2));
        }
        let (nb, ng, it) = levenberg_marquardt(sheet, frames, &samples, opts, beta, g)?;
        beta = nb;
        g = ng;
        iterations += it;
    }

    // Linear parameters at the solution and the full Jacobian in the
    // natural parameters (beta, g, C0 [, omega] [, offset]).
    let medium = Medium::new(beta, g);
    let p0 = parts(sheet, frames, &samples, &medium, opts);
    let (_, lin) = projected(&samples, &p0, opts)
        .ok_or_else(|| CalibrationError::Fit("singular linear sub-problem at the end".into()))?;
    let c0 = lin[0];
    let omega = if opts.fit_omega { lin[1] / c0 } else { 1.0 };
    let offset = if opts.fit_offset { lin[n_lin - 1] } else { 0.0 };
    let hb = 1e-4 * beta.max(1e-2);
    let hg = if g + 1e-4 > G_MAX { -1e-4 } else { 1e-4 };
    let pb = parts(sheet, frames, &samples, &Medium::new(beta + hb, g), opts);
    let pg = parts(sheet, frames, &samples, &Medium::new(beta, g + hg), opts);
    let model = |(d, s): (f64, f64)| c0 * (d + omega * s) + offset;
    let mut names = vec!["beta_per_m".to_string(), "g".into(), "c0".into()];
    if opts.fit_omega {
        names.push("omega".into());
    }
    if opts.fit_offset {
        names.push("offset_e".into());
    }
    let jac: Vec<Vec<f64>> = (0..samples.len())
        .map(|i| {
            let m0 = model(p0[i]);
            let mut row = vec![
                (model(pb[i]) - m0) / hb,
                (model(pg[i]) - m0) / hg,
                p0[i].0 + omega * p0[i].1,
            ];
            if opts.fit_omega {
                row.push(c0 * p0[i].1);
            }
            if opts.fit_offset {
                row.push(1.0);
            }
            row
        })
        .collect();
    let mut jtwj = vec![0.0; n_par * n_par];
    for (row, s) in jac.iter().zip(&samples) {
        for a in 0..n_par {
            for b in 0..n_par {
                jtwj[a * n_par + b] += s.weight * row[a] * row[b];
            }
        }
    }
    let residuals: Vec<f64> = samples
        .iter()
        .zip(&p0)
        .map(|(s, &p)| s.y_e - model(p))
        .collect();
    let chi2: f64 = residuals
        .iter()
        .zip(&samples)
        .map(|(r, s)| r * r * s.weight)
        .sum();
    let dof = (samples.len() - n_par) as f64;
    let reduced_chi2 = chi2 / dof;
    let cov = inverse_spd(&jtwj, n_par).ok_or_else(|| {
        CalibrationError::Fit(
            "the parameters are not determined by these frames (singular normal matrix); \
             add states with other light-camera baselines"
                .into(),
        )
    })?;
    let inflate = reduced_chi2.max(1.0);
    let se: Vec<f64> = (0..n_par)
        .map(|k| (cov[k * n_par + k] * inflate).sqrt())
        .collect();
    let correlation: Vec<f64> = (0..n_par * n_par)
        .map(|k| {
            let (a, b) = (k / n_par, k % n_par);
            cov[k] / (cov[a * n_par + a] * cov[b * n_par + b]).sqrt()
        })
        .collect();
    let n = samples.len() as f64;
    let residual_rms_e = (residuals.iter().map(|r| r * r).sum::<f64>() / n).sqrt();
    let residual_rms_relative = (residuals
        .iter()
        .zip(&samples)
        .map(|(r, s)| (r / s.y_e).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();

    let mut warnings = Vec::new();
    if reduced_chi2 > opts.warn_reduced_chi2 {
        warnings.push(format!(
            "the residual is {:.1} times the noise (reduced chi-square {:.1}, RMS {:.1} e-, \
             {:.2}% of the signal): a wrong camera or light pose, a wrong sheet albedo, \
             or a medium the single-scattering model does not describe",
            reduced_chi2.sqrt(),
            reduced_chi2,
            residual_rms_e,
            100.0 * residual_rms_relative
        ));
    }
    if g.abs() >= G_MAX - 1e-9 {
        warnings.push(format!(
            "g ran into its bound ({g:.2}): not determined by these frames"
        ));
    }
    if se[0] > 0.1 * beta || se[1] > 0.1 {
        warnings.push(format!(
            "poorly determined: beta {:.3} ± {:.3} /m, g {:.3} ± {:.3}; add states with other \
             light-camera baselines",
            beta, se[0], g, se[1]
        ));
    }
    let idx = |name: &str| names.iter().position(|n| n == name);
    Ok(MediumFit {
        beta_per_m: Estimate::new(beta, se[0]),
        g: Estimate::new(g, se[1]),
        c0: Estimate::new(c0, se[2]),
        omega: idx("omega").map(|k| Estimate::new(omega, se[k])),
        offset_e: idx("offset_e").map(|k| Estimate::new(offset, se[k])),
        parameters: names,
        correlation,
        residual_rms_e,
        residual_rms_relative,
        reduced_chi2,
        pixels_used: samples.len(),
        iterations,
        warnings,
    })
}

/// The model image of one frame for a fitted medium: `rho_s E + B +
/// offset`, e-, with NaN where the pixel does not see the sheet. Used for
/// residual images.
pub fn model_image(
    sheet: &Sheet,
    frame: &SheetFrame,
    fit: &MediumFit,
    opts: &MediumFitOptions,
) -> Vec<f32> {
    let k = &frame.camera.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    let medium = fit.medium();
    let unit_medium = Medium {
        omega: 1.0,
        ..medium
    };
    let origin = frame.camera.position();
    let c0 = fit.c0.value;
    let offset = fit.offset_e.map_or(0.0, |o| o.value);
    (0..w * h)
        .into_par_iter()
        .map(|idx| {
            let (i, j) = (idx % w, idx / w);
            let Some(dir) = frame.camera.ray_dir(i as f64, j as f64) else {
                return f32::NAN;
            };
            let Some((t, p)) = sheet.intersect(origin, dir) else {
                return f32::NAN;
            };
            let s = Sample {
                frame: 0,
                point: p,
                dir,
                range_m: t,
                y_e: 0.0,
                weight: 0.0,
            };
            let (d, sc) = pixel_parts(sheet, &frame.light, &unit_medium, origin, &s, opts);
            (c0 * (d + medium.omega * sc) + offset) as f32
        })
        .collect()
}

#[cfg(test)]
mod tests;
