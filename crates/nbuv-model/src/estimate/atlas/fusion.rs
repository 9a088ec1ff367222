//! Per-texel maximum-likelihood fusion of descattered frames over a
//! texture atlas (paper, appendix A; DESIGN.md section 3).
//!
//! Every texel `t` accumulates, over all views and all pixels that inform
//! it, `W_t = sum 1/sigma^2` and `S_t = sum rho_hat/sigma^2`. With a
//! Gaussian prior of mean `prior_mean` (default 0.5) and information
//! `q_prior` (default 12: albedo uniform on [0, 1] has variance 1/12):
//!
//! - fused information `Q_t = q_prior + W_t`, fused sigma `1/sqrt(Q_t)`;
//! - fused albedo (posterior mean) `(q_prior prior_mean + S_t) / Q_t`
//!   ([`TexelFusion::albedo`]); the maximum-likelihood value `S_t / W_t`
//!   without the prior's pull is [`TexelFusion::albedo_ml`];
//! - a texel no pixel ever informed keeps the prior (mean 0.5, sigma
//!   1/sqrt(12)) and is marked unseen ([`TexelFusion::seen`]).
//!
//! Which pixels inform a texel in one view (both directions, so that
//! resolution is handled as the per-face spatial-averaging rule says):
//!
//! 1. **pixels to texels**: each valid pixel's primary ray is followed to
//!    the face it sees and the barycentric point it hits; that point's
//!    texel (a gutter texel stands for its source) receives the pixel with
//!    weight `1/sigma^2`. A texel covering several pixels therefore averages
//!    them by inverse variance, its variance in the view dropping to
//!    `sigma^2 / n` (the paper's `sigma^2 / gamma` for gamma >= 1), and no
//!    pixel is counted twice.
//! 2. **texels to pixels**: a texel that no pixel of the view landed in
//!    (the view samples it more coarsely than the atlas, gamma < 1) is
//!    informed by the pixel it projects into, if its centre is visible from
//!    the camera (an exact BVH ray to it) and that pixel sees the same
//!    surface: of the 5 x 5 pixels around the projection the nearest one
//!    that sees a face of the texel's chart within two pixel footprints
//!    of the texel's point, else the nearest pixel if its surface point
//!    lies that close. So a
//!    pixel covering several texels informs each with its own variance (the
//!    marginal noise of each texel is right; their correlation is not
//!    kept).
//!
//! Splatting texels alone (2 for every texel) would ignore the extra pixels
//! where the view is finer than the atlas; pixels alone (1) would leave
//! holes where it is coarser. The paper's penalty for coarse views,
//! `sigma^2 exp(eta (1/gamma_k - 1))` for faces with `gamma_k = |T_k| /
//! (A_k R_min) < 1`, is a planning preference that makes the per-texel sigma
//! no longer the noise sigma; it is off by default and applied with
//! [`FusionOptions::undersampling_eta`] > 0 (the paper uses 10).

use std::sync::Arc;

use rayon::prelude::*;

use super::layout::Atlas;
use crate::geometry::{Bvh, Camera, Ray};
use crate::math::Vec3;
use crate::render::PrimaryVisibility;

/// One descattered frame as the fusion reads it: per pixel, row-major,
/// `width * height` entries each. `variance` is sigma^2 of `rho_hat`.
/// (`estimate::descatter`'s `Descattered` has exactly these fields.)
#[derive(Debug, Clone, Copy)]
pub struct FrameView<'a> {
    pub width: u32,
    pub height: u32,
    pub rho_hat: &'a [f32],
    pub variance: &'a [f32],
    pub valid: &'a [bool],
}

/// How the fusion weighs its inputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusionOptions {
    /// Prior information on every texel, 1/sigma_prior^2. Default 12
    /// (albedo uniform on [0, 1]).
    pub q_prior: f64,
    /// Prior mean albedo. Default 0.5.
    pub prior_mean: f64,
    /// The paper's coarse-view penalty constant eta (0 = off, the default;
    /// the paper uses 10). See the module docs.
    pub undersampling_eta: f64,
    /// Let texels that no pixel of a view landed in take the pixel they
    /// project into (step 2 of the module docs). Default true.
    pub inform_unsampled_texels: bool,
}

