//! The medium fitted in situ on a flat white sheet (paper, "Experiment"):
//! camera and LED in known states above a sheet of known albedo, then
//!
//! `argmin over (beta, g, C0 [, omega, offset]) of || rho_s E + B + offset - I ||^2`
//!
//! weighted by each pixel's noise variance. C0 (and `C0 omega`, the offset)
//! enter the model linearly, so for each trial `(beta, g)` they are solved
//! for exactly (variable projection) and Levenberg–Marquardt runs over the
//! two nonlinear parameters only. Omega is held at a given value (by
//! default at 1) or fitted inside [0, 1]: where the unconstrained solution
//! leaves that range, the constrained optimum of the (convex) linear
//! sub-problem lies on a bound, so the better of omega = 0 and omega = 1 is
//! taken. Standard errors come from the full Jacobian at the solution, inflated by the reduced chi-square when the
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
    /// The light's intensity in this frame relative to the fitted C0 (1 at
    /// the reference exposure and LED power; 0.5 for half the exposure).
    pub relative_intensity: f64,
    /// Pixels saturated in either frame: no information.
    pub saturated: Vec<bool>,
    /// Frames averaged into `image_e` (its noise variance is divided by it).
    pub frames_averaged: u32,
    /// Known noise variance of each pixel beyond the photon and read noise,
    /// e-^2, row-major (e.g. a rendered frame's Monte Carlo variance);
    /// `None`: none.
    pub noise_var_e2: Option<Vec<f32>>,
}

/// How the single-scattering albedo omega enters the fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OmegaFit {
    /// Held at this value (in [0, 1]).
    Held(f64),
    /// Fitted, bounded to [0, 1].
    Fitted,
}

/// How the medium is fitted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MediumFitOptions {
    /// Starting extinction, 1/m. Default 3.
    pub initial_beta_per_m: f64,
    /// Starting anisotropy. Default 0.5.
    pub initial_g: f64,
    /// The single-scattering albedo omega: held (default: at 1) or fitted
    /// inside [0, 1].
    pub omega: OmegaFit,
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
            omega: OmegaFit::Held(1.0),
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

