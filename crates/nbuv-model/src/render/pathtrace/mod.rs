//! Full physics: an unbiased volumetric Monte Carlo path tracer over the
//! same mesh, camera, spot light and medium as the image-formation model
//! ([`crate::render::render`]), counting **every** order of scattering
//! (water and surfaces, interreflection included). Slow but right: the
//! ground truth the single-scattering model is checked against, and what
//! the simulated rig renders with `[sim] physics = "full"`.
//!
//! # What it computes, and in which units
//!
//! A pixel records the radiance `L` arriving at the camera along its ray
//! (or, with [`PixelFilter::Box`], the mean radiance over the pixel's
//! square), for a point source whose radiant intensity inside the cone is
//! the light's [`SpotLight::c0`]. That is exactly the existing renderer's
//! scale: its pixel is
//!
//! `I = rho/pi (D + A) exp(-beta l_SC) + B`, with
//! `D = c0 cos / l^2 exp(-beta l)` and `B = int beta omega P c0 ... dr`,
//!
//! which is the radiance (Lambertian surface: `rho/pi` times irradiance;
//! water: the in-scattered path radiance) for an intensity `c0`, times one
//! camera constant `k` that `c0` already carries (`c0 = k I0`, e- per
//! W m^-2 sr^-1 times W/sr). So the path tracer multiplies nothing else:
//! with the same `c0` its image is in the same e- as `nbuv render`'s `I`,
//! pixel by pixel, and with `c0 = 1` (k = 1) it is radiance in
//! W m^-2 sr^-1 for a 1 W/sr source, the unit of the Mitsuba reference
//! frames (`../shared/ref/mitsuba-sheet`, see [`reference`]).
//!
//! The **single-scatter part** is the light that scattered exactly once:
//! off the surface the camera ray meets (the model's `rho/pi D exp(-beta
//! l_SC)`) or in the water along the camera ray (the model's `B`). The
//! model's ambient `A` is a second event (water, then surface) and belongs
//! to the multiple-scatter rest.
//!
//! # The estimator
//!
//! Every path starts at the camera. Along each straight segment (up to the
//! next surface, or unbounded):
//!
//! - **medium next-event estimation**: one distance is drawn on the part of
//!   the segment inside the cone (clipped analytically) by *equiangular*
//!   sampling toward the light (Kulla & Fajardo 2012), which cancels the
//!   `1/|p - l|^2` of the point source; the shadow ray to the light decides
//!   visibility and the transmittance `exp(-beta (t + |p - l|))` is
//!   analytic ([`equiangular`], [`nee`]);
//! - **surface next-event estimation** at the segment's end, weighted by
//!   the analytic transmittance `exp(-beta t_hit)` of the whole segment
//!   ([`nee`]);
//! - the **continuation** vertex is drawn by free-flight sampling
//!   (`p(t) = beta exp(-beta t)`): a water vertex before the surface
//!   (weight `omega`) or the surface itself (weight 1). It only continues
//!   the path and counts no light itself, so nothing is counted twice: the
//!   light of a path whose last scattering lies on a segment is counted by
//!   that segment's next-event estimates only.
//!
//! The path continues along a direction drawn from the local scattering
//! law (Henyey–Greenstein in the water, cosine on a Lambertian surface),
//! so its weight is `omega` or `rho` per event and never grows. At every
//! scattering vertex light is also gathered (the segment next-event
//! estimates above, no continuation) along
//! [`PathTraceSettings::glow_samples`] directions from a *glow*
//! distribution around the direction to the light whose density is `1 /
//! sin(delta)` in the angle `delta` to it ([`sampling`]). Rays that pass the
//! light at distance `b` gather in-scattered radiance `~ 1/b`; the glow
//! density cancels that peak, which would otherwise give the second and
//! later orders (log-)infinite variance. Light found along a direction
//! either way carries the balance-heuristic weight `f / (p_law +
//! glow_samples p_glow)`, so the estimator is unbiased. At the first
//! [`integrator::CONNECTED_EVENTS`] scattering vertices a beam point and a
//! lit surface point are also drawn from the light and joined to the
//! vertex ([`connect`]); those light paths can be made by the vertex's own
//! next-event estimates too, so both carry balance-heuristic weights.
//! Russian roulette ends paths after
//! [`PathTraceSettings::roulette_start`] scattering events.
//!
//! Surfaces are one-sided Lambertian: a ray that meets a face from behind
//! (inside a solid) is absorbed. The medium fills all space (camera and
//! light inside it).
//!
//! # Noise, seeds, reproducibility
//!
//! Each pixel draws its samples from its own ChaCha8 stream (the seed and
//! the pixel index), so an image depends on the seed alone, not on the
//! thread count or the order of work. The samples of a pixel form
//! [`PathTraceSettings::passes`] independent passes; the standard error of
//! each pixel comes from the spread of its pass means.
//!
//! # Use from the library
//!
//! ```no_run
//! use nbuv_model::geometry::{Albedo, Bvh, Camera, Intrinsics, Pose, SpotLight, Surface};
//! use nbuv_model::math::Vec3;
//! use nbuv_model::optics::Medium;
//! use nbuv_model::render::pathtrace::{render_full, PathTraceSettings};
//! use nbuv_model::render::Scene;
//!
//! let mesh = nbuv_model::scenes::plane(Vec3::ZERO, 2.0, 2.0, 1, 1);
//! let surface = Surface::new(mesh, Albedo::Uniform(0.9));
//! let bvh = Bvh::new(&surface.mesh);
//! let medium = Medium { beta_per_m: 3.0, g: 0.7, omega: 0.9 };
//! let scene = Scene { surface: &surface, bvh: &bvh, medium };
//! let camera = Camera::new(
//!     Intrinsics::from_hfov(64, 64, 60f64.to_radians()),
//!     Pose::looking(Vec3::new(0.0, 0.0, 0.2), -Vec3::Z, Vec3::Y),
//! );
//! let light = SpotLight::new(Vec3::new(0.04, 0.0, 0.2), -Vec3::Z, 30f64.to_radians(), 1.0);
//! let frame = render_full(&scene, &camera, &light, &PathTraceSettings::default()).unwrap();
//! // frame.image, frame.std_error, frame.single, frame.single_std_error
//! ```