impl Default for FusionOptions {
    fn default() -> Self {
        FusionOptions {
            q_prior: 12.0,
            prior_mean: 0.5,
            undersampling_eta: 0.0,
            inform_unsampled_texels: true,
        }
    }
}

/// Why a view could not be fused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FusionError {
    #[error("texel fusion: {what} has {len} entries, a {width} x {height} frame needs {expected}")]
    FrameSize {
        what: &'static str,
        len: usize,
        width: u32,
        height: u32,
        expected: usize,
    },
    #[error(
        "texel fusion: the frame is {frame_width} x {frame_height} pixels but the camera's \
         intrinsics are {camera_width} x {camera_height}"
    )]
    CameraMismatch {
        frame_width: u32,
        frame_height: u32,
        camera_width: u32,
        camera_height: u32,
    },
    #[error(
        "texel fusion: the atlas was built for another mesh ({atlas_faces} faces; this one has \
         {mesh_faces})"
    )]
    MeshMismatch {
        atlas_faces: usize,
        mesh_faces: usize,
    },
    #[error("texel fusion: option {field}: {message}")]
    InvalidOption {
        field: &'static str,
        message: String,
    },
}

/// What one view contributed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ViewStats {
    /// Valid pixels that saw the mesh and went into a texel.
    pub pixels_used: usize,
    /// Texels that received at least one of those pixels.
    pub texels_from_pixels: usize,
    /// Texels no pixel landed in, informed by the pixel they project into.
    pub texels_from_nearest_pixel: usize,
}

/// Per-texel inverse-variance fusion over an [`Atlas`]. See the module docs.
#[derive(Debug, Clone)]
pub struct TexelFusion {
    atlas: Arc<Atlas>,
    options: FusionOptions,
    sum_w: Vec<f64>,
    sum_wr: Vec<f64>,
    views: Vec<u32>,
    view_count: usize,
}

/// Barycentric coordinates (b1, b2) of `p` in the 3D triangle `t` (p is
/// assumed to lie in its plane).
fn barycentric3(t: &[Vec3; 3], p: Vec3) -> (f64, f64) {
    let e1 = t[1] - t[0];
    let e2 = t[2] - t[0];
    let d = p - t[0];
    let (d00, d01, d11) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
    let (d20, d21) = (d.dot(e1), d.dot(e2));
    let denom = d00 * d11 - d01 * d01;
    (
        (d11 * d20 - d01 * d21) / denom,
        (d00 * d21 - d01 * d20) / denom,
    )
}

impl TexelFusion {
    /// An empty fusion (every texel at the prior) with default options.
    pub fn new(atlas: Arc<Atlas>) -> Self {
        Self::with_options(atlas, FusionOptions::default()).expect("the default options are valid")
    }

    /// An empty fusion with the given options.
    pub fn with_options(atlas: Arc<Atlas>, options: FusionOptions) -> Result<Self, FusionError> {
        let bad = |field, message: String| Err(FusionError::InvalidOption { field, message });
        if !(options.q_prior.is_finite() && options.q_prior > 0.0) {
            return bad(
                "q_prior",
                format!("must be positive and finite, got {}", options.q_prior),
            );
        }
        if !options.prior_mean.is_finite() {
            return bad(
                "prior_mean",
                format!("must be finite, got {}", options.prior_mean),
            );
        }
        if !(options.undersampling_eta.is_finite() && options.undersampling_eta >= 0.0) {
            return bad(
                "undersampling_eta",
                format!(
                    "must be non-negative and finite, got {}",
                    options.undersampling_eta
                ),
            );
        }
        let n = atlas.texel_count();
        Ok(TexelFusion {
            atlas,
            options,
            sum_w: vec![0.0; n],
            sum_wr: vec![0.0; n],
            views: vec![0; n],
            view_count: 0,
        })
    }

