//! The multiply-scattered light of a view split by where it went, traced
//! on a coarse grid of pixel blocks: the parts the multiple-scattering
//! image model ([`crate::render::multiple`]) is made of.
//!
//! Each path's light is split three ways ([`RadianceSample`]): light that
//! never met a surface (`water`), light leaving the surface point the
//! camera ray meets first (`surface_first`), and light of other surface
//! points scattered into the ray (`blurred`). Of each, the single-scatter
//! part is dropped where the image-formation model has it exactly (the
//! water's `B` and the surface's `D`), and the surface part is carried
//! back to the surface point (divided by the ray's attenuation `exp(-beta
//! t)`), where it varies slowly even across depth edges.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::geometry::{Albedo, Bvh, Camera, SpotLight};
use crate::math::Vec3;
use crate::optics::Medium;

use super::integrator::{FirstChoices, RadianceSample, Recorder, Tracer};
use super::passes::PassStats;
use super::{PathTraceError, PathTraceSettings};

/// The traced parts of one block of `stride x stride` fine pixels: means
/// over its samples, with standard errors from the spread of the passes.
/// Radiances in the light's `c0` units (e- when `c0` is).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BlockParts {
    /// Water light of order two or more (no surface met).
    pub water: f64,
    pub water_se: f64,
    /// Radiance leaving the first surface point of order two or more (its
    /// irradiance through the water: the model's `A` and all later
    /// orders), at the surface (before the ray's attenuation), per unit
    /// albedo of the trace; mean over the samples that met a surface.
    pub surface: f64,
    pub surface_se: f64,
    /// Light of other surface points scattered into the ray, per unit
    /// albedo of the trace.
    pub blur: f64,
    pub blur_se: f64,
    /// Fraction of the block's samples whose ray met a surface first.
    pub coverage: f64,
}

/// Where a block's blurred light comes from: `(block, fraction)` pairs, the
/// block that the source surface point projects into (row-major index) and
/// its share of the block's blurred light; the index `cols * rows` stands
/// for surface outside the image (or behind the camera). Shares sum to 1
/// (an empty list: no blurred light was traced).
pub type BlurSources = Vec<(u32, f32)>;

/// Collects the blurred contributions of a block's paths by the block
/// their source point projects into.
struct BlurRecorder<'a> {
    camera: &'a Camera,
    stride: f64,
    cols: usize,
    rows: usize,
    sums: Vec<f64>,
}

impl Recorder for BlurRecorder<'_> {
    const ACTIVE: bool = false;
    const PARTS: bool = true;
    fn record(&mut self, _: f64, _: f64, _: &[f64], _: &[f64]) {}
    fn blurred(&mut self, value: f64, source: Vec3) {
        let outside = self.cols * self.rows;
        let bin = self
            .camera
            .project(source)
            .map(|(u, v)| {
                (
                    ((u + 0.5) / self.stride).floor(),
                    ((v + 0.5) / self.stride).floor(),
                )
            })
            .filter(|&(a, b)| a >= 0.0 && b >= 0.0 && a < self.cols as f64 && b < self.rows as f64)
            .map_or(outside, |(a, b)| b as usize * self.cols + a as usize);
        self.sums[bin] += value;
    }
}

impl BlurRecorder<'_> {
    fn sources(&self) -> BlurSources {
        let total: f64 = self.sums.iter().sum();
        if !(total > 0.0 && total.is_finite()) {
            return Vec::new();
        }
        self.sums
            .iter()
            .enumerate()
            .filter(|(_, &v)| v != 0.0)
            .map(|(k, &v)| (k as u32, (v / total) as f32))
            .collect()
    }
}

/// The traced parts of a view on its block grid, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct PartsGrid {
    /// Fine pixels per block side.
    pub stride: usize,
    /// Blocks per row and per column.
    pub cols: usize,
    pub rows: usize,
    pub blocks: Vec<BlockParts>,
    /// Per block, where its blurred light comes from.
    pub blur_sources: Vec<BlurSources>,
    /// Straight segments traced (a cost measure).
    pub segments: u64,
}

/// Pass sums of one block.
#[derive(Default)]
struct PassSums {
    water: f64,
    surface: f64,
    surface_n: usize,
    blur: f64,
}

