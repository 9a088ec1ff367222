//! The medium fitted on the sheet with **every order of scattering**
//! (`[medium] model = "multiple"`): beta, g, omega and C0.
//!
//! Each fitted pixel's model is, per unit C0,
//!
//! `u = rho D exp(-beta l) / pi + omega B_1 + M(beta, omega, g)`,
//!
//! the single-scatter part of the image model (direct light off the sheet,
//! water along the camera ray; deterministic quadrature, exact to 1e-4)
//! plus the multiply-scattered rest `M` (ambient light, the forward blur,
//! every higher order), path traced at the pixel in a reference medium and
//! reweighted to each trial medium without tracing again
//! ([`nbuv_model::render::pathtrace::reweight`]). C0 is solved for exactly
//! at every trial; Levenberg–Marquardt runs over (beta, g, omega), omega
//! bounded to [0, 1] (or held). When the fit moves away from the
//! reference, the paths are traced again there (at most
//! [`MultipleOptions::max_traces`] times), so the final figures come from
//! paths traced at (nearly) the solution.
//!
//! The variance of a pixel is its photon and read noise, any known extra
//! noise of the frame ([`SheetFrame::noise_var_e2`], e.g. a rendered
//! frame's Monte Carlo variance), and the model's own Monte Carlo
//! variance, so the reduced chi-square is 1 when the model describes the
//! frames.

use rayon::prelude::*;

use nbuv_model::geometry::{Albedo, Bvh, Surface};
use nbuv_model::render::pathtrace::{
    trace_tables, PathTraceSettings, PixelFilter, ReweightGrid, ReweightTable,
};
use nbuv_model::render::Scene;
use nbuv_model::scenes::plane;

use super::super::linalg::{inverse_spd, solve_spd};
use super::super::{CalibrationError, Estimate};
use super::{
    pixel_variance_e2, select_samples_split, single_parts, MediumFit, MediumFitOptions, OmegaFit,
    Sample, Sheet, SheetFrame,
};
use crate::geometry::SpotLight;
use crate::math::Vec3;
use crate::optics::Medium;

/// How the multiple-scattering fit traces its paths.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MultipleOptions {
    /// Paths per fitted pixel in the final trace. Default 4096 (the
    /// model's Monte Carlo noise then about matches a 4096-sample
    /// rendered frame's; 1024 leaves omega and C0 5-7% off on the Mitsuba
    /// sheet, along their degeneracy).
    pub spp: usize,
    /// Paths per fitted pixel while the fit is still moving. Default 256.
    pub first_spp: usize,
    /// Starting omega when it is fitted. Default 0.8.
    pub initial_omega: f64,
    /// Spacing of the grid of g the reweighting keeps. Default 0.05.
    pub g_step: f64,
    /// How far beta may move from the traced reference, as a fraction,
    /// before the paths are traced again. Default 0.25.
    pub beta_trust: f64,
    /// Traces at most. Default 6.
    pub max_traces: usize,
    /// Seed of the path tracer.
    pub seed: u64,
}

impl Default for MultipleOptions {
    fn default() -> Self {
        MultipleOptions {
            spp: 4096,
            first_spp: 256,
            initial_omega: 0.8,
            g_step: 0.05,
            beta_trust: 0.25,
            max_traces: 6,
            seed: 1,
        }
    }
}

/// A fitted pixel: its geometry, its traced multiple scattering, and its
/// noise variance without the model's share.
struct Pixel {
    s: Sample,
    table: ReweightTable,
    /// Relative Monte Carlo error of the traced multiple scattering, pooled
    /// over the frame's pixels of the same kind (lit or not): a pixel's own
    /// estimate from a few passes is noisy and correlated with its value,
    /// and weighting by it would bias the fit.
    rel_se: f64,
}

/// Pixels with their tables and pooled relative errors.
fn pixels_from(samples: &[Sample], tables: Vec<ReweightTable>, frames: usize) -> Vec<Pixel> {
    let mut pooled = vec![[0.0f64; 2]; frames];
    for (f, pool) in pooled.iter_mut().enumerate() {
        for class in [false, true] {
            let mut rel: Vec<f64> = samples
                .iter()
                .zip(&tables)
                .filter(|(s, t)| s.frame == f && s.lit == class && t.value_ref > 0.0)
                .map(|(_, t)| t.std_error_ref / t.value_ref)
                .collect();
            rel.sort_by(f64::total_cmp);
            pool[class as usize] = rel.get(rel.len() / 2).copied().unwrap_or(0.0);
        }
    }
    samples
        .iter()
        .zip(tables)
        .map(|(s, table)| {
            let rel_se = pooled[s.frame][s.lit as usize];
            Pixel {
                s: *s,
                table,
                rel_se,
            }
        })
        .collect()
}

