//! The multiple-scattering image model of one view.
//!
//! For Lambertian surfaces a pixel records
//!
//! `I = B_total + rho(y) E_total(y) exp(-beta l_SC) + blur[rho]`,
//!
//! with `y` the surface point its ray meets. The sharp terms come from the
//! single-scattering renderer ([`super::render`]), exactly: the water's
//! single scattering `B` and the direct irradiance `D` with its shadows.
//! Everything smooth comes from the path tracer on a coarse grid of pixel
//! blocks ([`super::pathtrace::parts`]), for a surface of one reference
//! albedo, and is interpolated to every pixel:
//!
//! - `B_total = B + water`: the water's light of every order;
//! - `E_total = D / pi + surface`: the radiance leaving `y` per unit albedo,
//!   every order of its irradiance through the water (the single model's
//!   ambient `A` is part of `surface`, and not counted again);
//! - `blur[rho] ~ blur rho_bar`: the light of the neighbouring surface
//!   points scattered into the ray, per unit albedo, times the albedo of
//!   the neighbourhood (`rho_bar`, found by the descattering).
//!
//! What the traced parts leave out: light that met the surface twice is
//! counted at the reference albedo for the second point; the blur is
//! counted for the neighbourhood's mean albedo. Both are measured against
//! the path tracer in the tests.

use crate::geometry::{Camera, SpotLight};
use crate::render::pathtrace::{
    trace_parts, BlockParts, PartsGrid, PathTraceError, PathTraceSettings,
};
use crate::render::{Frame, Scene};

/// How the traced parts of a view are made.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MultipleSettings {
    /// Fine pixels per side of a traced block.
    pub stride_px: usize,
    /// Paths per block.
    pub spp: usize,
    /// Independent passes (for the standard errors).
    pub passes: usize,
    /// Seed of the traces.
    pub seed: u64,
    /// Albedo of the surface in the traces: the parts are per unit albedo
    /// around this operating point. In (0, 1].
    pub reference_albedo: f64,
}

impl Default for MultipleSettings {
    fn default() -> Self {
        MultipleSettings {
            stride_px: 8,
            spp: 256,
            passes: 8,
            seed: 1,
            reference_albedo: 0.5,
        }
    }
}

/// The image model that descatters frames (`[medium] model` in rig and
/// scene files).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ImageModel {
    /// Single scattering, the paper's model (fast; right in clear water).
    Single,
    /// Every order of scattering: the single render and the traced smooth
    /// parts of [`multiple_view`], made with these settings.
    Multiple(MultipleSettings),
}

impl ImageModel {
    /// Its name in files: `single` or `multiple`.
    pub fn name(&self) -> &'static str {
        self.kind().name()
    }

    /// Which of the two it is.
    pub fn kind(&self) -> ImageModelKind {
        match self {
            ImageModel::Single => ImageModelKind::Single,
            ImageModel::Multiple(_) => ImageModelKind::Multiple,
        }
    }
}

impl ImageModelKind {
    /// Its name in files.
    pub fn name(self) -> &'static str {
        match self {
            ImageModelKind::Single => "single",
            ImageModelKind::Multiple => "multiple",
        }
    }
}

/// The name of an image model, as files write it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ImageModelKind {
    /// `single`.
    Single,
    /// `multiple` (the default: real water scatters many times).
    #[default]
    Multiple,
}

impl std::str::FromStr for ImageModelKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "single" => Ok(ImageModelKind::Single),
            "multiple" => Ok(ImageModelKind::Multiple),
            other => Err(format!(
                "unknown model {other:?}: use \"single\" or \"multiple\""
            )),
        }
    }
}

impl MultipleSettings {
    /// Check the settings; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        if !(2..=256).contains(&self.stride_px) {
            return Err(format!(
                "stride_px must be in 2..=256, got {}",
                self.stride_px
            ));
        }
        if !(2..=65_536).contains(&self.spp) {
            return Err(format!("spp must be in 2..=65536, got {}", self.spp));
        }
        if self.passes < 2 || !self.spp.is_multiple_of(self.passes) {
            return Err(format!(
                "spp {} must split into at least 2 equal passes, got {} passes",
                self.spp, self.passes
            ));
        }
        if !(self.reference_albedo > 0.0 && self.reference_albedo <= 1.0) {
            return Err(format!(
                "reference_albedo must be in (0, 1], got {}",
                self.reference_albedo
            ));
        }
        Ok(())
    }
}