/// The relative model error behind a fit's residual: from `(residual,
/// noise variance, model value)` per pixel, `sqrt(max(0, sum (r^2 -
/// sigma^2)) / sum model^2)` (see [`MediumFit::model_rel_error`]).
pub fn model_rel_error(pixels: impl Iterator<Item = (f64, f64, f64)>) -> f64 {
    let (mut excess, mut norm) = (0.0, 0.0);
    for (r, var, m) in pixels {
        if r.is_finite() && var.is_finite() && m.is_finite() {
            excess += r * r - var;
            norm += m * m;
        }
    }
    if norm > 0.0 {
        (excess.max(0.0) / norm).sqrt()
    } else {
        0.0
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
    /// Single-scattering albedo, when fitted (at a bound of [0, 1]: its
    /// standard error is NaN, and a warning says so).
    pub omega: Option<Estimate>,
    /// The value omega was held at, when not fitted.
    #[serde(default)]
    pub held_omega: Option<f64>,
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
    /// The model's relative error that the residual shows beyond the noise:
    /// `epsilon^2 = max(0, sum (r^2 - sigma^2)) / sum I_model^2` over the
    /// pixels used (0 when the residual is noise). The descattering adds
    /// `(epsilon I_model)^2` to each pixel's variance, so that the albedo's
    /// sigma also counts what the model gets wrong.
    #[serde(default)]
    pub model_rel_error: f64,
    /// Pixels the fit used.
    pub pixels_used: usize,
    /// Levenberg–Marquardt iterations taken.
    pub iterations: usize,
    /// Reasons to distrust the numbers; empty when the fit looks sound.
    pub warnings: Vec<String>,
}

impl MediumFit {
    /// The fitted medium (omega as fitted or held; 1 if neither is known).
    pub fn medium(&self) -> Medium {
        Medium {
            beta_per_m: self.beta_per_m.value,
            g: self.g.value,
            omega: self
                .omega
                .map(|o| o.value)
                .or(self.held_omega)
                .unwrap_or(1.0),
        }
    }
}

/// A pixel the fit uses, with its fixed geometry.
#[derive(Debug, Clone, Copy)]
struct Sample {
    frame: usize,
    /// Column and row of the pixel.
    pixel: (u32, u32),
    /// The sheet point lies inside the cone (by the margin).
    lit: bool,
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
    frame: &SheetFrame,
    medium: &Medium,
    s: &Sample,
    opts: &MediumFitOptions,
) -> (f64, f64) {
    let (direct, b) = single_parts(sheet, frame, medium, s, opts);
    let unit = SpotLight {
        c0: frame.relative_intensity,
        ..frame.light
    };
    let a = ambient_irradiance(
        &unit,
        medium,
        &Unoccluded,
        &NoOccluder,
        s.point,
        Vec3::Z,
        opts.ambient,
    );
    let t = (-medium.beta_per_m * s.range_m).exp() / PI;
    (direct, sheet.albedo * a * t + b)
}

/// The single-scatter parts per unit C0 at one pixel: the direct surface
/// term `rho D exp(-beta l) / pi` and the water's `B` along the camera ray
/// (for `medium`'s omega).
fn single_parts(
    sheet: &Sheet,
    frame: &SheetFrame,
    medium: &Medium,
    s: &Sample,
    opts: &MediumFitOptions,
) -> (f64, f64) {
    let unit = SpotLight {
        c0: frame.relative_intensity,
        ..frame.light
    };
    let t = (-medium.beta_per_m * s.range_m).exp() / PI;
    let d = direct_irradiance(&unit, medium, s.point, Vec3::Z, true);
    let b = inscattered_radiance(
        &unit,
        medium,
        &Unoccluded,
        frame.camera.position(),
        s.dir,
        s.range_m,
        opts.backscatter,
    );
    (sheet.albedo * d * t, b)
}

/// Noise variance of a lit-minus-dark pixel holding `signal_e`, e-^2:
/// photon noise plus the read noise of both frames, at least 1 e-^2 (a
/// count is never known better), so that frames without read noise (a
/// renderer's) or with empty pixels get no infinite weight.
fn pixel_variance_e2(signal_e: f64, read_noise_e: f64) -> f64 {
    (signal_e.max(0.0) + 2.0 * read_noise_e * read_noise_e).max(1.0)
}

/// Pick the usable pixels of every frame.
fn select_samples(
    sheet: &Sheet,
    frames: &[SheetFrame],
    opts: &MediumFitOptions,
) -> Result<Vec<Sample>, CalibrationError> {
    select_samples_split(sheet, frames, opts, false)
}

/// Frame `fi`'s image, mask and noise variance hold one value per pixel.
fn check_frame_size(fi: usize, f: &SheetFrame) -> Result<(), CalibrationError> {
    let k = &f.camera.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    if let Some(v) = f.noise_var_e2.as_ref().filter(|v| v.len() != w * h) {
        return Err(CalibrationError::Input(format!(
            "frame {fi}: the noise variance has {} values, the camera {w} x {h} = {} pixels",
            v.len(),
            w * h
        )));
    }
    if f.image_e.len() != w * h || f.saturated.len() != w * h {
        return Err(CalibrationError::Input(format!(
            "frame {fi}: image has {} values and the mask {}, the camera {w} x {h} = {} pixels",
            f.image_e.len(),
            f.saturated.len(),
            w * h
        )));
    }
    Ok(())
}

/// Frame `fi`'s usable pixels: unsaturated, on the sheet, clear of the
/// cone's edge and above the SNR floor; with `split_lit` those inside the
/// cone in the second list, otherwise all in the first.
fn usable_pixels(
    sheet: &Sheet,
    fi: usize,
    f: &SheetFrame,
    opts: &MediumFitOptions,
    split_lit: bool,
) -> [Vec<Sample>; 2] {
    let k = &f.camera.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    let n_avg = f.frames_averaged.max(1) as f64;
    let cos_lo = (f.light.half_angle_rad + opts.cone_margin_rad).cos();
    let cos_hi = (f.light.half_angle_rad - opts.cone_margin_rad)
        .max(0.0)
        .cos();
    let origin = f.camera.position();
    // usable pixels inside the cone, and outside it
    let mut usable = [Vec::new(), Vec::new()];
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
            let extra = f
                .noise_var_e2
                .as_ref()
                .map_or(0.0, |v| f64::from(v[idx]).max(0.0));
            let var = pixel_variance_e2(y, opts.read_noise_e) / n_avg + extra;
            if y < opts.min_snr * var.sqrt() {
                continue;
            }
            let lit = cos_axis >= cos_hi;
            usable[usize::from(split_lit && lit)].push(Sample {
                frame: fi,
                pixel: (i as u32, j as u32),
                lit,
                point: p,
                dir,
                range_m: t,
                y_e: y,
                weight: 1.0 / var,
            });
        }
    }
    usable
}