/// The parameters moved by Levenberg–Marquardt.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Theta {
    beta: f64,
    g: f64,
    omega: f64,
}

impl Theta {
    fn medium(&self) -> Medium {
        Medium {
            beta_per_m: self.beta,
            g: self.g,
            omega: self.omega,
        }
    }
}

/// The model over all fitted pixels: the single-scatter part plus the
/// traced multiple scattering. (Averaging the traced part over nearby
/// pixels was tried: 12 px left omega and C0 as far off at 1024 paths and
/// biased the chi-square at the truth from 1.21 to 1.27.)
struct Model<'a> {
    sheet: &'a Sheet,
    frames: &'a [SheetFrame],
    pixels: &'a [Pixel],
    opts: &'a MediumFitOptions,
}

impl Model<'_> {
    /// Per pixel, the model per unit C0 and its Monte Carlo standard error.
    fn eval(&self, t: &Theta) -> Vec<(f64, f64)> {
        let medium = t.medium();
        self.pixels
            .par_iter()
            .map(|p| {
                let (direct, b) = single_parts(
                    self.sheet,
                    &self.frames[p.s.frame],
                    &Medium {
                        omega: 1.0,
                        ..medium
                    },
                    &p.s,
                    self.opts,
                );
                let ms = p.table.value(&medium);
                (direct + t.omega * b + ms, p.rel_se * ms.abs())
            })
            .collect()
    }
}

/// Trace the multiple scattering of every fitted pixel in `reference`.
fn trace(
    sheet: &Sheet,
    frames: &[SheetFrame],
    samples: &[Sample],
    reference: Medium,
    spp: usize,
    mopts: &MultipleOptions,
) -> Result<Vec<ReweightTable>, CalibrationError> {
    let c = sheet.center_m;
    let surface = Surface::new(
        plane(
            Vec3::new(c[0], c[1], c[2]),
            2.0 * sheet.half_size_m[0],
            2.0 * sheet.half_size_m[1],
            1,
            1,
        ),
        Albedo::Uniform(sheet.albedo),
    );
    let bvh = Bvh::new(&surface.mesh);
    let scene = Scene {
        surface: &surface,
        bvh: &bvh,
        medium: reference,
    };
    // 8 passes (2 below 16 paths) for the pooled error; paths rounded up to
    // a multiple of them
    let passes = if spp >= 16 { 8 } else { 2 };
    let settings = PathTraceSettings {
        spp: spp.next_multiple_of(passes),
        passes,
        seed: mopts.seed,
        filter: PixelFilter::Box,
        ..PathTraceSettings::default()
    };
    let grid = ReweightGrid::about(reference, mopts.g_step);
    let mut tables: Vec<Option<ReweightTable>> = vec![None; samples.len()];
    for (fi, f) in frames.iter().enumerate() {
        let idx: Vec<usize> = (0..samples.len())
            .filter(|&k| samples[k].frame == fi)
            .collect();
        let pixels: Vec<(usize, usize)> = idx
            .iter()
            .map(|&k| (samples[k].pixel.0 as usize, samples[k].pixel.1 as usize))
            .collect();
        let light = SpotLight {
            c0: f.relative_intensity,
            ..f.light
        };
        let t = trace_tables(&scene, &f.camera, &light, &pixels, &settings, &grid)
            .map_err(|e| CalibrationError::Fit(format!("tracing the multiple scattering: {e}")))?;
        for (k, t) in idx.into_iter().zip(t) {
            tables[k] = Some(t);
        }
    }
    Ok(tables.into_iter().flatten().collect())
}

/// Everything the inner fit needs.
struct Problem<'a> {
    model: &'a Model<'a>,
    /// Weight of each pixel: one over its noise variance with the model's
    /// share, e-^-2, held fixed during one solve (weights that follow the
    /// trial parameters would reward a model that inflates its own noise).
    weights: Vec<f64>,
    /// Bounds of (beta, g, omega).
    lo: [f64; 3],
    hi: [f64; 3],
    free: [bool; 3],
}

