//! Multiple scattering of one medium, reweighted to another: the path
//! tracer's multiply-scattered light at a pixel as a smooth function of
//! (beta, omega, g), from one set of paths traced in a reference medium.
//!
//! A light path with `n` water vertices and length `L` through the water
//! (light to camera) carries, in a homogeneous medium,
//! `prod_k (omega beta P_g(cos_k)) exp(-beta L)` times factors that do not
//! depend on the medium (surfaces, the source, geometry). Traced in the
//! reference medium `(beta_0, omega_0, g_0)`, its estimate `v_0` is that
//! product over the density the tracer drew it with, which does not
//! change; so in another medium the same sample estimates
//!
//! `v = v_0 (omega beta / (omega_0 beta_0))^n exp(-(beta - beta_0) L)
//!      prod_k P_g(cos_k) / P_g0(cos_k)`,
//!
//! unbiased (importance sampling with the reference's densities and
//! multiple-importance weights, which still sum to one over the
//! strategies). Nothing is approximated but the bookkeeping below; the
//! price is variance that grows with the distance from the reference, so
//! callers re-trace when a fit moves far ([`ReweightTable::covers`]).
//!
//! The bookkeeping: each contribution is added, for every `g` of a small
//! grid about `g_0` (the phase ratios are exact there), to a histogram bin
//! of its event count `n` and length `L`, keeping the bin's sum of values
//! and of values times length. In another medium a bin counts with the
//! factor above at its mean length (error `~ (delta beta w)^2 / 24` for bin
//! width `w`: 2e-4 for `delta beta` = 1.5 /m, `w` = 5 cm); between grid
//! values of `g` the result is interpolated by a cubic through the four
//! nearest (smooth: the phase ratios are analytic in `g`). Contributions
//! with more than [`ReweightGrid::max_events`] water vertices share the last
//! event bin (their weight is at most `omega^max_events`; counted at that
//! `n`).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::geometry::{Camera, SpotLight};
use crate::optics::{hg_phase, Medium};
use crate::render::Scene;

use super::camera_rays::CameraRays;
use super::integrator::{Recorder, Tracer};
use super::passes::{trace_pixel, PassStats};
use super::{PathTraceError, PathTraceSettings};

/// How contributions are binned, and the medium they were traced in.
#[derive(Debug, Clone, PartialEq)]
pub struct ReweightGrid {
    /// The medium the paths are traced in.
    pub reference: Medium,
    /// Values of `g` the phase ratios are kept for, ascending.
    pub g_values: Vec<f64>,
    /// Event-count bins: `0..=max_events` (the last also holds more).
    pub max_events: usize,
    /// Width of a length bin, m.
    pub length_bin_m: f64,
    /// Length bins (the last also holds longer paths).
    pub length_bins: usize,
}

/// Most `|g|` on the grid.
pub const G_GRID_LIMIT: f64 = 0.97;

impl ReweightGrid {
    /// A grid about `reference`: `g` from `g_0 - 3 step` to `g_0 + 3 step`
    /// (inside +-[`G_GRID_LIMIT`]), event counts to 24, lengths to 3 m in
    /// 5 cm bins.
    pub fn about(reference: Medium, g_step: f64) -> Self {
        let g_values = (-3..=3)
            .map(|k| reference.g + g_step * k as f64)
            .filter(|g| g.abs() <= G_GRID_LIMIT)
            .collect();
        ReweightGrid {
            reference,
            g_values,
            max_events: 24,
            length_bin_m: 0.05,
            length_bins: 60,
        }
    }

    fn bins(&self) -> usize {
        (self.max_events + 1) * self.length_bins
    }

    #[inline]
    fn bin(&self, events: usize, length_m: f64) -> usize {
        let n = events.min(self.max_events);
        let l = ((length_m / self.length_bin_m) as usize).min(self.length_bins - 1);
        n * self.length_bins + l
    }
}

/// One histogram bin after tracing: event count, summed value, mean length.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Bin {
    events: u16,
    value: f64,
    length_m: f64,
}

/// The multiply-scattered radiance of one pixel, reweightable to any
/// medium near the reference.
#[derive(Debug, Clone, PartialEq)]
pub struct ReweightTable {
    /// Per `g` of the grid, the non-empty bins.
    bins: Vec<Vec<Bin>>,
    g_values: Vec<f64>,
    reference: Medium,
    /// The multiply-scattered radiance in the reference medium (mean over
    /// the paths) and its standard error from the passes.
    pub value_ref: f64,
    pub std_error_ref: f64,
    /// The full radiance (every order) in the reference medium, and its
    /// standard error.
    pub full_ref: f64,
    pub full_std_error_ref: f64,
}