/// The multiple-scattering model of one view, per pixel (row-major, the
/// frame's size; e- like the frame).
#[derive(Debug, Clone, PartialEq)]
pub struct MultipleView {
    pub width: usize,
    pub height: usize,
    /// `B_total`: the water's light of every order.
    pub backscatter: Vec<f64>,
    /// Signal per unit albedo of the pixel's surface point, every order,
    /// attenuated along the ray: `E_total exp(-beta l_SC)`.
    pub signal: Vec<f64>,
    /// Light of the neighbouring surface per unit albedo (scale by the
    /// neighbourhood's albedo).
    pub blur: Vec<f64>,
    /// Monte Carlo variances of the three (their traced parts' standard
    /// errors, interpolated, squared).
    pub backscatter_var: Vec<f64>,
    pub signal_var: Vec<f64>,
    pub blur_var: Vec<f64>,
    /// The traced grid it was built from.
    pub grid: PartsGrid,
}

impl MultipleView {
    /// The model's image for albedo `rho` at each pixel's point and
    /// neighbourhood albedo `rho_bar`, e-.
    pub fn image(&self, rho: &[f64], rho_bar: &[f64]) -> Vec<f64> {
        (0..self.backscatter.len())
            .map(|k| self.backscatter[k] + rho[k] * self.signal[k] + rho_bar[k] * self.blur[k])
            .collect()
    }
}

impl MultipleView {
    /// The albedo of each pixel's neighbourhood as its blurred light sees
    /// it: per block, the `weight`-weighted mean of `rho` (clamped to [0,
    /// 1.5]); per block again, the mean of those over the blocks its blurred
    /// light came from, weighted by their shares (`outside` for surface
    /// outside the image, and for blocks without weight); interpolated
    /// bilinearly to the pixels.
    pub fn neighbourhood(&self, rho: &[f64], weight: &[f64], outside: f64) -> Vec<f64> {
        let g = &self.grid;
        let nb = g.cols * g.rows;
        let (mut num, mut den) = (vec![0.0; nb], vec![0.0; nb]);
        for (k, (&r, &w)) in rho.iter().zip(weight).enumerate() {
            if w > 0.0 && r.is_finite() {
                let b = (k / self.width / g.stride) * g.cols + (k % self.width) / g.stride;
                num[b] += w * r.clamp(0.0, 1.5);
                den[b] += w;
            }
        }
        let block_rho: Vec<f64> = (0..nb)
            .map(|b| {
                if den[b] > 0.0 {
                    num[b] / den[b]
                } else {
                    outside
                }
            })
            .collect();
        let seen: Vec<f64> = g
            .blur_sources
            .iter()
            .map(|src| {
                if src.is_empty() {
                    return outside;
                }
                src.iter()
                    .map(|&(b, f)| f as f64 * block_rho.get(b as usize).copied().unwrap_or(outside))
                    .sum()
            })
            .collect();
        let s = g.stride as f64;
        let at = |p: usize, n: usize| -> (usize, usize, f64) {
            let f = ((p as f64 + 0.5) / s - 0.5).clamp(0.0, (n - 1) as f64);
            let a0 = f.floor() as usize;
            ((a0), (a0 + 1).min(n - 1), f - a0 as f64)
        };
        (0..self.width * self.height)
            .map(|k| {
                let (a0, a1, tx) = at(k % self.width, g.cols);
                let (b0, b1, ty) = at(k / self.width, g.rows);
                let v = |a: usize, b: usize| seen[b * g.cols + a];
                (1.0 - ty) * ((1.0 - tx) * v(a0, b0) + tx * v(a1, b0))
                    + ty * ((1.0 - tx) * v(a0, b1) + tx * v(a1, b1))
            })
            .collect()
    }
}