    /// The atlas.
    pub fn atlas(&self) -> &Atlas {
        &self.atlas
    }
    /// The options.
    pub fn options(&self) -> &FusionOptions {
        &self.options
    }
    /// Views fused so far.
    pub fn view_count(&self) -> usize {
        self.view_count
    }
    /// Prior sigma, `1/sqrt(q_prior)`.
    pub fn sigma_prior(&self) -> f64 {
        1.0 / self.options.q_prior.sqrt()
    }

    /// Fuse one view: the camera it was taken with, the BVH of the atlas's
    /// mesh, and the descattered frame. Computes the primary visibility.
    pub fn add_view(
        &mut self,
        camera: &Camera,
        bvh: &Bvh,
        frame: FrameView<'_>,
    ) -> Result<ViewStats, FusionError> {
        self.check(camera, bvh, &frame)?;
        let primary = PrimaryVisibility::compute(camera, bvh);
        self.add_view_with_primary(camera, bvh, &primary, frame)
    }

    fn check(&self, camera: &Camera, bvh: &Bvh, frame: &FrameView<'_>) -> Result<(), FusionError> {
        let k = &camera.intrinsics;
        if (k.width, k.height) != (frame.width, frame.height) {
            return Err(FusionError::CameraMismatch {
                frame_width: frame.width,
                frame_height: frame.height,
                camera_width: k.width,
                camera_height: k.height,
            });
        }
        let expected = frame.width as usize * frame.height as usize;
        for (what, len) in [
            ("rho_hat", frame.rho_hat.len()),
            ("variance", frame.variance.len()),
            ("valid", frame.valid.len()),
        ] {
            if len != expected {
                return Err(FusionError::FrameSize {
                    what,
                    len,
                    width: frame.width,
                    height: frame.height,
                    expected,
                });
            }
        }
        let mesh = bvh.mesh();
        // same face count and, on a sample of faces, the same corners
        let step = (mesh.face_count() / 64).max(1);
        let same = mesh.face_count() == self.atlas.face_count()
            && (0..mesh.face_count())
                .step_by(step)
                .all(|f| mesh.triangle(f) == self.atlas.triangle(f));
        if !same {
            return Err(FusionError::MeshMismatch {
                atlas_faces: self.atlas.face_count(),
                mesh_faces: mesh.face_count(),
            });
        }
        Ok(())
    }