impl ReweightTable {
    /// The range of `g` the table interpolates in.
    pub fn g_range(&self) -> (f64, f64) {
        (self.g_values[0], *self.g_values.last().unwrap_or(&0.0))
    }

    /// Whether `medium` lies where the reweighting is trusted: `g` inside
    /// the grid and beta within `beta_fraction` of the reference's.
    pub fn covers(&self, medium: &Medium, beta_fraction: f64) -> bool {
        let (lo, hi) = self.g_range();
        let b0 = self.reference.beta_per_m;
        medium.g >= lo - 1e-12
            && medium.g <= hi + 1e-12
            && (medium.beta_per_m - b0).abs() <= beta_fraction * b0
    }

    /// The multiply-scattered radiance in `medium` (same units as the
    /// traced image). `g` outside the grid is clamped to it.
    pub fn value(&self, medium: &Medium) -> f64 {
        let r = &self.reference;
        let a = (medium.omega * medium.beta_per_m) / (r.omega * r.beta_per_m);
        let delta = medium.beta_per_m - r.beta_per_m;
        let at_k = |k: usize| -> f64 {
            self.bins[k]
                .iter()
                .map(|b| b.value * a.powi(b.events as i32) * (-delta * b.length_m).exp())
                .sum()
        };
        let g = medium.g.clamp(self.g_range().0, self.g_range().1);
        let gs = &self.g_values;
        if gs.len() == 1 {
            return at_k(0);
        }
        // the four nearest grid values (fewer at the ends of short grids)
        let m = gs.len().min(4);
        let nearest = gs
            .iter()
            .position(|&x| x >= g)
            .unwrap_or(gs.len() - 1)
            .max(1);
        let start = nearest.saturating_sub(m / 2).min(gs.len() - m);
        let idx: Vec<usize> = (start..start + m).collect();
        // Lagrange interpolation through (g_k, I_k)
        idx.iter()
            .map(|&k| {
                let basis: f64 = idx
                    .iter()
                    .filter(|&&j| j != k)
                    .map(|&j| (g - gs[j]) / (gs[k] - gs[j]))
                    .product();
                basis * at_k(k)
            })
            .sum()
    }

    /// Standard error of [`ReweightTable::value`] in `medium`, taken as the
    /// reference's relative error (the reweighting's own growth of the
    /// spread is not counted: callers keep `medium` near the reference).
    pub fn std_error(&self, medium: &Medium) -> f64 {
        if self.value_ref > 0.0 {
            self.std_error_ref * (self.value(medium) / self.value_ref).abs()
        } else {
            self.std_error_ref
        }
    }
}

/// Fills one pixel's histograms.
struct TableRecorder<'g> {
    grid: &'g ReweightGrid,
    s0: Vec<f64>,
    s1: Vec<f64>,
    /// The phase-ratio products of the current path's prefix, per `g`.
    prefix_len: usize,
    prefix_prod: Vec<f64>,
    pass_sum: f64,
    passes: PassStats,
}

impl<'g> TableRecorder<'g> {
    fn new(grid: &'g ReweightGrid) -> Self {
        let n = grid.g_values.len() * grid.bins();
        TableRecorder {
            grid,
            s0: vec![0.0; n],
            s1: vec![0.0; n],
            prefix_len: 0,
            prefix_prod: vec![1.0; grid.g_values.len()],
            pass_sum: 0.0,
            passes: PassStats::default(),
        }
    }

    #[inline]
    fn ratio(&self, k: usize, cos: f64) -> f64 {
        let g0 = self.grid.reference.g;
        hg_phase(self.grid.g_values[k], cos) / hg_phase(g0, cos)
    }

    fn finish(self, spp: usize, full: &PassStats) -> ReweightTable {
        let grid = self.grid;
        let scale = 1.0 / spp as f64;
        let bins = (0..grid.g_values.len())
            .map(|k| {
                let base = k * grid.bins();
                (0..grid.bins())
                    .filter(|&b| self.s0[base + b] != 0.0)
                    .map(|b| Bin {
                        events: (b / grid.length_bins) as u16,
                        value: self.s0[base + b] * scale,
                        length_m: self.s1[base + b] / self.s0[base + b],
                    })
                    .collect()
            })
            .collect();
        ReweightTable {
            bins,
            g_values: grid.g_values.clone(),
            reference: grid.reference,
            value_ref: self.passes.mean,
            std_error_ref: self.passes.std_error(),
            full_ref: full.mean,
            full_std_error_ref: full.std_error(),
        }
    }
}