impl Problem<'_> {
    /// Weighted residuals and C0 at `t`.
    fn residuals(&self, t: &Theta) -> (Vec<f64>, f64) {
        let parts: Vec<(f64, f64, f64)> = self
            .model
            .eval(t)
            .iter()
            .zip(self.model.pixels)
            .zip(&self.weights)
            .map(|((&(u, _), p), &w)| (u, p.s.y_e, w))
            .collect();
        let (num, den) = parts.iter().fold((0.0, 0.0), |(a, b), &(u, y, w)| {
            (a + w * u * y, b + w * u * u)
        });
        let c0 = if den > 0.0 { num / den } else { 0.0 };
        (
            parts
                .iter()
                .map(|&(u, y, w)| (y - c0 * u) * w.sqrt())
                .collect(),
            c0,
        )
    }

    /// Weights for the data variances `data_var_e2` and the model's Monte
    /// Carlo variance at `t` for `c0`.
    fn set_weights(&mut self, t: &Theta, c0: f64, data_var_e2: &[f64]) {
        self.weights = self
            .model
            .eval(t)
            .iter()
            .zip(data_var_e2)
            .map(|(&(_, se), &var)| 1.0 / (var + (c0 * se).powi(2)))
            .collect();
    }

    fn clamp(&self, v: [f64; 3]) -> [f64; 3] {
        std::array::from_fn(|k| v[k].clamp(self.lo[k], self.hi[k]))
    }

    /// Levenberg–Marquardt over the free parameters from `start`.
    fn solve(&self, start: Theta, max_iterations: usize) -> (Theta, usize) {
        let to = |t: &Theta| [t.beta, t.g, t.omega];
        let from = |v: [f64; 3]| Theta {
            beta: v[0],
            g: v[1],
            omega: v[2],
        };
        let mut x = self.clamp(to(&start));
        let cost = |r: &[f64]| r.iter().map(|v| v * v).sum::<f64>();
        let (mut r, _) = self.residuals(&from(x));
        let mut c = cost(&r);
        let free: Vec<usize> = (0..3).filter(|&k| self.free[k]).collect();
        let nf = free.len();
        let mut lambda = 1e-3;
        let mut iterations = 0;
        for it in 0..max_iterations {
            iterations = it + 1;
            let jac: Vec<Vec<f64>> = free
                .iter()
                .map(|&k| {
                    let mut h = if k == 0 { 1e-4 * x[0] } else { 1e-4 };
                    if x[k] + h > self.hi[k] {
                        h = -h;
                    }
                    let mut xp = x;
                    xp[k] += h;
                    let (rp, _) = self.residuals(&from(xp));
                    rp.iter().zip(&r).map(|(a, b)| (a - b) / h).collect()
                })
                .collect();
            let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(p, q)| p * q).sum::<f64>();
            let jtj: Vec<f64> = (0..nf * nf)
                .map(|q| dot(&jac[q / nf], &jac[q % nf]))
                .collect();
            let jtr: Vec<f64> = (0..nf).map(|a| -dot(&jac[a], &r)).collect();
            let mut improved = false;
            for _ in 0..12 {
                let mut a = jtj.clone();
                for d in 0..nf {
                    a[d * nf + d] *= 1.0 + lambda;
                }
                let Some(step) = solve_spd(&a, &jtr) else {
                    lambda *= 10.0;
                    continue;
                };
                let mut xn = x;
                for (q, &k) in free.iter().enumerate() {
                    xn[k] += step[q];
                }
                let xn = self.clamp(xn);
                let (rn, _) = self.residuals(&from(xn));
                let cn = cost(&rn);
                if cn < c {
                    let rel = (c - cn) / c.max(1e-300);
                    x = xn;
                    r = rn;
                    c = cn;
                    lambda = (lambda * 0.3).max(1e-9);
                    improved = true;
                    if rel < 1e-7 {
                        lambda = f64::INFINITY;
                    }
                    break;
                }
                lambda *= 10.0;
            }
            if !improved || !lambda.is_finite() {
                break;
            }
        }
        (from(x), iterations)
    }
}

