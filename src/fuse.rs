//! The fusion of recorded frames over a mesh, one code path for the scan
//! (`nbuv scan`, `nbuv fuse RUN`) and for frames from disk (`nbuv fuse
//! --frames`): per view the model's E and B are rendered for the view's
//! camera and light, the frame is descattered (saturated pixels, and with
//! [`PixelMask::AmbientOnly`] the pixels lit by the ambient term alone, left
//! out), its per-face quality fused by maximum likelihood and its pixels
//! fused per texel; at the end, per strategy, the figures (U, entropy and,
//! against a known truth, the albedo RMSE, bias and z-scores) and the
//! outputs (textured mesh, PLY and per-face arrays, maps).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::Serialize;

use crate::estimate::atlas::{Atlas, AtlasError, FrameView, FusionError, TexelFusion};
use crate::estimate::{
    descatter, descatter_multiple, entropy_sum, total_uncertainty, DescatterOptions, Descattered,
    EstimateError, FaceFusion, MultipleDescatterOptions, ViewQuality,
};
use crate::geometry::{Camera, Mesh, SpotLight};
use crate::plan::model::ScatteringGains;
use crate::plan::ScanModel;
use crate::render::multiple::{multiple_view, GainSums, ImageModel};
use crate::render::pathtrace::PathTraceError;
use crate::render::{render, Frame, RenderSettings, Scene};
use crate::report::ReportError;

/// A pixel at or above this fraction of the full well is saturated.
pub const SATURATION_FRACTION: f64 = 0.98;

/// [`PixelMask::AmbientOnly`] leaves out pixels whose modelled direct
/// light D is below this fraction of the modelled surface light D + A.
pub const AMBIENT_ONLY_DIRECT_FRACTION: f64 = 0.05;

/// Which pixels, besides saturated and unlit ones, the fusion leaves out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub enum PixelMask {
    /// None.
    #[default]
    None,
    /// Pixels whose modelled signal is (almost) the ambient term A alone:
    /// outside the beam and in cast shadows, where an error of the model's
    /// A weighs most (D below [`AMBIENT_ONLY_DIRECT_FRACTION`] of D + A).
    AmbientOnly,
}

impl std::str::FromStr for PixelMask {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "none" => Ok(PixelMask::None),
            "ambient-only" => Ok(PixelMask::AmbientOnly),
            other => Err(format!(
                "unknown mask {other:?}: use \"none\" or \"ambient-only\""
            )),
        }
    }
}

impl PixelMask {
    /// The pixels to leave out of `frame`: `saturated` ones and, for
    /// [`PixelMask::AmbientOnly`], seen pixels whose direct light is below
    /// [`AMBIENT_ONLY_DIRECT_FRACTION`] of D + A.
    pub fn excluded(self, frame: &Frame, saturated: &[bool]) -> Vec<bool> {
        match self {
            PixelMask::None => saturated.to_vec(),
            PixelMask::AmbientOnly => saturated
                .iter()
                .zip(frame.direct.iter().zip(&frame.ambient))
                .zip(&frame.face_id)
                .map(|((&s, (&d, &a)), &f)| {
                    s || (f >= 0 && d < AMBIENT_ONLY_DIRECT_FRACTION * (d + a))
                })
                .collect(),
        }
    }
}