impl Recorder for TableRecorder<'_> {
    const ACTIVE: bool = true;

    fn record(&mut self, value: f64, length_m: f64, prefix: &[f64], tail: &[f64]) {
        if value == 0.0 || !value.is_finite() {
            return;
        }
        self.pass_sum += value;
        let kn = self.grid.g_values.len();
        while self.prefix_len < prefix.len() {
            let c = prefix[self.prefix_len];
            for k in 0..kn {
                self.prefix_prod[k] *= self.ratio(k, c);
            }
            self.prefix_len += 1;
        }
        let bin = self.grid.bin(prefix.len() + tail.len(), length_m);
        let bins = self.grid.bins();
        for k in 0..kn {
            let mut w = self.prefix_prod[k];
            for &c in tail {
                w *= self.ratio(k, c);
            }
            let v = value * w;
            self.s0[k * bins + bin] += v;
            self.s1[k * bins + bin] += v * length_m;
        }
    }

    fn start_path(&mut self) {
        self.prefix_len = 0;
        self.prefix_prod.iter_mut().for_each(|p| *p = 1.0);
    }

    fn end_pass(&mut self, paths: usize) {
        self.passes.push(self.pass_sum / paths as f64);
        self.pass_sum = 0.0;
    }
}

/// Trace the pixels `pixels` (column, row) of a view in `grid.reference`
/// (the scene's own medium is replaced by it) and keep, per pixel, the
/// multiply-scattered light (two or more scattering events) as a
/// [`ReweightTable`]. Each pixel draws from the same stream as in
/// [`super::render_full`] with the same seed.
pub fn trace_tables(
    scene: &Scene,
    camera: &Camera,
    light: &SpotLight,
    pixels: &[(usize, usize)],
    settings: &PathTraceSettings,
    grid: &ReweightGrid,
) -> Result<Vec<ReweightTable>, PathTraceError> {
    settings.validate()?;
    let scene_err = |what, message| PathTraceError::Scene { what, message };
    camera
        .intrinsics
        .validate()
        .map_err(|m| scene_err("camera", m))?;
    light.validate().map_err(|m| scene_err("light", m))?;
    grid.reference
        .validate()
        .map_err(|m| scene_err("medium", m))?;
    if grid.g_values.is_empty() {
        return Err(scene_err("reweighting grid", "no value of g".into()));
    }
    let (w, h) = (
        camera.intrinsics.width as usize,
        camera.intrinsics.height as usize,
    );
    if let Some(&(i, j)) = pixels.iter().find(|&&(i, j)| i >= w || j >= h) {
        return Err(scene_err(
            "pixels",
            format!("pixel ({i}, {j}) is outside the {w} x {h} image"),
        ));
    }
    let rays = CameraRays::new(camera, settings.filter);
    let tracer = Tracer::new(
        scene.bvh,
        &scene.surface.albedo,
        grid.reference,
        light,
        settings,
    );
    let base = ChaCha8Rng::seed_from_u64(settings.seed);
    Ok(pixels
        .par_iter()
        .map(|&(i, j)| {
            let mut rec = TableRecorder::new(grid);
            let p = trace_pixel(&tracer, &rays, &base, (i, j), j * w + i, settings, &mut rec);
            rec.finish(settings.spp, &p.full)
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Albedo, Bvh, Intrinsics, Pose, Surface};
    use crate::math::Vec3;
    use crate::render::pathtrace::{render_full, PixelFilter};
    use crate::scenes::plane;

    fn sheet_view() -> (Surface, Camera, SpotLight) {
        let surface = Surface::new(plane(Vec3::ZERO, 2.0, 2.0, 1, 1), Albedo::Uniform(0.9));
        let camera = Camera::new(
            Intrinsics::from_hfov(16, 12, 70f64.to_radians()),
            Pose::looking(Vec3::new(0.0, 0.0, 0.2), -Vec3::Z, Vec3::Y),
        );
        let light = SpotLight::new(Vec3::new(0.06, 0.0, 0.2), -Vec3::Z, 30f64.to_radians(), 1.0);
        (surface, camera, light)
    }

    /// In the reference medium the tables hold exactly the tracer's
    /// multiply-scattered light (full minus single, same paths).
    #[test]
    fn tables_in_the_reference_medium_are_the_traced_multiple_scattering() {
        let (surface, camera, light) = sheet_view();
        let bvh = Bvh::new(&surface.mesh);
        let medium = Medium {
            beta_per_m: 3.0,
            g: 0.7,
            omega: 0.9,
        };
        let scene = Scene {
            surface: &surface,
            bvh: &bvh,
            medium,
        };
        let settings = PathTraceSettings {
            spp: 64,
            passes: 4,
            seed: 3,
            filter: PixelFilter::Center,
            ..PathTraceSettings::default()
        };
        let frame = render_full(&scene, &camera, &light, &settings).unwrap();
        let pixels: Vec<(usize, usize)> =
            (0..12).flat_map(|j| (0..16).map(move |i| (i, j))).collect();
        let grid = ReweightGrid::about(medium, 0.05);
        let tables = trace_tables(&scene, &camera, &light, &pixels, &settings, &grid).unwrap();
        for (t, &(i, j)) in tables.iter().zip(&pixels) {
            let k = j * 16 + i;
            let ms = frame.image[k] - frame.single[k];
            assert!(ms > 0.0);
            assert!((t.full_ref - frame.image[k]).abs() <= 1e-12 * frame.image[k]);
            assert!(
                (t.value_ref - ms).abs() <= 1e-9 * frame.image[k],
                "{} vs {ms}",
                t.value_ref
            );
            let v = t.value(&medium);
            assert!((v - ms).abs() <= 1e-9 * frame.image[k], "{v} vs {ms}");
        }
    }

    // long: one test scenario: the tables reweighted to another medium against independent tracing in it
    /// Reweighted to another medium, the tables agree with paths traced
    /// in that medium (independent samples) within their standard errors.
    #[test]
    fn tables_reweighted_agree_with_tracing_in_the_other_medium() {
        let (surface, camera, light) = sheet_view();
        let bvh = Bvh::new(&surface.mesh);
        let reference = Medium {
            beta_per_m: 3.0,
            g: 0.7,
            omega: 0.9,
        };
        let settings = PathTraceSettings {
            spp: 1024,
            passes: 8,
            seed: 5,
            filter: PixelFilter::Center,
            ..PathTraceSettings::default()
        };
        let pixels: Vec<(usize, usize)> = (0..12)
            .step_by(3)
            .flat_map(|j| (0..16).step_by(3).map(move |i| (i, j)))
            .collect();
        let grid = ReweightGrid::about(reference, 0.05);
        let scene = |medium| Scene {
            surface: &surface,
            bvh: &bvh,
            medium,
        };
        let tables = trace_tables(
            &scene(reference),
            &camera,
            &light,
            &pixels,
            &settings,
            &grid,
        )
        .unwrap();
        for target in [
            Medium {
                beta_per_m: 3.6,
                g: 0.76,
                omega: 0.95,
            },
            Medium {
                beta_per_m: 2.5,
                g: 0.63,
                omega: 0.95,
            },
        ] {
            let other = PathTraceSettings {
                seed: 99,
                ..settings
            };
            let frame = render_full(&scene(target), &camera, &light, &other).unwrap();
            let (mut chi2, mut sum_t, mut sum_f) = (0.0, 0.0, 0.0);
            for (t, &(i, j)) in tables.iter().zip(&pixels) {
                let k = j * 16 + i;
                let ms = frame.image[k] - frame.single[k];
                let v = t.value(&target);
                // the traced frame's error of full - single is at most that of full + single
                let se2 = frame.std_error[k].powi(2)
                    + frame.single_std_error[k].powi(2)
                    + t.std_error(&target).powi(2);
                chi2 += (v - ms).powi(2) / se2;
                sum_t += v;
                sum_f += ms;
            }
            let n = pixels.len() as f64;
            eprintln!(
                "{target:?}: chi2/n {:.2}, sum ratio {:.4}, moved {:.3}",
                chi2 / n,
                sum_t / sum_f,
                t_sum(&tables, &reference) / sum_f - 1.0
            );
            assert!(chi2 / n < 2.0, "{target:?}: chi2/n = {}", chi2 / n);
            // the sums agree to well under the effect of the change
            let moved = (t_sum(&tables, &reference) - sum_f).abs() / sum_f;
            assert!(moved > 0.05, "the medium change moved the sum only {moved}");
            assert!(
                (sum_t / sum_f - 1.0).abs() < 0.02,
                "{target:?}: sum {sum_t} vs {sum_f}"
            );
        }
    }

    fn t_sum(tables: &[ReweightTable], m: &Medium) -> f64 {
        tables.iter().map(|t| t.value(m)).sum()
    }

    #[test]
    fn pixels_outside_the_image_are_refused() {
        let (surface, camera, light) = sheet_view();
        let bvh = Bvh::new(&surface.mesh);
        let medium = Medium::new(3.0, 0.7);
        let scene = Scene {
            surface: &surface,
            bvh: &bvh,
            medium,
        };
        let grid = ReweightGrid::about(medium, 0.05);
        let e = trace_tables(
            &scene,
            &camera,
            &light,
            &[(16, 0)],
            &PathTraceSettings::default(),
            &grid,
        )
        .unwrap_err();
        assert!(e.to_string().contains("(16, 0)"), "{e}");
    }
}
