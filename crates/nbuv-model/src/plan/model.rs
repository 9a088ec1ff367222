//! What the planner knows before it moves: the mesh, the medium, the
//! sensor, the camera's intrinsics, the light's cone and intensity, the
//! operating-point albedo and the desired resolution. A view is a camera
//! pose and a light state.

use crate::estimate::QualityParams;
use crate::geometry::{Bvh, Camera, Intrinsics, Pose, SpotLight, Surface};
use crate::math::Vec3;
use crate::optics::{Medium, Sensor};

/// One camera pose and one light state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// Camera centre, world metres.
    pub camera_position_m: Vec3,
    /// Unit optical axis (world).
    pub camera_forward: Vec3,
    /// World direction of the image top (made orthogonal to the axis; if
    /// parallel to it, world +y, then +x, is used).
    pub camera_up: Vec3,
    /// The light (position, aim, cone, intensity).
    pub light: SpotLight,
}

impl View {
    /// The camera pose: looking along `camera_forward`, image top toward
    /// `camera_up`.
    pub fn camera_pose(&self) -> Pose {
        Pose::looking(self.camera_position_m, self.camera_forward, self.camera_up)
    }

    /// The camera with intrinsics `k`.
    pub fn camera(&self, k: Intrinsics) -> Camera {
        Camera::new(k, self.camera_pose())
    }
}

/// The planner's model of the scan.
pub struct ScanModel<'a> {
    /// Mesh (and, for simulations, ground-truth albedo; the planner itself
    /// only uses the mesh).
    pub surface: &'a Surface,
    pub bvh: &'a Bvh,
    pub medium: Medium,
    pub sensor: Sensor,
    /// Camera intrinsics of the frames.
    pub intrinsics: Intrinsics,
    /// Operating-point albedo rho_bar.
    pub rho_bar: f64,
    /// R_min and eta.
    pub quality: QualityParams,
    /// lambda_k = A_k R_min per face.
    pub lambda: Vec<f64>,
    /// How the predictor's single-scatter terms stand in for the image
    /// model that descatters the frames ([`ScatteringGains::SINGLE`]: they
    /// are that model).
    pub scattering: ScatteringGains,
}

/// The multiple-scattering image model as the view predictor sees it: the
/// light that every order of scattering adds, as gains on the single
/// model's terms (on the surface's ambient irradiance A and the water's
/// backscatter B; the blur as a fraction of the signal E), and the
/// model's error, which limits what a pixel can tell: its variance gains
/// `(model_rel_error (rho_bar E + B))^2 / E^2`, and a pixel whose model
/// sigma exceeds `max_model_sigma` tells nothing (as the descattering masks
/// it). The gains are measured on the views already fused (see
/// `render::multiple::GainSums`): the multiply-scattered parts are smooth
/// and change little between lights of one camera stop, so the ratios of
/// the last views stand in for the candidates'.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScatteringGains {
    /// E_total's scattered part over the single model's A.
    pub ambient: f64,
    /// B_total over the single model's B.
    pub backscatter: f64,
    /// The blur (per unit albedo of the neighbourhood) over the single
    /// model's signal E.
    pub blur: f64,
    /// Relative error of the model's image.
    pub model_rel_error: f64,
    /// Albedo sigma of the model alone above which a pixel is masked.
    pub max_model_sigma: f64,
}

impl ScatteringGains {
    /// The single-scattering model: no gains, no model error.
    pub const SINGLE: ScatteringGains = ScatteringGains {
        ambient: 1.0,
        backscatter: 1.0,
        blur: 0.0,
        model_rel_error: 0.0,
        max_model_sigma: f64::INFINITY,
    };

    /// The signal per unit albedo, e-, from the single model's direct and
    /// ambient irradiance `d`, `a` and the camera path's `attenuation`.
    pub fn signal(&self, d: f64, a: f64, attenuation: f64) -> f64 {
        (d + self.ambient * a) * attenuation
    }

    /// The light that carries no information on the pixel's albedo, e-:
    /// the water's, from the single model's `b`, and the blur of the
    /// neighbourhood at `rho_bar` for signal `e` (see [`Self::signal`]).
    pub fn veil(&self, b: f64, rho_bar: f64, e: f64) -> f64 {
        if self.blur == 0.0 {
            self.backscatter * b
        } else {
            self.backscatter * b + self.blur * rho_bar * e
        }
    }

    /// The pixel variance of albedo at operating point `rho_bar` for signal
    /// `e` (e- per unit albedo) and water light `b` (e-) of this model (see
    /// [`Self::signal`], [`Self::veil`]), with read noise `rn` (e-),
    /// in two parts: the photon and read noise, which averages over a
    /// face's pixels, and the model's error, which does not (as the fusion
    /// counts them, [`crate::estimate::ViewQuality`]). `None` where the
    /// model cannot tell the albedo (no signal, or the model's own sigma
    /// above its bound).
    pub fn pixel_variance(&self, rho_bar: f64, rn: f64, e: f64, b: f64) -> Option<(f64, f64)> {
        if e.is_nan() || e <= 1e-3 {
            return None;
        }
        let model = (self.model_rel_error * (rho_bar * e + b)).powi(2) / (e * e);
        if model.sqrt() > self.max_model_sigma {
            return None;
        }
        Some((
            crate::estimate::descatter::pixel_variance(rho_bar, rn, e, b),
            model,
        ))
    }
}

impl<'a> ScanModel<'a> {
    /// A model; lambda follows from the mesh and `quality`.
    pub fn new(
        surface: &'a Surface,
        bvh: &'a Bvh,
        medium: Medium,
        sensor: Sensor,
        intrinsics: Intrinsics,
        rho_bar: f64,
        quality: QualityParams,
    ) -> Self {
        let lambda = surface
            .mesh
            .areas_m2()
            .iter()
            .map(|&a| quality.lambda(a))
            .collect();
        ScanModel {
            surface,
            bvh,
            medium,
            sensor,
            intrinsics,
            rho_bar,
            quality,
            lambda,
            scattering: ScatteringGains::SINGLE,
        }
    }

    /// The same model seen through `scattering` (the view predictor's
    /// stand-in for the multiple-scattering model).
    pub fn with_scattering(&self, scattering: ScatteringGains) -> ScanModel<'a> {
        ScanModel {
            lambda: self.lambda.clone(),
            scattering,
            ..*self
        }
    }

    /// The model the unit tests use: beta 5 /m, g 0.6, the default sensor,
    /// rho_bar 0.5, R_min 1e4 px/m^2.
    #[cfg(test)]
    pub(crate) fn for_tests(surface: &'a Surface, bvh: &'a Bvh, intrinsics: Intrinsics) -> Self {
        ScanModel::new(
            surface,
            bvh,
            Medium::new(5.0, 0.6),
            Sensor::default(),
            intrinsics,
            0.5,
            QualityParams::new(1e4),
        )
    }

    /// Number of faces.
    pub fn faces(&self) -> usize {
        self.lambda.len()
    }
}

/// R_min for a camera with intrinsics `k` looking straight down from
/// `altitude_m` at a flat floor, times `fraction`: the nadir resolution is
/// `(fx / altitude) (fy / altitude)` px/m^2.
pub fn r_min_from_nadir(k: &Intrinsics, altitude_m: f64, fraction: f64) -> f64 {
    fraction * (k.fx / altitude_m) * (k.fy / altitude_m)
}