/// [`select_samples`]; with `split_lit`, half of each frame's pixels come
/// from inside the cone and half from outside it (where the light is all
/// scattered), each half evenly spread.
fn select_samples_split(
    sheet: &Sheet,
    frames: &[SheetFrame],
    opts: &MediumFitOptions,
    split_lit: bool,
) -> Result<Vec<Sample>, CalibrationError> {
    let mut out = Vec::new();
    for (fi, f) in frames.iter().enumerate() {
        check_frame_size(fi, f)?;
        let usable = usable_pixels(sheet, fi, f, opts, split_lit);
        if usable.iter().all(|u| u.is_empty()) {
            return Err(CalibrationError::NotEnoughData(format!(
                "frame {fi}: no pixel sees the sheet with usable light"
            )));
        }
        let parts = if split_lit { 2 } else { 1 };
        for part in usable.iter().filter(|u| !u.is_empty()) {
            let want = (opts.pixels_per_frame / parts).max(1) as f64;
            let stride = (part.len() as f64 / want).max(1.0);
            let mut x = 0.0;
            while (x as usize) < part.len() {
                out.push(part[x as usize]);
                x += stride;
            }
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
        .map(|s| pixel_parts(sheet, &frames[s.frame], medium, s, opts))
        .collect()
}

/// The linear parameters solved for a trial (beta, g).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Linear {
    c0: f64,
    omega: f64,
    offset_e: f64,
    /// Omega fitted and at a bound of [0, 1].
    at_bound: bool,
}

impl Linear {
    fn model(&self, (d, s): (f64, f64)) -> f64 {
        self.c0 * (d + self.omega * s) + self.offset_e
    }
}

/// Weighted least squares of the image on `rows`; the weighted residuals
/// and the solution.
fn lstsq_rows(samples: &[Sample], rows: &[Vec<f64>]) -> Option<(Vec<f64>, Vec<f64>)> {
    let y: Vec<f64> = samples.iter().map(|s| s.y_e).collect();
    let w: Vec<f64> = samples.iter().map(|s| s.weight).collect();
    let (lin, _) = weighted_lstsq(rows, &y, &w)?;
    let r = rows
        .iter()
        .zip(samples)
        .map(|(row, s)| {
            let m: f64 = row.iter().zip(&lin).map(|(a, b)| a * b).sum();
            (s.y_e - m) * s.weight.sqrt()
        })
        .collect();
    Some((r, lin))
}

/// C0 (and the offset) for omega held at `omega`.
fn solve_held(
    samples: &[Sample],
    p: &[(f64, f64)],
    omega: f64,
    fit_offset: bool,
) -> Option<(Vec<f64>, Linear)> {
    let rows: Vec<Vec<f64>> = p
        .iter()
        .map(|&(d, s)| {
            let mut row = vec![d + omega * s];
            if fit_offset {
                row.push(1.0);
            }
            row
        })
        .collect();
    let (r, lin) = lstsq_rows(samples, &rows)?;
    Some((
        r,
        Linear {
            c0: lin[0],
            omega,
            offset_e: if fit_offset { lin[1] } else { 0.0 },
            at_bound: false,
        },
    ))
}

/// Weighted residuals after solving the linear parameters exactly: C0 [,
/// the offset] with omega held, or C0 and `C0 omega` [, the offset] with
/// omega fitted inside [0, 1] (on a bound when the free solution is
/// outside).
fn projected(
    samples: &[Sample],
    p: &[(f64, f64)],
    opts: &MediumFitOptions,
) -> Option<(Vec<f64>, Linear)> {
    match opts.omega {
        OmegaFit::Held(w) => solve_held(samples, p, w, opts.fit_offset),
        OmegaFit::Fitted => {
            let rows: Vec<Vec<f64>> = p
                .iter()
                .map(|&(d, s)| {
                    let mut row = vec![d, s];
                    if opts.fit_offset {
                        row.push(1.0);
                    }
                    row
                })
                .collect();
            let (r, lin) = lstsq_rows(samples, &rows)?;
            let omega = lin[1] / lin[0];
            if lin[0] > 0.0 && (0.0..=1.0).contains(&omega) {
                return Some((
                    r,
                    Linear {
                        c0: lin[0],
                        omega,
                        offset_e: if opts.fit_offset { lin[2] } else { 0.0 },
                        at_bound: false,
                    },
                ));
            }
            let cost = |r: &[f64]| r.iter().map(|v| v * v).sum::<f64>();
            let lo = solve_held(samples, p, 0.0, opts.fit_offset);
            let hi = solve_held(samples, p, 1.0, opts.fit_offset);
            let (r, lin) = match (lo, hi) {
                (Some(a), Some(b)) => {
                    if cost(&a.0) < cost(&b.0) {
                        a
                    } else {
                        b
                    }
                }
                (a, b) => a.or(b)?,
            };
            Some((
                r,
                Linear {
                    at_bound: true,
                    ..lin
                },
            ))
        }
    }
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

/// The checks both fits make first.
fn check_inputs(sheet: &Sheet, frames: &[SheetFrame]) -> Result<(), CalibrationError> {
    if frames.is_empty() {
        return Err(CalibrationError::Input("no sheet frames".into()));
    }
    if !(sheet.albedo > 0.0 && sheet.albedo.is_finite()) {
        return Err(CalibrationError::Input(format!(
            "sheet albedo must be > 0, got {}",
            sheet.albedo
        )));
    }
    Ok(())
}

/// Fit the medium to the sheet frames.
pub fn fit_medium(
    sheet: &Sheet,
    frames: &[SheetFrame],
    opts: &MediumFitOptions,
) -> Result<MediumFit, CalibrationError> {
    check_inputs(sheet, frames)?;
    let samples = select_samples(sheet, frames, opts)?;
    let n_lin = 1 + usize::from(opts.omega == OmegaFit::Fitted) + usize::from(opts.fit_offset);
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
        for (s, &pi) in samples.iter_mut().zip(&p) {
            let f = &frames[s.frame];
            let n_avg = f.frames_averaged.max(1) as f64;
            s.weight = 1.0
                / (pixel_variance_e2(lin.model(pi), opts.read_noise_e) / n_avg
                    + multiple::extra_var(f, s));
        }
        let (nb, ng, it) = levenberg_marquardt(sheet, frames, &samples, opts, beta, g)?;
        beta = nb;
        g = ng;
        iterations += it;
    }
    let p0 = parts(sheet, frames, &samples, &Medium::new(beta, g), opts);
    let (_, lin) = projected(&samples, &p0, opts)
        .ok_or_else(|| CalibrationError::Fit("singular linear sub-problem at the end".into()))?;
    let mut fit = errors_at_solution(sheet, frames, &samples, opts, (beta, g), &p0, lin)?;
    fit.iterations = iterations;
    Ok(fit)
}

/// The fitted parameters' names: beta, g, C0, and omega and the offset
/// when they are free.
fn parameter_names(free_omega: bool, fit_offset: bool) -> Vec<String> {
    let mut names = vec!["beta_per_m".to_string(), "g".into(), "c0".into()];
    if free_omega {
        names.push("omega".into());
    }
    if fit_offset {
        names.push("offset_e".into());
    }
    names
}

/// The standard errors (the covariance `cov` inflated by `inflate`) and
/// the correlation matrix, row-major, of `n_par` parameters.
fn errors_and_correlation(cov: &[f64], n_par: usize, inflate: f64) -> (Vec<f64>, Vec<f64>) {
    let se: Vec<f64> = (0..n_par)
        .map(|k| (cov[k * n_par + k] * inflate).sqrt())
        .collect();
    let correlation: Vec<f64> = (0..n_par * n_par)
        .map(|k| {
            let (a, b) = (k / n_par, k % n_par);
            cov[k] / (cov[a * n_par + a] * cov[b * n_par + b]).sqrt()
        })
        .collect();
    (se, correlation)
}

/// The residuals' figures at a solution.
struct Residuals {
    /// weighted sum of squares
    chi2: f64,
    /// RMS residual, e-
    rms_e: f64,
    /// RMS residual relative to the pixel
    rms_relative: f64,
    model_rel_error: f64,
}

impl Residuals {
    /// At the linear parameters `lin` with the samples' parts `p0`.
    fn at(samples: &[Sample], p0: &[(f64, f64)], lin: &Linear) -> Self {
        let residuals: Vec<f64> = samples
            .iter()
            .zip(p0)
            .map(|(s, &p)| s.y_e - lin.model(p))
            .collect();
        let chi2: f64 = residuals
            .iter()
            .zip(samples)
            .map(|(r, s)| r * r * s.weight)
            .sum();
        let n = samples.len() as f64;
        let rms_e = (residuals.iter().map(|r| r * r).sum::<f64>() / n).sqrt();
        let rms_relative = (residuals
            .iter()
            .zip(samples)
            .map(|(r, s)| (r / s.y_e).powi(2))
            .sum::<f64>()
            / n)
            .sqrt();
        let model_rel_error = model_rel_error(samples.iter().zip(&residuals).map(|(s, &r)| {
            let model = s.y_e - r;
            (r, 1.0 / s.weight, model)
        }));
        Residuals {
            chi2,
            rms_e,
            rms_relative,
            model_rel_error,
        }
    }
}

/// The fit's figures at the solution `(beta, g)` with its linear
/// parameters `lin`: standard errors from the full Jacobian in the natural
/// parameters (beta, g, C0 [, omega] [, offset]; omega only when fitted
/// and inside its bounds), the residual, and the warnings.
fn errors_at_solution(
    sheet: &Sheet,
    frames: &[SheetFrame],
    samples: &[Sample],
    opts: &MediumFitOptions,
    (beta, g): (f64, f64),
    p0: &[(f64, f64)],
    lin: Linear,
) -> Result<MediumFit, CalibrationError> {
    let fitted_omega = opts.omega == OmegaFit::Fitted;
    let free_omega = fitted_omega && !lin.at_bound;
    let hb = 1e-4 * beta.max(1e-2);
    let hg = if g + 1e-4 > G_MAX { -1e-4 } else { 1e-4 };
    let pb = parts(sheet, frames, samples, &Medium::new(beta + hb, g), opts);
    let pg = parts(sheet, frames, samples, &Medium::new(beta, g + hg), opts);
    let names = parameter_names(free_omega, opts.fit_offset);
    let n_par = names.len();
    let mut jtwj = vec![0.0; n_par * n_par];
    for (i, s) in samples.iter().enumerate() {
        let m0 = lin.model(p0[i]);
        let mut row = vec![
            (lin.model(pb[i]) - m0) / hb,
            (lin.model(pg[i]) - m0) / hg,
            p0[i].0 + lin.omega * p0[i].1,
        ];
        if free_omega {
            row.push(lin.c0 * p0[i].1);
        }
        if opts.fit_offset {
            row.push(1.0);
        }
        for a in 0..n_par {
            for b in 0..n_par {
                jtwj[a * n_par + b] += s.weight * row[a] * row[b];
            }
        }
    }
    let res = Residuals::at(samples, p0, &lin);
    let reduced_chi2 = res.chi2 / (samples.len() - n_par) as f64;
    let cov = inverse_spd(&jtwj, n_par).ok_or_else(|| {
        CalibrationError::Fit(
            "the parameters are not determined by these frames (singular normal matrix); \
             add states with other light-camera baselines"
                .into(),
        )
    })?;
    let inflate = reduced_chi2.max(1.0);
    let (se, correlation) = errors_and_correlation(&cov, n_par, inflate);
    let warnings = fit_warnings(
        opts,
        (beta, g),
        &se,
        &lin,
        reduced_chi2,
        res.rms_e,
        res.rms_relative,
    );
    let idx = |name: &str| names.iter().position(|n| n == name);
    Ok(MediumFit {
        beta_per_m: Estimate::new(beta, se[0]),
        g: Estimate::new(g, se[1]),
        c0: Estimate::new(lin.c0, se[2]),
        omega: fitted_omega
            .then(|| Estimate::new(lin.omega, idx("omega").map_or(f64::NAN, |k| se[k]))),
        held_omega: match opts.omega {
            OmegaFit::Held(w) => Some(w),
            OmegaFit::Fitted => None,
        },
        offset_e: idx("offset_e").map(|k| Estimate::new(lin.offset_e, se[k])),
        parameters: names,
        correlation,
        residual_rms_e: res.rms_e,
        residual_rms_relative: res.rms_relative,
        reduced_chi2,
        model_rel_error: res.model_rel_error,
        pixels_used: samples.len(),
        iterations: 0,
        warnings,
    })
}

/// Reasons to distrust a fit.
fn fit_warnings(
    opts: &MediumFitOptions,
    (beta, g): (f64, f64),
    se: &[f64],
    lin: &Linear,
    reduced_chi2: f64,
    residual_rms_e: f64,
    residual_rms_relative: f64,
) -> Vec<String> {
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
    if lin.at_bound {
        warnings.push(format!(
            "omega ran into its bound ({}): the frames want a scattered part the \
             single-scattering model cannot give with omega in [0, 1] (multiple scattering, \
             a wrong sheet albedo or a wrong C0 scale); its standard error is not defined. \
             Hold omega at a known value (--omega) instead",
            lin.omega
        ));
    }
    if se[0] > 0.1 * beta || se[1] > 0.1 {
        warnings.push(format!(
            "poorly determined: beta {:.3} ± {:.3} /m, g {:.3} ± {:.3}; add states with other \
             light-camera baselines",
            beta, se[0], g, se[1]
        ));
    }
    warnings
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
                pixel: (i as u32, j as u32),
                lit: false,
                point: p,
                dir,
                range_m: t,
                y_e: 0.0,
                weight: 0.0,
            };
            let (d, sc) = pixel_parts(sheet, frame, &unit_medium, &s, opts);
            (c0 * (d + medium.omega * sc) + offset) as f32
        })
        .collect()
}

pub mod multiple;

#[cfg(test)]
mod tests;
