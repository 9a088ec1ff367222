//! Light-side connections: from a scattering vertex of the camera path, a
//! point of the beam and a lit surface point drawn from the light
//! (a direction uniform in the cone, a free-flight distance along it, the
//! surface it meets), each joined to the vertex by an exact shadow ray with
//! analytic transmittance. The same light paths are made by the vertex's
//! own next-event estimates ([`super::nee`]: a direction from the vertex's
//! law, then an equiangular distance or the surface the segment meets);
//! both carry balance-heuristic weights, so each path is counted once.
//!
//! Why: the light that the beam scatters onto a surface point (the model's
//! A) and the light of the lit spot scattered by the water toward the
//! camera are dominated by the beam near the light and the brightest part
//! of the spot, which a direction drawn at the vertex finds rarely. Drawn
//! from the light, the beam's points come with the density of the light
//! that reaches them, and the spot's with its irradiance.

use rand::Rng;

use crate::geometry::{Albedo, Ray};
use crate::math::Vec3;

use super::equiangular::equiangular_pdf;
use super::nee::LightLink;
use super::sampling::{around, free_flight, ScatterLaw};

impl LightLink<'_> {
    /// The light reaching the vertex at `x` (a point of water, or a surface
    /// point already offset off its face) through one beam point and one
    /// lit surface point drawn from the light, weighted against the
    /// vertex's own next-event estimates; per unit path weight at the
    /// vertex (before its scattering law `law`).
    pub fn connect(
        &self,
        x: Vec3,
        law: &ScatterLaw,
        normals: &[Vec3],
        albedo: &Albedo,
        rng: &mut impl Rng,
    ) -> f64 {
        self.connect_each(x, law, normals, albedo, rng, &mut |_, _, _, _| {})
    }

    /// [`LightLink::connect`], also handing each connection's estimate to
    /// `each` as `(value, length_m, cosines, surface)`: the length of the
    /// light path from the light to `x`, the scattering cosines at its
    /// water vertices (`x` first if it is water, then the beam point), for
    /// reweighting to another medium ([`super::reweight`]), and the
    /// light-side point when it is the lit surface (`None`: a beam point).
    pub fn connect_each(
        &self,
        x: Vec3,
        law: &ScatterLaw,
        normals: &[Vec3],
        albedo: &Albedo,
        rng: &mut impl Rng,
        each: &mut impl FnMut(f64, f64, &[f64], Option<Vec3>),
    ) -> f64 {
        let light = self.light;
        if light.c0 <= 0.0 {
            return 0.0;
        }
        let beta = self.medium.beta_per_m;
        let cos_c = self.cos_c;
        let cos = cos_c + (1.0 - cos_c) * rng.gen::<f64>();
        let w_light = around(
            light.direction,
            cos,
            2.0 * std::f64::consts::PI * rng.gen::<f64>(),
        );
        let hit = self
            .bvh
            .cast(&Ray::new(light.position, w_light), f64::INFINITY);
        let r_hit = hit.map_or(f64::INFINITY, |h| h.t);
        let mut total = 0.0;
        // a point of the beam at a free-flight distance
        let sigma_s = self.medium.scattering_per_m();
        if sigma_s > 0.0 {
            let r = free_flight(beta, rng);
            if r < r_hit {
                let (v, len, cos_x, cos_z) = self.connect_medium(x, law, w_light, r);
                if v != 0.0 {
                    match cos_x {
                        Some(c) => each(v, len, &[c, cos_z], None),
                        None => each(v, len, &[cos_z], None),
                    }
                }
                total += v;
            }
        }
        // the surface the light's ray meets, lit from its front
        if let Some(h) = hit.filter(|h| h.front) {
            let y = light.position + w_light * r_hit;
            let n = normals[h.face as usize];
            let rho = albedo.at(y, h.face);
            let (v, len, cos_x) = self.connect_surface(x, law, y, n, r_hit);
            let v = rho * v;
            if v != 0.0 {
                match cos_x {
                    Some(c) => each(v, len, &[c], Some(y)),
                    None => each(v, len, &[], Some(y)),
                }
            }
            total += v;
        }
        total
    }

    /// The beam point `z = l + r w_light` joined to `x`: the estimate, the
    /// light path's length `r + |z - x|`, and the scattering cosines at `x`
    /// (if water) and at `z`.
    fn connect_medium(
        &self,
        x: Vec3,
        law: &ScatterLaw,
        w_light: Vec3,
        r: f64,
    ) -> (f64, f64, Option<f64>, f64) {
        const NONE: (f64, f64, Option<f64>, f64) = (0.0, 0.0, None, 0.0);
        let beta = self.medium.beta_per_m;
        let z = self.light.position + w_light * r;
        let v = z - x;
        let t = v.norm();
        if t <= 0.0 {
            return NONE;
        }
        let w = v / t;
        let (f, dir_pdf) = law.eval(w);
        if f <= 0.0 {
            return NONE;
        }
        // the segment from x along w: its end (for the equiangular density
        // of the competing strategy) and whether it reaches z
        let t_end = self
            .bvh
            .cast(&Ray::new(x, w), f64::INFINITY)
            .map_or(f64::INFINITY, |h| h.t);
        if t_end < t {
            return NONE;
        }
        let p_eq = self
            .interval(x, w, t_end)
            .map_or(0.0, |iv| equiangular_pdf(x, w, self.light.position, iv, t));
        // densities per m^3 of z: drawn from the light, and by the vertex
        let p_light = beta * (-beta * r).exp() / (self.cone_sr * r * r);
        let p_vertex = self.segment_samples as f64 * dir_pdf * p_eq / (t * t);
        // light travels along w_light to z, then toward x along -w
        let cos_z = -w_light.dot(w);
        let phase = self.medium.phase(cos_z);
        let integrand =
            f * (-beta * (t + r)).exp() * self.medium.scattering_per_m() * phase * self.light.c0
                / (r * r * t * t);
        (
            integrand / (p_light + p_vertex),
            t + r,
            law.cos_in(w),
            cos_z,
        )
    }

    /// The lit surface point `y` (unit normal `n`, `r` from the light) joined
    /// to `x`, for unit albedo at `y`: the estimate, the light path's length
    /// `r + |y - x|` and the scattering cosine at `x` (if water).
    fn connect_surface(
        &self,
        x: Vec3,
        law: &ScatterLaw,
        y: Vec3,
        n: Vec3,
        r: f64,
    ) -> (f64, f64, Option<f64>) {
        const NONE: (f64, f64, Option<f64>) = (0.0, 0.0, None);
        let beta = self.medium.beta_per_m;
        let cos_light = -n.dot((y - self.light.position) / r);
        let v = y - x;
        let t = v.norm();
        if cos_light <= 0.0 || t <= 0.0 {
            return NONE;
        }
        let w = v / t;
        let cos_here = -n.dot(w);
        if cos_here <= 0.0 {
            return NONE;
        }
        let (f, dir_pdf) = law.eval(w);
        if f <= 0.0 || self.bvh.occluded(&Ray::new(x, w), t * (1.0 - 1e-7)) {
            return NONE;
        }
        // densities per m^2 of y: drawn from the light, and by the vertex
        let p_light = cos_light / (self.cone_sr * r * r);
        let p_vertex = dir_pdf * cos_here / (t * t);
        let integrand = f * (-beta * (t + r)).exp() * cos_here * self.light.c0 * cos_light
            / (std::f64::consts::PI * r * r * t * t);
        (integrand / (p_light + p_vertex), t + r, law.cos_in(w))
    }
}
