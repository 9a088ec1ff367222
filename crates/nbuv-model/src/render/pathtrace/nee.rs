//! Next-event estimation toward the spot light: from a point of water on
//! a segment (equiangular distances on the part of the segment inside the
//! cone) and from a surface point, with an exact shadow ray and the
//! analytic transmittance `exp(-beta d)` of the connection.
//!
//! On a segment that leaves a scattering vertex, the same light paths can
//! also be made from the light's side ([`super::connect`]); the estimates
//! here then carry the balance-heuristic weight of their own strategy
//! (`mis`: the density of the segment's direction at its vertex).

use std::f64::consts::PI;

use crate::geometry::{Bvh, Ray, SpotLight};
use crate::math::Vec3;
use crate::optics::beam::{cone_interval_of, ConeRay};
use crate::optics::Medium;

use super::equiangular::EquiangularSegment;

/// Offset of rays leaving a surface along its normal, metres.
pub const SURFACE_OFFSET_M: f64 = 1e-7;

/// Equiangular samples on a segment that leaves a scattering vertex
/// (measured on the Mitsuba sheet: 2 or 4 stratified ones lower the noise
/// variance by 10% and cost about as much more).
pub const SEGMENT_NEE_SAMPLES: usize = 1;

/// The light and medium as next-event estimation needs them.
pub struct LightLink<'a> {
    pub bvh: &'a Bvh,
    pub light: &'a SpotLight,
    pub medium: Medium,
    cos2: f64,
    /// Cosine of the cone's half-angle.
    pub(crate) cos_c: f64,
    /// Solid angle of the cone, sr.
    pub(crate) cone_sr: f64,
    /// Equiangular samples on a segment that leaves a scattering vertex.
    pub segment_samples: usize,
}

impl<'a> LightLink<'a> {
    pub fn new(bvh: &'a Bvh, light: &'a SpotLight, medium: Medium) -> Self {
        LightLink {
            bvh,
            light,
            medium,
            cos2: light.cos_half_angle().powi(2),
            cos_c: light.cos_half_angle(),
            cone_sr: 2.0 * PI * (1.0 - light.cos_half_angle()),
            segment_samples: SEGMENT_NEE_SAMPLES,
        }
    }

    /// Whether `p` is inside the one-sided cone.
    #[inline]
    pub fn in_cone(&self, p: Vec3) -> bool {
        let v = p - self.light.position;
        let along = v.dot(self.light.direction);
        along > 0.0 && along * along >= self.cos2 * v.norm2()
    }

    /// Whether the straight path from `p` to the light (`dist` metres along
    /// unit `w`) is free of the mesh.
    #[inline]
    fn unoccluded(&self, p: Vec3, w: Vec3, dist: f64) -> bool {
        !self.bvh.occluded(&Ray::new(p, w), dist)
    }

    /// The part `[a, b]` of the ray `origin + t dir`, `0 < t < t_max`, over
    /// which the water's next event is estimated: inside the cone, and
    /// within 60 optical depths (1 km in clear water) of where the ray
    /// enters it if the cone reaches to infinity along the ray.
    #[inline]
    pub fn interval(&self, origin: Vec3, dir: Vec3, t_max: f64) -> Option<(f64, f64)> {
        // the cone's coefficients (as `cone_interval`, with the cosine
        // computed once per light rather than per ray)
        let o = origin - self.light.position;
        let axis = self.light.direction;
        let (od, wd) = (o.dot(axis), dir.dot(axis));
        let ray = ConeRay {
            a: wd * wd - self.cos2 * dir.norm2(),
            b: 2.0 * (od * wd - self.cos2 * o.dot(dir)),
            k: od * od - self.cos2 * o.norm2(),
            od,
            wd,
        };
        let (a, b) = cone_interval_of(ray, t_max)?;
        if b.is_finite() {
            return Some((a, b));
        }
        let beta = self.medium.beta_per_m;
        let far = if beta > 0.0 { 60.0 / beta } else { 1e3 };
        Some((a, b.min(a + far)))
    }

    /// Estimate of the light scattered once toward `origin` by the water of
    /// the segment `origin + t dir`, `0 < t < t_max` (`t_max` may be
    /// infinite): `int beta omega P_HG(cos th) c0 cone vis exp(-beta (t +
    /// |p - l|)) / |p - l|^2 dt`, with `cos th` between the light's travel
    /// direction at `p` and `-dir`. The mean of `samples` equiangular
    /// distances stratified by the uniform number `u`: the `m`-th at
    /// `(m + u) / samples` of the angle range. `mis`: the density per sr of
    /// `dir` at the vertex `origin` when light-side connections compete
    /// ([`super::connect`]), `None` from the camera.
    #[inline]
    pub fn medium(
        &self,
        origin: Vec3,
        dir: Vec3,
        t_max: f64,
        samples: usize,
        u: f64,
        mis: Option<f64>,
    ) -> f64 {
        self.medium_each(origin, dir, t_max, samples, u, mis, &mut |_, _, _| {})
    }