/// Sums over fused views of the multiple model's scattered light against
/// the single model's, for the view predictor's gains
/// ([`crate::plan::model::ScatteringGains`]): over the pixels that see the
/// surface, `sum(E_total - E_direct) / sum(E - E_direct)` (the surface's
/// scattered light of every order against the single model's ambient
/// part), `sum(B_total) / sum(B)` and `sum(blur) / sum(E)` (the blur is
/// the surface's own light scattered forward, so it goes with the signal,
/// not with the water's light), and the relative Monte
/// Carlo error of the traced parts (an error of the model's image like any
/// other, for the predictor).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GainSums {
    ambient_num: f64,
    ambient_den: f64,
    backscatter_num: f64,
    backscatter_den: f64,
    blur_num: f64,
    signal_den: f64,
    mc_variance: f64,
    image_squared: f64,
}

impl GainSums {
    /// Add a view: its single-scatter `frame` and multiple model `view`,
    /// the blur counted at albedo `rho_bar`.
    pub fn add(&mut self, frame: &Frame, view: &MultipleView, rho_bar: f64) {
        for k in 0..frame.face_id.len().min(view.signal.len()) {
            if frame.face_id[k] < 0 {
                continue;
            }
            let (d, a) = (frame.direct[k], frame.ambient[k]);
            let e = frame.signal[k];
            let e_direct = if d + a > 0.0 { e * d / (d + a) } else { 0.0 };
            let (an, ad) = (view.signal[k] - e_direct, e - e_direct);
            let (bn, bd) = (view.backscatter[k], frame.backscatter[k]);
            let un = view.blur[k];
            let r2 = rho_bar * rho_bar;
            let mc = view.backscatter_var[k] + r2 * (view.signal_var[k] + view.blur_var[k]);
            let image = bn + rho_bar * (view.signal[k] + un);
            if [an, ad, bn, bd, un, mc, image]
                .iter()
                .all(|v| v.is_finite())
            {
                self.ambient_num += an;
                self.ambient_den += ad;
                self.backscatter_num += bn;
                self.backscatter_den += bd;
                self.blur_num += un;
                self.signal_den += e;
                self.mc_variance += mc;
                self.image_squared += image * image;
            }
        }
    }

    /// The relative Monte Carlo error of the model's traced parts, RMS over
    /// the pixels, at the operating albedo (0 before any view).
    pub fn mc_rel_error(&self) -> f64 {
        if self.image_squared > 0.0 {
            (self.mc_variance / self.image_squared).sqrt()
        } else {
            0.0
        }
    }

    /// The gains on A and on B, and the blur per unit of the single
    /// model's signal; `None` before any view with scattered light was
    /// added.
    pub fn gains(&self) -> Option<(f64, f64, f64)> {
        (self.ambient_den > 0.0 && self.backscatter_den > 0.0).then(|| {
            (
                (self.ambient_num / self.ambient_den).max(0.0),
                (self.backscatter_num / self.backscatter_den).max(0.0),
                (self.blur_num / self.ambient_e_den()).max(0.0),
            )
        })
    }

    fn ambient_e_den(&self) -> f64 {
        self.signal_den.max(f64::MIN_POSITIVE)
    }
}