/// Trace the parts of every `stride x stride` block of `camera`'s image
/// (blocks at the right and bottom edges may be partial), `settings.spp`
/// paths per block from image points uniform over the block, in
/// `settings.passes` passes, over the mesh of `bvh` in `medium` with a
/// uniform albedo `reference_albedo` (the surface and blur parts are per
/// unit albedo around it: light that meets the surface twice is counted at
/// this albedo for the second point).
// long: the parts tracer's pass over blocks and passes sharing one recorder and the per-block sums; a split waits for an A/B in benches/render.rs (multiple_model) on an idle machine
pub fn trace_parts(
    bvh: &Bvh,
    medium: Medium,
    camera: &Camera,
    light: &SpotLight,
    stride: usize,
    reference_albedo: f64,
    settings: &PathTraceSettings,
) -> Result<PartsGrid, PathTraceError> {
    settings.validate()?;
    let scene_err = |what, message| PathTraceError::Scene { what, message };
    camera
        .intrinsics
        .validate()
        .map_err(|m| scene_err("camera", m))?;
    light.validate().map_err(|m| scene_err("light", m))?;
    medium.validate().map_err(|m| scene_err("medium", m))?;
    if stride == 0 {
        return Err(PathTraceError::Setting {
            field: "stride",
            message: "must be at least 1 pixel".into(),
        });
    }
    if !(reference_albedo.is_finite() && reference_albedo > 0.0 && reference_albedo <= 1.0) {
        return Err(PathTraceError::Setting {
            field: "reference_albedo",
            message: format!("must be in (0, 1], got {reference_albedo}"),
        });
    }
    let (w, h) = (
        camera.intrinsics.width as usize,
        camera.intrinsics.height as usize,
    );
    let (cols, rows) = (w.div_ceil(stride), h.div_ceil(stride));
    let albedo = Albedo::Uniform(reference_albedo);
    let tracer = Tracer::new(bvh, &albedo, medium, light, settings);
    let beta = medium.beta_per_m;
    let origin = camera.position();
    let base = ChaCha8Rng::seed_from_u64(settings.seed);
    let per_pass = settings.spp / settings.passes;
    let block = |index: usize| -> (BlockParts, BlurSources, u64) {
        let (a, b) = (index % cols, index / cols);
        let (x0, y0) = ((a * stride) as f64 - 0.5, (b * stride) as f64 - 0.5);
        let (bw, bh) = (
            (stride.min(w - a * stride)) as f64,
            (stride.min(h - b * stride)) as f64,
        );
        let mut rng = base.clone();
        rng.set_stream(index as u64);
        rng.set_word_pos(0);
        let (mut water, mut surface, mut blur) = (
            PassStats::default(),
            PassStats::default(),
            PassStats::default(),
        );
        let (mut hits, mut segments) = (0usize, 0u64);
        let mut rec = BlurRecorder {
            camera,
            stride: stride as f64,
            cols,
            rows,
            sums: vec![0.0; cols * rows + 1],
        };
        for _ in 0..settings.passes {
            let mut s = PassSums::default();
            for _ in 0..per_pass {
                let (u, v) = (x0 + bw * rng.gen::<f64>(), y0 + bh * rng.gen::<f64>());
                let Some(dir) = camera.ray_dir(u, v) else {
                    continue;
                };
                let first = FirstChoices::random(&mut rng);
                let r: RadianceSample =
                    tracer.radiance_recorded(origin, dir, first, &mut rng, &mut rec);
                segments += r.segments as u64;
                s.water += r.water - (r.single - r.single_surface);
                s.blur += r.blurred();
                if r.first_hit_m.is_finite() {
                    s.surface +=
                        (r.surface_first - r.single_surface) * (beta * r.first_hit_m).exp();
                    s.surface_n += 1;
                }
            }
            let n = per_pass as f64;
            water.push(s.water / n);
            blur.push(s.blur / n / reference_albedo);
            if s.surface_n > 0 {
                surface.push(s.surface / s.surface_n as f64 / reference_albedo);
            }
            hits += s.surface_n;
        }
        let se = |p: &PassStats| if p.count() >= 2.0 { p.std_error() } else { 0.0 };
        (
            BlockParts {
                water: water.mean,
                water_se: se(&water),
                surface: surface.mean,
                surface_se: se(&surface),
                blur: blur.mean,
                blur_se: se(&blur),
                coverage: hits as f64 / (per_pass * settings.passes) as f64,
            },
            rec.sources(),
            segments,
        )
    };
    let out: Vec<(BlockParts, BlurSources, u64)> =
        (0..cols * rows).into_par_iter().map(block).collect();
    let mut grid = PartsGrid {
        stride,
        cols,
        rows,
        segments: out.iter().map(|o| o.2).sum(),
        blocks: Vec::with_capacity(out.len()),
        blur_sources: Vec::with_capacity(out.len()),
    };
    for (b, s, _) in out {
        grid.blocks.push(b);
        grid.blur_sources.push(s);
    }
    Ok(grid)
}