    /// [`LightLink::medium`], also handing each equiangular sample's share
    /// of the estimate to `each` as `(value, length_m, cos)`: the length of
    /// the light's path from the light to `origin` through the sample
    /// point (`t + |p - l|`) and the scattering cosine there, which is what
    /// reweighting the estimate to another medium needs
    /// ([`super::reweight`]).
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub fn medium_each(
        &self,
        origin: Vec3,
        dir: Vec3,
        t_max: f64,
        samples: usize,
        u: f64,
        mis: Option<f64>,
        each: &mut impl FnMut(f64, f64, f64),
    ) -> f64 {
        let sigma_s = self.medium.scattering_per_m();
        if sigma_s <= 0.0 || self.light.c0 <= 0.0 {
            return 0.0;
        }
        let Some((a, b)) = self.interval(origin, dir, t_max) else {
            return 0.0;
        };
        let beta = self.medium.beta_per_m;
        let segment = EquiangularSegment::new(origin, dir, self.light.position, (a, b));
        let scale = sigma_s * self.light.c0 / samples as f64;
        let mut total = 0.0;
        for m in 0..samples {
            let um = (m as f64 + u) / samples as f64;
            let s = segment.sample(um);
            let p = origin + dir * s.t;
            let to_light = (self.light.position - p) / s.dist;
            if !self.unoccluded(p, to_light, s.dist) {
                continue;
            }
            // light travels along -to_light, then toward `origin` along -dir
            let cos = to_light.dot(dir);
            let phase = self.medium.phase(cos);
            let mut v = phase * (-beta * (s.t + s.dist)).exp() * s.inv_pdf_over_dist2;
            if let Some(dir_pdf) = mis {
                // p_light / p_this with p_this = dir_pdf pdf_eq(t) / t^2 and
                // p_light = beta exp(-beta d) / (cone_sr d^2), the density
                // (per m^3) of the point drawn from the light
                let ratio = beta * (-beta * s.dist).exp() * s.inv_pdf_over_dist2 * s.t * s.t
                    / (self.cone_sr * dir_pdf * samples as f64);
                v /= 1.0 + ratio;
            }
            each(scale * v, s.t + s.dist, cos);
            total += v;
        }
        scale * total
    }

    /// Radiance a Lambertian surface of unit albedo at `p` (unit normal `n`,
    /// seen from its front) reflects from the light directly: `c0 cone vis
    /// max(0, n.w_l) exp(-beta d) / (pi d^2)`. `mis`: when light-side
    /// connections compete, the density per sr of the direction that led
    /// here, the distance `t` from that vertex and the cosine at `p` toward
    /// it.
    #[inline]
    pub fn surface(&self, p: Vec3, n: Vec3, mis: Option<(f64, f64, f64)>) -> f64 {
        if self.light.c0 <= 0.0 || !self.in_cone(p) {
            return 0.0;
        }
        let v = self.light.position - p;
        let d2 = v.norm2();
        let d = d2.sqrt();
        let w = v / d;
        let cos = n.dot(w);
        if cos <= 0.0 {
            return 0.0;
        }
        let o = p + n * SURFACE_OFFSET_M;
        if !self.unoccluded(o, w, (self.light.position - o).norm()) {
            return 0.0;
        }
        let value = self.light.c0 * cos * (-self.medium.beta_per_m * d).exp() / (PI * d2);
        match mis {
            None => value,
            Some((dir_pdf, t, cos_here)) => {
                // p_light = cos / (cone_sr d^2) per m^2 against
                // p_this = dir_pdf cos_here / t^2
                let ratio = cos * t * t / (self.cone_sr * d2 * dir_pdf * cos_here);
                value / (1.0 + ratio)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optics::{direct_irradiance, inscattered_radiance, LineQuadrature, Unoccluded};
    use crate::scenes::plane;

    fn set_up() -> (Bvh, SpotLight, Medium) {
        let mesh = plane(Vec3::ZERO, 2.0, 2.0, 1, 1);
        let light = SpotLight::new(Vec3::new(0.04, 0.0, 0.2), -Vec3::Z, 30f64.to_radians(), 2.0);
        let medium = Medium {
            beta_per_m: 3.0,
            g: 0.7,
            omega: 0.9,
        };
        (Bvh::new(&mesh), light, medium)
    }

    /// The one-sample medium estimate averages to the model's backscatter
    /// quadrature (an independent computation of the same integral), and
    /// the surface estimate is the model's direct irradiance over pi.
    #[test]
    fn next_event_estimates_match_the_model_integrals() {
        let (bvh, light, medium) = set_up();
        let link = LightLink::new(&bvh, &light, medium);
        let o = Vec3::new(0.0, 0.0, 0.2);
        for dir in [
            Vec3::new(0.1, 0.05, -1.0).normalized(),
            Vec3::new(0.5, -0.3, -1.0).normalized(),
        ] {
            let t_hit = bvh.cast(&Ray::new(o, dir), f64::INFINITY).unwrap().t;
            let n = 20_000;
            let est: f64 = (0..n)
                .map(|k| link.medium(o, dir, t_hit, 1, (k as f64 + 0.5) / n as f64, None))
                .sum::<f64>()
                / n as f64;
            let q = LineQuadrature {
                shadow_probes: 0,
                ..LineQuadrature::BACKSCATTER
            };
            let b = inscattered_radiance(&light, &medium, &Unoccluded, o, dir, t_hit, q);
            assert!(b > 0.0);
            assert!((est / b - 1.0).abs() < 1e-5, "{est} vs {b}");
            let p = o + dir * t_hit;
            let d = direct_irradiance(&light, &medium, p, Vec3::Z, true);
            assert!((link.surface(p, Vec3::Z, None) - d / PI).abs() < 1e-12 * d);
        }
        // outside the cone, and behind the surface: nothing
        assert_eq!(link.surface(Vec3::new(0.5, 0.0, 0.0), Vec3::Z, None), 0.0);
        assert_eq!(link.surface(Vec3::new(0.04, 0.0, 0.0), -Vec3::Z, None), 0.0);
        // a ray under the sheet: the sheet shadows it
        let under = link.medium(Vec3::new(0.04, 0.0, -0.05), Vec3::X, 0.3, 4, 0.5, None);
        assert_eq!(under, 0.0);
    }
}
