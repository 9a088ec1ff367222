//! A path-traced frame: every pixel's samples from its own seeded stream,
//! split into independent passes whose spread gives the standard error;
//! rows in parallel (rayon), results independent of the thread count.

use std::time::Instant;

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::geometry::{Camera, SpotLight};
use crate::render::Scene;

use super::camera_rays::CameraRays;
use super::integrator::{FirstChoices, NoRecorder, Recorder, Tracer};
use super::{PathTraceError, PathTraceSettings};

/// A path-traced view. Images are row-major, `width` x `height`, row 0 at
/// the top, in the units of the image-formation model's `I` (radiance for
/// the light's `c0`; see [`super`]).
#[derive(Debug, Clone, PartialEq)]
pub struct PathTracedFrame {
    pub width: usize,
    pub height: usize,
    /// Every order of scattering: the mean over the passes.
    pub image: Vec<f64>,
    /// Standard error of `image`, per pixel (from the passes' spread).
    pub std_error: Vec<f64>,
    /// Exactly one scattering event (the model's `rho/pi D exp(-beta
    /// l_SC) + B`), from the same paths.
    pub single: Vec<f64>,
    /// Standard error of `single`.
    pub single_std_error: Vec<f64>,
    /// The settings it was rendered with.
    pub settings: PathTraceSettings,
    /// Straight segments traced over all samples (a cost measure).
    pub segments: u64,
    /// Wall-clock time of the render, s.
    pub seconds: f64,
}

/// Running mean and spread of the pass means of one pixel (Welford).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct PassStats {
    n: f64,
    pub(crate) mean: f64,
    m2: f64,
}

impl PassStats {
    #[inline]
    pub(crate) fn push(&mut self, x: f64) {
        self.n += 1.0;
        let delta = x - self.mean;
        self.mean += delta / self.n;
        self.m2 += delta * (x - self.mean);
    }
    /// Passes pushed.
    pub(crate) fn count(&self) -> f64 {
        self.n
    }
    /// Standard error of the mean of the passes.
    pub(crate) fn std_error(&self) -> f64 {
        (self.m2 / (self.n - 1.0) / self.n).max(0.0).sqrt()
    }
}

/// Latin hypercube stratification of a pass's first seven dimensions (the
/// image point in the pixel, the camera segment's equiangular samples, the
/// free flight to the first vertex and the direction drawn there):
/// each dimension's `n` strata, in an independent random order, get one
/// sample each. Every sample is still uniform, so each pass is unbiased,
/// and passes stay independent.
struct Strata {
    order: [Vec<u32>; 7],
}

impl Strata {
    fn new(n: usize) -> Self {
        let id: Vec<u32> = (0..n as u32).collect();
        Strata {
            order: std::array::from_fn(|_| id.clone()),
        }
    }
    fn shuffle(&mut self, rng: &mut impl Rng) {
        for o in &mut self.order {
            o.shuffle(rng);
        }
    }
    /// The `k`-th sample's coordinates in [0, 1).
    #[inline]
    fn point(&self, k: usize, rng: &mut impl Rng) -> [f64; 7] {
        let n = self.order[0].len() as f64;
        std::array::from_fn(|d| (self.order[d][k] as f64 + rng.gen::<f64>()) / n)
    }
}

/// The random stream of pixel `index` (0-based, row-major) for `seed`.
fn pixel_rng(base: &ChaCha8Rng, index: usize) -> ChaCha8Rng {
    let mut rng = base.clone();
    rng.set_stream(index as u64);
    rng.set_word_pos(0);
    rng
}

/// The samples of one pixel: pass statistics of its full and
/// single-scatter radiance, and the segments traced.
pub(crate) struct PixelSamples {
    pub full: PassStats,
    pub single: PassStats,
    pub segments: u64,
}