/// Build the multiple-scattering model of a view from its single-scatter
/// frame (`frame`, rendered from `camera` with `light` in `scene`) and a
/// trace of the smooth parts. The trace uses `scene`'s mesh and medium with
/// a uniform albedo `settings.reference_albedo` (not the scene's albedo,
/// which the model does not know).
// long: the trace, then one per-pixel pass assembling B_total, E_total and the blur from the render and the grid
pub fn multiple_view(
    scene: &Scene,
    camera: &Camera,
    light: &SpotLight,
    frame: &Frame,
    settings: &MultipleSettings,
) -> Result<MultipleView, PathTraceError> {
    let (w, h) = (frame.width, frame.height);
    if (w, h)
        != (
            camera.intrinsics.width as usize,
            camera.intrinsics.height as usize,
        )
    {
        return Err(PathTraceError::Scene {
            what: "frame",
            message: format!(
                "is {w} x {h}, the camera {} x {}",
                camera.intrinsics.width, camera.intrinsics.height
            ),
        });
    }
    let pt = PathTraceSettings {
        spp: settings.spp,
        passes: settings.passes,
        seed: settings.seed,
        ..PathTraceSettings::default()
    };
    let grid = trace_parts(
        scene.bvh,
        scene.medium,
        camera,
        light,
        settings.stride_px,
        settings.reference_albedo,
        &pt,
    )?;
    let beta = scene.medium.beta_per_m;
    let forward = camera.pose.forward();
    let n = w * h;
    let mut view = MultipleView {
        width: w,
        height: h,
        backscatter: Vec::with_capacity(n),
        signal: Vec::with_capacity(n),
        blur: Vec::with_capacity(n),
        backscatter_var: Vec::with_capacity(n),
        signal_var: Vec::with_capacity(n),
        blur_var: Vec::with_capacity(n),
        grid: PartsGrid {
            blocks: Vec::new(),
            blur_sources: Vec::new(),
            ..grid
        },
    };
    for j in 0..h {
        for i in 0..w {
            let k = j * w + i;
            let p = interpolate(&grid, i, j);
            view.backscatter.push(frame.backscatter[k] + p.water);
            view.backscatter_var.push(p.water_se * p.water_se);
            view.blur.push(p.blur);
            view.blur_var.push(p.blur_se * p.blur_se);
            let depth = frame.depth_m[k] as f64;
            let attenuation = match camera.ray_dir(i as f64, j as f64) {
                Some(d) if frame.face_id[k] >= 0 && depth.is_finite() => {
                    let l = depth / d.dot(forward).max(1e-9);
                    (-beta * l).exp()
                }
                _ => 0.0,
            };
            let direct = frame.direct[k] / std::f64::consts::PI;
            view.signal.push((direct + p.surface) * attenuation);
            view.signal_var
                .push((p.surface_se * attenuation) * (p.surface_se * attenuation));
        }
    }
    view.grid.blocks = grid.blocks;
    view.grid.blur_sources = grid.blur_sources;
    Ok(view)
}

/// The traced parts at fine pixel `(i, j)`: bilinear between the centres of
/// the four nearest blocks, extrapolated linearly beyond the outermost
/// centres (the parts vary on the scale of the beam, a few blocks, so
/// holding the border blocks' values would be off by a good part of a
/// block's change). The surface part is only taken from blocks whose
/// samples met a surface, weighted by how many did; where a corner has
/// none it is not extrapolated.
fn interpolate(grid: &PartsGrid, i: usize, j: usize) -> BlockParts {
    let s = grid.stride as f64;
    let axis = |p: usize, n: usize| -> (usize, usize, f64) {
        let f = (p as f64 + 0.5) / s - 0.5;
        if n < 2 {
            return (0, 0, 0.0);
        }
        let a0 = (f.floor().max(0.0) as usize).min(n - 2);
        (a0, a0 + 1, f - a0 as f64)
    };
    let (a0, a1, tx) = axis(i, grid.cols);
    let (b0, b1, ty) = axis(j, grid.rows);
    let corners = [
        (a0, b0, (1.0 - tx) * (1.0 - ty)),
        (a1, b0, tx * (1.0 - ty)),
        (a0, b1, (1.0 - tx) * ty),
        (a1, b1, tx * ty),
    ];
    let block = |a: usize, b: usize| &grid.blocks[b * grid.cols + a];
    let mut out = BlockParts::default();
    for &(a, b, wgt) in &corners {
        let c = block(a, b);
        out.water += wgt * c.water;
        out.blur += wgt * c.blur;
        out.coverage += wgt * c.coverage;
        // errors: interpolated, never extrapolated below a corner's own
        out.water_se += wgt.abs() * c.water_se;
        out.blur_se += wgt.abs() * c.blur_se;
    }
    let covered = corners.iter().all(|&(a, b, _)| block(a, b).coverage > 0.0);
    let (mut sum, mut se, mut wsum) = (0.0, 0.0, 0.0);
    for &(a, b, wgt) in &corners {
        let c = block(a, b);
        let wgt = if covered {
            wgt
        } else {
            wgt.clamp(0.0, 1.0) * c.coverage
        };
        sum += wgt * c.surface;
        se += wgt.abs() * c.surface_se;
        wsum += wgt;
    }
    if wsum.abs() > 1e-12 {
        out.surface = sum / wsum;
        out.surface_se = se / wsum.abs();
    }
    out
}

#[cfg(test)]
mod tests;