/// Fit beta, g, omega and C0 to the sheet frames with the
/// multiple-scattering model. `opts` gives the starting beta and g, how
/// omega enters (held or fitted), the noise and the pixel selection.
// long: the fit's loop in order (pixel selection, then per round: trace the tables at the current medium, reweight and solve twice, retrace if the medium moved), sharing the tables and weights
pub fn fit_medium_multiple(
    sheet: &Sheet,
    frames: &[SheetFrame],
    opts: &MediumFitOptions,
    mopts: &MultipleOptions,
) -> Result<MediumFit, CalibrationError> {
    super::check_inputs(sheet, frames)?;
    if mopts.spp < 2 || mopts.first_spp < 2 {
        return Err(CalibrationError::Input(format!(
            "paths per pixel must be at least 2, got {} and {}",
            mopts.first_spp, mopts.spp
        )));
    }
    let samples = select_samples_split(sheet, frames, opts, true)?;
    let (omega0, omega_free) = match opts.omega {
        OmegaFit::Held(w) => (w, false),
        OmegaFit::Fitted => (mopts.initial_omega.clamp(0.05, 1.0), true),
    };
    let n_par = 3 + usize::from(omega_free);
    if samples.len() < 4 * n_par {
        return Err(CalibrationError::NotEnoughData(format!(
            "{} usable pixels for {n_par} parameters",
            samples.len()
        )));
    }
    let mut theta = Theta {
        beta: opts.initial_beta_per_m.clamp(1e-3, 1e3),
        g: opts.initial_g.clamp(-0.9, 0.9),
        omega: omega0,
    };
    let mut spp = mopts.first_spp.min(mopts.spp);
    let mut iterations = 0;
    let mut c0 = 0.0;
    let mut traces = 0;
    loop {
        let reference = theta.medium();
        let tables = trace(sheet, frames, &samples, reference, spp, mopts)?;
        traces += 1;
        let pixels = pixels_from(&samples, tables, frames.len());
        let model = Model {
            sheet,
            frames,
            pixels: &pixels,
            opts,
        };
        let mut data_var_e2: Vec<f64> = samples.iter().map(|s| 1.0 / s.weight).collect();
        let (glo, ghi) = pixels[0].table.g_range();
        let mut problem = Problem {
            model: &model,
            weights: data_var_e2.iter().map(|v| 1.0 / v).collect(),
            lo: [
                (reference.beta_per_m * (1.0 - mopts.beta_trust)).max(1e-3),
                glo,
                0.0,
            ],
            hi: [reference.beta_per_m * (1.0 + mopts.beta_trust), ghi, 1.0],
            free: [true, true, omega_free],
        };
        let mut t = theta;
        if c0 == 0.0 {
            c0 = problem.residuals(&t).1;
        }
        // weights: the measured values first, then (Pearson) photon noise
        // from the model at the solution; the model's own noise at the
        // current solution, held during each solve
        for _ in 0..2 {
            problem.set_weights(&t, c0, &data_var_e2);
            let (nt, it) = problem.solve(t, opts.max_iterations);
            iterations += it;
            t = nt;
            c0 = problem.residuals(&t).1;
            data_var_e2 = model
                .eval(&t)
                .iter()
                .zip(&pixels)
                .map(|(&(u, _), p)| {
                    let f = &frames[p.s.frame];
                    let n_avg = f.frames_averaged.max(1) as f64;
                    pixel_variance_e2(c0 * u, opts.read_noise_e) / n_avg + extra_var(f, &p.s)
                })
                .collect();
        }
        let moved = (t.beta / theta.beta - 1.0).abs() > 0.03
            || (t.g - theta.g).abs() > 0.015
            || (t.omega - theta.omega).abs() > 0.02;
        theta = t;
        if (!moved && spp == mopts.spp) || traces >= mopts.max_traces {
            let fitted = Fitted {
                model: &model,
                data_var_e2: &data_var_e2,
                theta,
                c0,
                omega_free,
                iterations,
                traces,
            };
            return finish(opts, &fitted, mopts);
        }
        if !moved {
            spp = mopts.spp;
        }
    }
}

/// Known extra variance of a sample's pixel, e-^2.
pub(super) fn extra_var(f: &SheetFrame, s: &Sample) -> f64 {
    let w = f.camera.intrinsics.width as usize;
    f.noise_var_e2
        .as_ref()
        .and_then(|v| v.get(s.pixel.1 as usize * w + s.pixel.0 as usize))
        .map_or(0.0, |&v| f64::from(v).max(0.0))
}

/// The solution and what it was computed from.
struct Fitted<'a> {
    model: &'a Model<'a>,
    data_var_e2: &'a [f64],
    theta: Theta,
    c0: f64,
    omega_free: bool,
    iterations: usize,
    traces: usize,
}