/// Trace the `settings.spp` paths of pixel `(i, j)` from random stream
/// `stream` of `base`, in `settings.passes` stratified passes, handing
/// every multiple-scatter contribution to `rec`.
pub(crate) fn trace_pixel<R: Recorder>(
    tracer: &Tracer,
    rays: &CameraRays,
    base: &ChaCha8Rng,
    (i, j): (usize, usize),
    stream: usize,
    settings: &PathTraceSettings,
    rec: &mut R,
) -> PixelSamples {
    let per_pass = settings.spp / settings.passes;
    let origin = rays.origin();
    let mut rng = pixel_rng(base, stream);
    let mut out = PixelSamples {
        full: PassStats::default(),
        single: PassStats::default(),
        segments: 0,
    };
    let mut strata = Strata::new(per_pass);
    for _ in 0..settings.passes {
        let (mut f, mut s) = (0.0, 0.0);
        strata.shuffle(&mut rng);
        for k in 0..per_pass {
            let [du, dv, eq, flight, pick, a, b] = strata.point(k, &mut rng);
            if let Some(dir) = rays.sample_at(i, j, (du, dv)) {
                let first = FirstChoices {
                    equiangular: eq,
                    flight,
                    direction: [pick, a, b],
                };
                rec.start_path();
                let r = tracer.radiance_recorded(origin, dir, first, &mut rng, rec);
                f += r.full;
                s += r.single;
                out.segments += r.segments as u64;
            }
        }
        out.full.push(f / per_pass as f64);
        out.single.push(s / per_pass as f64);
        rec.end_pass(per_pass);
    }
    out
}

/// Path trace one view of `scene` from `camera` with `light`.
///
/// Each pixel gets `settings.spp` paths in `settings.passes` passes; the
/// returned frame holds the mean image, its per-pixel standard error, and
/// the single-scatter part with its standard error.
pub fn render_full(
    scene: &Scene,
    camera: &Camera,
    light: &SpotLight,
    settings: &PathTraceSettings,
) -> Result<PathTracedFrame, PathTraceError> {
    settings.validate()?;
    let scene_err = |what, message| PathTraceError::Scene { what, message };
    camera
        .intrinsics
        .validate()
        .map_err(|m| scene_err("camera", m))?;
    light.validate().map_err(|m| scene_err("light", m))?;
    scene
        .medium
        .validate()
        .map_err(|m| scene_err("medium", m))?;
    let t0 = Instant::now();
    let (w, h) = (
        camera.intrinsics.width as usize,
        camera.intrinsics.height as usize,
    );
    let rays = CameraRays::new(camera, settings.filter);
    let tracer = Tracer::new(
        scene.bvh,
        &scene.surface.albedo,
        scene.medium,
        light,
        settings,
    );
    let base = ChaCha8Rng::seed_from_u64(settings.seed);
    let pixel = |index: usize| -> (PassStats, PassStats, u64) {
        let p = trace_pixel(
            &tracer,
            &rays,
            &base,
            (index % w, index / w),
            index,
            settings,
            &mut NoRecorder,
        );
        (p.full, p.single, p.segments)
    };
    let rows: Vec<Vec<(PassStats, PassStats, u64)>> = (0..h)
        .into_par_iter()
        .map(|j| (j * w..(j + 1) * w).map(pixel).collect())
        .collect();
    let n = w * h;
    let mut frame = PathTracedFrame {
        width: w,
        height: h,
        image: Vec::with_capacity(n),
        std_error: Vec::with_capacity(n),
        single: Vec::with_capacity(n),
        single_std_error: Vec::with_capacity(n),
        settings: *settings,
        segments: 0,
        seconds: 0.0,
    };
    for (full, single, segments) in rows.into_iter().flatten() {
        frame.image.push(full.mean);
        frame.std_error.push(full.std_error());
        frame.single.push(single.mean);
        frame.single_std_error.push(single.std_error());
        frame.segments += segments;
    }
    frame.seconds = t0.elapsed().as_secs_f64();
    Ok(frame)
}