    // long: the fusion's per-view pass over pixels then unsampled texels, sharing the usable-pixel and penalty closures; on the scan path, a split waits for an A/B on an idle machine
    /// [`TexelFusion::add_view`] with the view's primary visibility already
    /// computed (planners compute it once per camera position).
    pub fn add_view_with_primary(
        &mut self,
        camera: &Camera,
        bvh: &Bvh,
        primary: &PrimaryVisibility,
        frame: FrameView<'_>,
    ) -> Result<ViewStats, FusionError> {
        self.check(camera, bvh, &frame)?;
        let expected = frame.width as usize * frame.height as usize;
        if primary.hits.len() != expected {
            return Err(FusionError::FrameSize {
                what: "the primary visibility",
                len: primary.hits.len(),
                width: frame.width,
                height: frame.height,
                expected,
            });
        }
        let atlas_arc = Arc::clone(&self.atlas);
        let atlas: &Atlas = &atlas_arc;
        let mesh = bvh.mesh();
        let nf = mesh.face_count();
        let usable = |p: usize| -> Option<(u32, f64, f64)> {
            let hit = primary.hits[p].as_ref()?;
            let (r, v) = (frame.rho_hat[p] as f64, frame.variance[p] as f64);
            (frame.valid[p] && r.is_finite() && v.is_finite() && v > 0.0)
                .then_some((hit.face, r, v))
        };
        // pixels per face, for the coarse-view penalty
        let eta = self.options.undersampling_eta;
        let penalty: Vec<f64> = if eta > 0.0 {
            let mut count = vec![0usize; nf];
            for p in 0..expected {
                if let Some((f, _, _)) = usable(p) {
                    count[f as usize] += 1;
                }
            }
            (0..nf)
                .map(|f| {
                    let lambda = mesh.areas_m2()[f] * atlas.texels_per_m2();
                    let gamma = count[f] as f64 / lambda;
                    if gamma >= 1.0 {
                        1.0
                    } else if gamma > 0.0 {
                        (eta * (1.0 / gamma - 1.0)).exp()
                    } else {
                        f64::INFINITY
                    }
                })
                .collect()
        } else {
            Vec::new()
        };
        let pen = |f: u32| penalty.get(f as usize).copied().unwrap_or(1.0);

        // 1. pixels to texels
        let mut landed = vec![false; atlas.texel_count()];
        let mut stats = ViewStats::default();
        for p in 0..expected {
            let Some((f, r, v)) = usable(p) else {
                continue;
            };
            let var = v * pen(f);
            if !var.is_finite() {
                continue;
            }
            let hit = primary.hits[p].as_ref().expect("usable pixels have a hit");
            let (b1, b2) = barycentric3(&mesh.triangle(f as usize), hit.point);
            let t = atlas.texel_at(f as usize, b1, b2) as usize;
            self.sum_w[t] += 1.0 / var;
            self.sum_wr[t] += r / var;
            stats.pixels_used += 1;
            if !landed[t] {
                landed[t] = true;
                self.views[t] += 1;
                stats.texels_from_pixels += 1;
            }
        }

        // 2. texels no pixel landed in, from the pixel they project into
        if self.options.inform_unsampled_texels {
            let k = &camera.intrinsics;
            let (w, h) = (k.width as i64, k.height as i64);
            let origin = camera.position();
            let focal = k.fx.min(k.fy);
            let candidates: Vec<usize> = (0..nf)
                .filter(|&f| {
                    let t = mesh.triangle(f);
                    let local = t.map(|p| camera.pose.to_local(p));
                    if local.iter().all(|q| q.z <= 0.0) {
                        return false;
                    }
                    if local.iter().any(|q| q.z <= 0.0) {
                        return true;
                    }
                    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
                    for q in &local {
                        let (u, v) = k.normalized_to_pixel(q.x / q.z, q.y / q.z);
                        lo = [lo[0].min(u), lo[1].min(v)];
                        hi = [hi[0].max(u), hi[1].max(v)];
                    }
                    hi[0] >= -2.0
                        && hi[1] >= -2.0
                        && lo[0] <= w as f64 + 1.0
                        && lo[1] <= h as f64 + 1.0
                })
                .collect();
            let landed_ref = &landed;
            let found: Vec<(u32, f64, f64)> = candidates
                .par_iter()
                .flat_map_iter(|&f| {
                    let chart = atlas.face_chart(f);
                    let normal = mesh.normals()[f];
                    atlas.face_texels(f).iter().filter_map(move |&t| {
                        if landed_ref[t as usize] {
                            return None;
                        }
                        let (_, x) = atlas.texel_point(t as usize)?;
                        let (u, v) = camera.project(x)?;
                        let (i, j) = (u.round() as i64, v.round() as i64);
                        if i < 0 || j < 0 || i >= w || j >= h {
                            return None;
                        }
                        // visible: nothing nearer than the texel's point on
                        // the ray to it, other than its own face
                        let to = x - origin;
                        let d = to.norm();
                        let dir = to / d;
                        if let Some(hit) = bvh.cast(&Ray::new(origin, dir), d * (1.0 + 1e-9)) {
                            if hit.face as usize != f && hit.t < d * (1.0 - 1e-6) - 1e-9 {
                                return None;
                            }
                        }
                        // the nearest of the 5 x 5 pixels that sees this
                        // chart near the texel's point
                        let cos = normal.dot(dir).abs().max(0.25);
                        let tol = 2.0 * d / focal / cos + atlas.texel_size_m();
                        let near = |p: usize| {
                            primary.hits[p]
                                .as_ref()
                                .is_some_and(|hit| (hit.point - x).norm() <= tol)
                        };
                        let mut best: Option<(f64, usize)> = None;
                        for dj in -2..=2 {
                            for di in -2..=2 {
                                let (pi, pj) = (i + di, j + dj);
                                if pi < 0 || pj < 0 || pi >= w || pj >= h {
                                    continue;
                                }
                                let p = (pj * w + pi) as usize;
                                let Some((pf, _, _)) = usable(p) else {
                                    continue;
                                };
                                if atlas.face_chart(pf as usize) != chart || !near(p) {
                                    continue;
                                }
                                let d2 = (pi as f64 - u).powi(2) + (pj as f64 - v).powi(2);
                                if best.is_none_or(|b| d2 < b.0) {
                                    best = Some((d2, p));
                                }
                            }
                        }
                        let p = match best {
                            Some((_, p)) => p,
                            None => {
                                // another surface: only if it is right there
                                let p = (j * w + i) as usize;
                                usable(p)?;
                                if !near(p) {
                                    return None;
                                }
                                p
                            }
                        };
                        let (pf, r, v) = usable(p)?;
                        let var = v * pen(pf);
                        var.is_finite().then_some((t, 1.0 / var, r / var))
                    })
                })
                .collect();
            for (t, wgt, wr) in found {
                let t = t as usize;
                self.sum_w[t] += wgt;
                self.sum_wr[t] += wr;
                self.views[t] += 1;
                stats.texels_from_nearest_pixel += 1;
            }
        }
        self.view_count += 1;
        Ok(stats)
    }