/// Standard errors, residuals and warnings at the solution.
// long: the solution's figures in order (standard errors, residual image, chi-square, model error, warnings), sharing the residuals
fn finish(
    opts: &MediumFitOptions,
    fitted: &Fitted,
    mopts: &MultipleOptions,
) -> Result<MediumFit, CalibrationError> {
    let Fitted {
        model,
        data_var_e2,
        theta: t,
        c0,
        omega_free,
        iterations,
        traces,
    } = *fitted;
    let weight = |i: usize, se: f64| 1.0 / (data_var_e2[i] + (c0 * se).powi(2));
    let pixels = model.pixels;
    let at = |t: &Theta| -> Vec<f64> { model.eval(t).iter().map(|x| x.0).collect() };
    let (u0, se0): (Vec<f64>, Vec<f64>) = model.eval(&t).into_iter().unzip();
    let mut names = vec!["beta_per_m".to_string(), "g".into(), "c0".into()];
    let omega_at_bound = omega_free && (t.omega <= 1e-6 || t.omega >= 1.0 - 1e-6);
    let mut steps: Vec<(usize, f64)> = vec![(0, 1e-4 * t.beta), (1, 1e-4)];
    if omega_free && !omega_at_bound {
        names.push("omega".into());
        steps.push((2, if t.omega + 1e-4 > 1.0 { -1e-4 } else { 1e-4 }));
    }
    let derivs: Vec<Vec<f64>> = steps
        .iter()
        .map(|&(k, h)| {
            let mut tp = t;
            match k {
                0 => tp.beta += h,
                1 => tp.g += h,
                _ => tp.omega += h,
            }
            at(&tp)
                .iter()
                .zip(&u0)
                .map(|(a, b)| c0 * (a - b) / h)
                .collect()
        })
        .collect();
    let n_par = names.len();
    let mut jtwj = vec![0.0; n_par * n_par];
    let (mut chi2, mut sum_r2, mut sum_rel2) = (0.0, 0.0, 0.0);
    let mut excess = Vec::with_capacity(pixels.len());
    for (i, p) in pixels.iter().enumerate() {
        let w = weight(i, se0[i]);
        let mut row: Vec<f64> = vec![derivs[0][i], derivs[1][i], u0[i]];
        row.extend(derivs.iter().skip(2).map(|d| d[i]));
        for a in 0..n_par {
            for b in 0..n_par {
                jtwj[a * n_par + b] += w * row[a] * row[b];
            }
        }
        let r = p.s.y_e - c0 * u0[i];
        chi2 += w * r * r;
        excess.push((r, 1.0 / w, c0 * u0[i]));
        sum_r2 += r * r;
        sum_rel2 += (r / p.s.y_e).powi(2);
    }
    let n = pixels.len();
    let reduced_chi2 = chi2 / (n - n_par) as f64;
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
    let correlation = (0..n_par * n_par)
        .map(|k| {
            let (a, b) = (k / n_par, k % n_par);
            cov[k] / (cov[a * n_par + a] * cov[b * n_par + b]).sqrt()
        })
        .collect();
    let residual_rms_e = (sum_r2 / n as f64).sqrt();
    let residual_rms_relative = (sum_rel2 / n as f64).sqrt();
    let mut warnings = Vec::new();
    if reduced_chi2 > opts.warn_reduced_chi2 {
        warnings.push(format!(
            "the multiple-scattering model leaves a residual {:.1} times the noise (reduced \
             chi-square {:.1}, RMS {:.2}% of the signal): a wrong camera or light pose, a wrong \
             sheet albedo or cone, stray light, or a medium that is not homogeneous; check the \
             poses and the sheet before trusting these numbers",
            reduced_chi2.sqrt(),
            reduced_chi2,
            100.0 * residual_rms_relative
        ));
    }
    if omega_at_bound {
        warnings.push(format!(
            "omega ran into its bound ({:.2}); its standard error is not defined. Hold omega at \
             a known value (--omega) instead",
            t.omega
        ));
    }
    let (glo, ghi) = pixels[0].table.g_range();
    if (t.g - ghi).abs() < 1e-9 || (t.g - glo).abs() < 1e-9 {
        warnings.push(format!(
            "g stopped at the edge of the range traced ({glo:.2}..{ghi:.2}) after {traces} traces \
             (at most {}): not converged",
            mopts.max_traces
        ));
    }
    if se[0] > 0.1 * t.beta || se[1] > 0.1 {
        warnings.push(format!(
            "poorly determined: beta {:.3} ± {:.3} /m, g {:.3} ± {:.3}; add states with other \
             light-camera baselines",
            t.beta, se[0], t.g, se[1]
        ));
    }
    let idx = |name: &str| names.iter().position(|x| x == name);
    Ok(MediumFit {
        beta_per_m: Estimate::new(t.beta, se[0]),
        g: Estimate::new(t.g, se[1]),
        c0: Estimate::new(c0, se[2]),
        omega: omega_free.then(|| Estimate::new(t.omega, idx("omega").map_or(f64::NAN, |k| se[k]))),
        held_omega: (!omega_free).then_some(t.omega),
        offset_e: None,
        parameters: names,
        correlation,
        residual_rms_e,
        residual_rms_relative,
        reduced_chi2,
        model_rel_error: super::model_rel_error(excess.into_iter()),
        pixels_used: n,
        iterations,
        warnings,
    })
}

#[cfg(test)]
mod tests;