pub mod camera_rays;
pub mod connect;
pub mod equiangular;
pub mod integrator;
pub mod nee;
pub mod parts;
pub mod passes;
pub mod reference;
pub mod reweight;
pub mod sampling;

pub use camera_rays::PixelFilter;
pub use integrator::{NoRecorder, RadianceSample, Recorder, Tracer};
pub use parts::{trace_parts, BlockParts, PartsGrid};
pub use passes::{render_full, PathTracedFrame};
pub use reweight::{trace_tables, ReweightGrid, ReweightTable};

/// Why a path-traced render was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PathTraceError {
    /// A setting is out of range; names the setting.
    #[error("path tracer setting `{field}`: {message}")]
    Setting {
        field: &'static str,
        message: String,
    },
    /// The camera, light or medium is invalid.
    #[error("path tracer {what}: {message}")]
    Scene { what: &'static str, message: String },
}

/// Which renderer produces an image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Physics {
    /// The single-scattering image model (fast; the default).
    #[default]
    Model,
    /// The path tracer: every order of scattering.
    Full,
}

impl std::str::FromStr for Physics {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "model" => Ok(Physics::Model),
            "full" => Ok(Physics::Full),
            other => Err(format!(
                "unknown physics {other:?}: use \"model\" or \"full\""
            )),
        }
    }
}

/// How a frame is path traced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathTraceSettings {
    /// Samples (paths) per pixel, a multiple of `passes`.
    pub spp: usize,
    /// Independent passes the samples are split into; the per-pixel
    /// standard error comes from their spread. At least 2.
    pub passes: usize,
    /// Seed of the random streams.
    pub seed: u64,
    /// Where in the pixel the camera rays start.
    pub filter: PixelFilter,
    /// Scattering events before Russian roulette may end a path.
    pub roulette_start: usize,
    /// Highest order of scattering counted (`usize::MAX`: all; 1: the
    /// single-scatter image only).
    pub max_order: usize,
    /// Directions drawn at every scattering vertex from the glow
    /// distribution around the light, along which light is gathered
    /// (next-event estimates, balance heuristic against the law's own
    /// direction); the path itself continues along the law's direction.
    /// 0 to [`MAX_GLOW_SAMPLES`].
    pub glow_samples: usize,
    /// Also join every scattering vertex to a beam point and a lit surface
    /// point drawn from the light ([`connect`]), weighted against the
    /// vertex's own next-event estimates. Off: the plain path tracer (the
    /// same expectation, more noise).
    pub light_connections: bool,
}

impl Default for PathTraceSettings {
    fn default() -> Self {
        PathTraceSettings {
            spp: 256,
            passes: 16,
            seed: 1,
            filter: PixelFilter::Center,
            roulette_start: 2,
            max_order: usize::MAX,
            glow_samples: 1,
            light_connections: true,
        }
    }
}

/// Most glow directions per scattering vertex.
pub const MAX_GLOW_SAMPLES: usize = 8;

/// Largest supported samples per pixel.
pub const MAX_SPP: usize = 1 << 20;

impl PathTraceSettings {
    /// Check the settings; the error names the setting.
    pub fn validate(&self) -> Result<(), PathTraceError> {
        let bad = |field, message: String| Err(PathTraceError::Setting { field, message });
        if !(1..=MAX_SPP).contains(&self.spp) {
            return bad("spp", format!("must be in 1..={MAX_SPP}, got {}", self.spp));
        }
        if self.passes < 2 || self.passes > self.spp {
            return bad(
                "passes",
                format!(
                    "must be in 2..=spp ({}) for a standard error, got {}",
                    self.spp, self.passes
                ),
            );
        }
        if !self.spp.is_multiple_of(self.passes) {
            return bad(
                "spp",
                format!(
                    "{} samples per pixel do not split into {} equal passes",
                    self.spp, self.passes
                ),
            );
        }
        if self.max_order == 0 {
            return bad("max_order", "must be at least 1".into());
        }
        if self.glow_samples > MAX_GLOW_SAMPLES {
            return bad(
                "glow_samples",
                format!(
                    "must be in 0..={MAX_GLOW_SAMPLES}, got {}",
                    self.glow_samples
                ),
            );
        }
        Ok(())
    }

    /// Passes for `spp` samples per pixel: the largest divisor of `spp`
    /// from 2 to 16, `None` if it has none (a prime above 16, or 1).
    pub fn default_passes(spp: usize) -> Option<usize> {
        (2..=16.min(spp)).rev().find(|p| spp.is_multiple_of(*p))
    }
}

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_mitsuba;