/// Why a view could not be fused.
#[derive(Debug, thiserror::Error)]
pub enum FuseError {
    /// The frame does not fit the camera.
    #[error("{frame}: {width} x {height} frame ({values} values, mask {mask}), the camera is {camera_width} x {camera_height}")]
    FrameSize {
        frame: String,
        width: usize,
        height: usize,
        values: usize,
        mask: usize,
        camera_width: u32,
        camera_height: u32,
    },
    #[error("{0}")]
    Estimate(#[from] EstimateError),
    /// The multiple-scattering model's trace of the view failed.
    #[error("{frame}: the multiple-scattering model: {source}")]
    Model {
        frame: String,
        #[source]
        source: PathTraceError,
    },
    #[error("{0}")]
    Fusion(#[from] FusionError),
    #[error("texture atlas: {0}")]
    Atlas(#[from] AtlasError),
    #[error(transparent)]
    Output(#[from] crate::io::OutputError),
    #[error(transparent)]
    Report(#[from] ReportError),
}

/// What the fusion of every view shares: the model (mesh, medium, sensor,
/// camera intrinsics, rho_bar, R_min), the texture atlas, the descattering
/// options, the renderer's settings, the pixel mask and the image model.
pub struct FuseSetup<'a> {
    pub model: ScanModel<'a>,
    pub atlas: Arc<Atlas>,
    pub descatter: DescatterOptions,
    pub render: RenderSettings,
    pub mask: PixelMask,
    /// The image model the frames are descattered with.
    pub image_model: ImageModel,
    /// The multiple model's relative error (from the medium's calibration),
    /// a term of every pixel's variance.
    pub model_rel_error: f64,
}

impl<'a> FuseSetup<'a> {
    /// The setup for `model`: its atlas at R_min, descattering at its
    /// rho_bar and read noise, with the single-scattering image model (see
    /// [`FuseSetup::with_image_model`]).
    pub fn new(
        model: ScanModel<'a>,
        render: RenderSettings,
        mask: PixelMask,
    ) -> Result<Self, AtlasError> {
        let atlas = Arc::new(Atlas::build(
            &model.surface.mesh,
            model.quality.r_min_px_per_m2,
        )?);
        let descatter = DescatterOptions::new(model.rho_bar, model.sensor.read_noise_e);
        Ok(FuseSetup {
            model,
            atlas,
            descatter,
            render,
            mask,
            image_model: ImageModel::Single,
            model_rel_error: 0.0,
        })
    }

    /// The same with frames descattered by `image_model`, whose image has
    /// the relative error `model_rel_error` (ignored by the single model,
    /// whose variance is the paper's: photon and read noise).
    pub fn with_image_model(mut self, image_model: ImageModel, model_rel_error: f64) -> Self {
        self.image_model = image_model;
        self.model_rel_error = model_rel_error;
        self
    }
}

/// One recorded view to fuse.
pub struct ViewFrame<'a> {
    /// Where the frame came from, for messages.
    pub name: &'a str,
    pub camera: Camera,
    /// The light with its intensity in this frame.
    pub light: SpotLight,
    pub width: usize,
    pub height: usize,
    /// Lit minus dark frame, e-, row-major.
    pub image_e: &'a [f32],
    pub saturated: &'a [bool],
    /// Captures averaged into the frame (divides the pixel variance).
    pub frames_averaged: usize,
    /// The view's descattered albedo and sigma go to `OUT/STEM_rho_hat.exr`
    /// and `OUT/STEM_sigma.exr` (NaN where masked).
    pub stem: &'a str,
}

/// The fusion of one strategy's views: per face and per texel, and what
/// the fused views said of the multiple-scattering model's light (for the
/// view predictor, [`Fusion::scattering`]).
pub struct Fusion {
    pub faces: FaceFusion,
    pub texels: TexelFusion,
    /// The multiple model's scattered light against the single model's, on
    /// the views fused so far.
    pub gain_sums: GainSums,
    /// The predictor's gains with no view fused yet, and its model error.
    base_scattering: ScatteringGains,
}

impl Fusion {
    /// Nothing fused yet.
    pub fn new(setup: &FuseSetup) -> Self {
        let base_scattering = match setup.image_model {
            ImageModel::Single => ScatteringGains::SINGLE,
            ImageModel::Multiple(_) => ScatteringGains {
                model_rel_error: setup.model_rel_error,
                max_model_sigma: MultipleDescatterOptions::new(setup.descatter).max_model_sigma,
                ..ScatteringGains::SINGLE
            },
        };
        Fusion {
            faces: FaceFusion::new(setup.model.lambda.clone()),
            texels: TexelFusion::new(setup.atlas.clone()),
            gain_sums: GainSums::default(),
            base_scattering,
        }
    }

    /// How the view predictor stands in for the image model: the single
    /// model as it is; the multiple one with the gains of the views fused
    /// so far (none before the first) and its model error.
    pub fn scattering(&self) -> ScatteringGains {
        if self.base_scattering == ScatteringGains::SINGLE {
            return ScatteringGains::SINGLE;
        }
        match self.gain_sums.gains() {
            Some((ambient, backscatter, blur)) => ScatteringGains {
                ambient,
                backscatter,
                blur,
                // the traced parts' noise is an error of the model's image
                // the descattering counts too
                model_rel_error: self
                    .base_scattering
                    .model_rel_error
                    .hypot(self.gain_sums.mc_rel_error()),
                ..self.base_scattering
            },
            None => self.base_scattering,
        }
    }

    /// Descatter `view` against the model rendered for its camera and
    /// light and fuse it; writes its `rho_hat` and `sigma` EXRs into `out`.
    pub fn add_view(
        &mut self,
        setup: &FuseSetup,
        view: &ViewFrame,
        out: &Path,
    ) -> Result<(), FuseError> {
        let model = &setup.model;
        let k = &model.intrinsics;
        let (w, h) = (view.width, view.height);
        if (w, h) != (k.width as usize, k.height as usize)
            || view.image_e.len() != w * h
            || view.saturated.len() != w * h
        {
            return Err(FuseError::FrameSize {
                frame: view.name.to_string(),
                width: w,
                height: h,
                values: view.image_e.len(),
                mask: view.saturated.len(),
                camera_width: k.width,
                camera_height: k.height,
            });
        }
        let scene = Scene {
            surface: model.surface,
            bvh: model.bvh,
            medium: model.medium,
        };
        let predicted = render(&scene, &view.camera, &view.light, &setup.render);
        let excluded = setup.mask.excluded(&predicted, view.saturated);
        let mut d = descatter_view(
            setup,
            &scene,
            view,
            &predicted,
            &excluded,
            &mut self.gain_sums,
        )?;
        if view.frames_averaged > 1 {
            let n = view.frames_averaged as f32;
            d.variance.iter_mut().for_each(|v| *v /= n);
        }
        write_view_maps(&out.join(view.stem), &d)?;
        let q = ViewQuality::from_frame(
            &predicted.face_id,
            &d,
            model.surface.mesh.areas_m2(),
            &model.quality,
        )?;
        self.faces.add_view(&q)?;
        self.texels.add_view(
            &view.camera,
            model.bvh,
            FrameView {
                width: w as u32,
                height: h as u32,
                rho_hat: &d.rho_hat,
                variance: &d.variance,
                valid: &d.valid,
            },
        )?;
        Ok(())
    }

    /// Write the strategy's outputs into `dir` as `NAME...`: texture maps,
    /// textured mesh, `NAME_faces.ply` and `NAME_faces.npy` (float64, one
    /// row per face: fused albedo, sigma).
    pub fn write_outputs(
        &self,
        dir: &Path,
        name: &str,
        mesh: &Mesh,
    ) -> Result<Vec<PathBuf>, FuseError> {
        let (rho, sigma) = (self.faces.rho_ml(), self.faces.sigma_ml());
        let mut files =
            crate::report::write_fusion_outputs(dir, name, mesh, &self.texels, &rho, &sigma)?;
        let table: Vec<f64> = rho.iter().zip(&sigma).flat_map(|(&r, &s)| [r, s]).collect();
        let npy = dir.join(format!("{name}_faces.npy"));
        crate::io::write_npy(&npy, 2, rho.len(), &table)?;
        files.push(npy);
        Ok(files)
    }
}

/// Descatter `view`'s frame with the setup's image model; `predicted` is
/// the single-scatter render of its camera and light, `excluded` the
/// pixels to leave out. The multiple model's view is added to `gains`.
fn descatter_view(
    setup: &FuseSetup,
    scene: &Scene,
    view: &ViewFrame,
    predicted: &Frame,
    excluded: &[bool],
    gains: &mut GainSums,
) -> Result<Descattered, FuseError> {
    match setup.image_model {
        ImageModel::Single => Ok(descatter(
            view.width,
            view.height,
            view.image_e,
            &predicted.backscatter,
            &predicted.signal,
            excluded,
            &setup.descatter,
        )?),
        ImageModel::Multiple(settings) => {
            // each view its own random streams: with one seed for all, the
            // model's Monte Carlo errors would repeat from view to view and
            // not average out in the fusion
            let settings = crate::render::multiple::MultipleSettings {
                seed: settings.seed ^ u64::from(crc32fast::hash(view.stem.as_bytes())) << 16,
                ..settings
            };
            let model = multiple_view(scene, &view.camera, &view.light, predicted, &settings)
                .map_err(|source| FuseError::Model {
                    frame: view.name.to_string(),
                    source,
                })?;
            let opts = MultipleDescatterOptions {
                model_rel_error: setup.model_rel_error,
                ..MultipleDescatterOptions::new(setup.descatter)
            };
            gains.add(predicted, &model, setup.model.rho_bar);
            Ok(descatter_multiple(view.image_e, &model, excluded, &opts)?)
        }
    }
}

/// A descattered view's `STEM_rho_hat.exr` and `STEM_sigma.exr` (NaN
/// where masked).
fn write_view_maps(stem: &Path, d: &crate::estimate::Descattered) -> Result<(), FuseError> {
    let masked = |x: &[f32], f: fn(f32) -> f32| -> Vec<f32> {
        x.iter()
            .zip(&d.valid)
            .map(|(&v, &ok)| if ok { f(v) } else { f32::NAN })
            .collect()
    };
    let with = |suffix: &str| {
        let mut p = stem.as_os_str().to_owned();
        p.push(suffix);
        PathBuf::from(p)
    };
    crate::io::exr::write_exr_f32(
        with("_rho_hat.exr"),
        d.width,
        d.height,
        &masked(&d.rho_hat, |v| v),
    )?;
    crate::io::exr::write_exr_f32(
        with("_sigma.exr"),
        d.width,
        d.height,
        &masked(&d.variance, f32::sqrt),
    )?;
    Ok(())
}

/// The faces some strategy saw: more information than the prior.
pub fn scanned_faces(fusions: &[&FaceFusion]) -> Vec<bool> {
    let n = fusions.first().map_or(0, |f| f.lambda.len());
    let prior = crate::estimate::Q_PRIOR;
    (0..n)
        .map(|k| fusions.iter().any(|f| f.q_ml()[k] > prior * (1.0 + 1e-12)))
        .collect()
}

/// The result of one strategy, as `summary.json` holds it.
#[derive(Debug, Clone, Serialize)]
pub struct StrategySummary {
    /// U = sum lambda_k sigma_k over the scanned faces.
    pub total_uncertainty: f64,
    /// Entropy sum over the scanned faces, nats.
    pub entropy: f64,
    /// lambda-weighted RMSE of the per-face albedo against the truth over
    /// the scanned faces (None without a truth).
    pub albedo_rmse: Option<f64>,
    /// lambda-weighted mean of fused minus true albedo (None without a
    /// truth).
    pub albedo_bias: Option<f64>,
    /// Mean and standard deviation over the scanned faces of z = (fused -
    /// true albedo) / sigma: 0 and 1 when the sigmas are honest (None
    /// without a truth).
    pub z_mean: Option<f64>,
    pub z_std: Option<f64>,
    /// The views (as journalled or as the manifest gives them).
    pub views: Vec<serde_json::Value>,
}

impl StrategySummary {
    /// The first figure of merit that is not finite, with its value: a
    /// figure computed from nonsense, never to be reported.
    pub fn non_finite(&self) -> Option<(&'static str, f64)> {
        [
            ("total_uncertainty", Some(self.total_uncertainty)),
            ("entropy", Some(self.entropy)),
            ("albedo_rmse", self.albedo_rmse),
            ("albedo_bias", self.albedo_bias),
            ("z_mean", self.z_mean),
            ("z_std", self.z_std),
        ]
        .into_iter()
        .find_map(|(name, v)| v.filter(|v| !v.is_finite()).map(|v| (name, v)))
    }

    /// The figures of `fusion` over the `scanned` faces, against `truth`
    /// (per-face albedo) if known.
    pub fn new(
        fusion: &FaceFusion,
        scanned: &[bool],
        truth: Option<&[f64]>,
        views: Vec<serde_json::Value>,
    ) -> Self {
        let pick = |v: &[f64]| -> Vec<f64> {
            v.iter()
                .zip(scanned)
                .map(|(x, &s)| if s { *x } else { 0.0 })
                .collect()
        };
        let lam = pick(&fusion.lambda);
        let (rho, sigma, q) = (fusion.rho_ml(), fusion.sigma_ml(), fusion.q_ml());
        let mut s = StrategySummary {
            total_uncertainty: total_uncertainty(&lam, &sigma),
            entropy: entropy_sum(&lam, &q),
            albedo_rmse: None,
            albedo_bias: None,
            z_mean: None,
            z_std: None,
            views,
        };
        let Some(truth) = truth else {
            return s;
        };
        let (mut se, mut bias, mut wsum) = (0.0, 0.0, 0.0);
        let mut z = Vec::new();
        for f in (0..lam.len()).filter(|&f| scanned[f]) {
            let e = rho[f] - truth[f];
            se += lam[f] * e * e;
            bias += lam[f] * e;
            wsum += lam[f];
            z.push(e / sigma[f]);
        }
        if wsum > 0.0 {
            let n = z.len() as f64;
            let mean = z.iter().sum::<f64>() / n;
            s.albedo_rmse = Some((se / wsum).sqrt());
            s.albedo_bias = Some(bias / wsum);
            s.z_mean = Some(mean);
            s.z_std = Some((z.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt());
        }
        s
    }
}

#[cfg(test)]
mod tests;