    /// Raw sums of owned texel `t`: (`sum 1/sigma^2`, `sum rho_hat/sigma^2`)
    /// over everything fused (no prior).
    pub fn texel_sums(&self, t: usize) -> (f64, f64) {
        (self.sum_w[t], self.sum_wr[t])
    }

    fn image<T: Copy>(&self, background: T, f: impl Fn(usize) -> T) -> Vec<T> {
        (0..self.atlas.texel_count())
            .map(|t| match self.atlas.source(t) {
                Some(s) => f(s as usize),
                None => background,
            })
            .collect()
    }

    /// Fused information `Q = q_prior + sum 1/sigma^2` per texel of the
    /// atlas image (gutters show their source; outside charts: `q_prior`).
    pub fn information(&self) -> Vec<f64> {
        let q = self.options.q_prior;
        self.image(q, |s| q + self.sum_w[s])
    }

    /// Fused albedo per texel of the atlas image: the posterior mean
    /// `(q_prior prior_mean + sum rho/sigma^2) / Q` (unseen texels: the
    /// prior mean; outside charts: 0).
    pub fn albedo(&self) -> Vec<f32> {
        let (q, m) = (self.options.q_prior, self.options.prior_mean);
        self.image(0.0, |s| {
            ((q * m + self.sum_wr[s]) / (q + self.sum_w[s])) as f32
        })
    }

    /// Maximum-likelihood albedo per texel, `sum rho/sigma^2 / sum
    /// 1/sigma^2` without the prior's pull (unseen texels: the prior mean;
    /// outside charts: 0).
    pub fn albedo_ml(&self) -> Vec<f32> {
        let m = self.options.prior_mean;
        self.image(0.0, |s| {
            if self.sum_w[s] > 0.0 {
                (self.sum_wr[s] / self.sum_w[s]) as f32
            } else {
                m as f32
            }
        })
    }

    /// Fused sigma `1/sqrt(Q)` per texel of the atlas image (unseen texels
    /// and texels outside charts: the prior sigma).
    pub fn sigma(&self) -> Vec<f32> {
        let q = self.options.q_prior;
        self.image(self.sigma_prior() as f32, |s| {
            (1.0 / (q + self.sum_w[s]).sqrt()) as f32
        })
    }

    /// Whether any pixel informed the texel (false outside charts).
    pub fn seen(&self) -> Vec<bool> {
        self.image(false, |s| self.sum_w[s] > 0.0)
    }

    /// Number of views that informed each texel (0 outside charts).
    pub fn view_counts(&self) -> Vec<u32> {
        self.image(0, |s| self.views[s])
    }
}
