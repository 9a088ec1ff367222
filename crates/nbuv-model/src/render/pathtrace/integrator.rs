//! The path loop: the radiance arriving at a point from one direction,
//! every order of scattering, with its single-scatter part (see the module
//! notes in [`super`] for the estimator).

use rand::Rng;

use crate::geometry::{Albedo, Bvh, Ray, SpotLight};
use crate::math::Vec3;
use crate::optics::Medium;

use super::nee::{LightLink, SURFACE_OFFSET_M};
use super::sampling::{free_flight_at, unit_open, LawKind, ScatterLaw};
use super::PathTraceSettings;

/// Equiangular samples on the camera segment (stratified): the water's
/// single scattering B, nearly free of noise for little cost (no ray is
/// cast for them but their shadow rays).
pub const CAMERA_SEGMENT_NEE_SAMPLES: usize = 4;

/// Highest survival probability of Russian roulette (a path whose weight
/// stays near 1 still ends, on average after 20 more events).
const MAX_SURVIVAL: f64 = 0.95;

/// The uniform numbers of a path's first choices, which a caller may
/// stratify over a pixel's samples: the equiangular samples on the camera
/// segment, the free flight that places the first vertex, and the three
/// that draw the direction there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FirstChoices {
    pub equiangular: f64,
    pub flight: f64,
    pub direction: [f64; 3],
}

impl FirstChoices {
    /// Independent uniform numbers.
    pub fn random(rng: &mut impl Rng) -> Self {
        FirstChoices {
            equiangular: rng.gen(),
            flight: rng.gen(),
            direction: rng.gen(),
        }
    }
}

/// One path's estimate of the radiance along a ray.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RadianceSample {
    /// Every order of scattering (in the light's `c0` units).
    pub full: f64,
    /// Exactly one scattering event: the surface the ray meets, lit
    /// directly, or the water along the ray.
    pub single: f64,
    /// Straight segments traced (a cost measure).
    pub segments: u32,
}

/// Traces paths in one scene for one light.
pub struct Tracer<'a> {
    link: LightLink<'a>,
    normals: &'a [Vec3],
    albedo: &'a Albedo,
    roulette_start: usize,
    max_order: usize,
    glow: f64,
    connections: bool,
}

/// The vertex a segment leaves from: its law and the density its
/// direction was drawn with (for the weights of the segment's next-event
/// estimates against the light-side connections).
#[derive(Debug, Clone, Copy)]
struct Leaving {
    dir_pdf: f64,
}

impl<'a> Tracer<'a> {
    pub fn new(
        bvh: &'a Bvh,
        albedo: &'a Albedo,
        medium: Medium,
        light: &'a SpotLight,
        settings: &PathTraceSettings,
    ) -> Self {
        Tracer {
            link: LightLink::new(bvh, light, medium),
            normals: bvh.mesh().normals(),
            albedo,
            roulette_start: settings.roulette_start,
            max_order: settings.max_order,
            glow: settings.glow_fraction,
            connections: settings.light_connections,
        }
    }

    /// One path's estimate of the radiance arriving at `origin` (a point of
    /// water) from direction `-dir` (`dir` unit): what a camera at
    /// `origin` looking along `dir` records.
    pub fn radiance(&self, origin: Vec3, dir: Vec3, rng: &mut impl Rng) -> RadianceSample {
        let first = FirstChoices::random(rng);
        self.radiance_stratified(origin, dir, first, rng)
    }

    /// [`Tracer::radiance`] with the path's first choices given (callers
    /// stratify them over a pixel's samples).
    pub fn radiance_stratified(
        &self,
        origin: Vec3,
        dir: Vec3,
        first: FirstChoices,
        rng: &mut impl Rng,
    ) -> RadianceSample {
        let medium = self.link.medium;
        let beta = medium.beta_per_m;
        let bvh = self.link.bvh;
        let mut out = RadianceSample::default();
        let (mut o, mut d) = (origin, dir);
        let mut weight = 1.0;
        let mut from: Option<Leaving> = None;
        // scattering events on the path so far
        let mut events = 0usize;
        loop {
            out.segments += 1;
            let hit = bvh.cast(&Ray::new(o, d), f64::INFINITY);
            let t_hit = hit.map_or(f64::INFINITY, |h| h.t);
            // light whose last scattering is on this segment: in the water,
            // or at the surface that ends it (through the whole segment)
            let mis = from.filter(|_| self.connections).map(|f| f.dir_pdf);
            let mut light = if events == 0 {
                self.link.medium(
                    o,
                    d,
                    t_hit,
                    CAMERA_SEGMENT_NEE_SAMPLES,
                    first.equiangular,
                    None,
                )
            } else {
                self.link.medium(o, d, t_hit, 1, rng.gen(), mis)
            };
            let surface = hit.filter(|h| h.front).map(|h| {
                let p = o + d * h.t;
                let n = self.normals[h.face as usize];
                (p, n, self.albedo.at(p, h.face))
            });
            if let Some((p, n, rho)) = surface {
                let mis = mis.map(|pdf| (pdf, t_hit, -n.dot(d)));
                light += rho * self.link.surface(p, n, mis) * (-beta * t_hit).exp();
            }
            out.full += weight * light;
            if events == 0 {
                out.single = out.full;
            }
            if events + 1 >= self.max_order {
                break;
            }
            // the next vertex: water before the surface, or the surface
            let t = free_flight_at(beta, if events == 0 { first.flight } else { rng.gen() });
            let (x, kind) = if t < t_hit {
                weight *= medium.omega;
                (
                    o + d * t,
                    LawKind::Medium {
                        g: medium.g,
                        w_in: d,
                    },
                )
            } else if let Some((p, n, rho)) = surface {
                (p + n * SURFACE_OFFSET_M, LawKind::Surface { n, rho })
            } else {
                // out of the scene (clear water), or into a solid
                break;
            };
            events += 1;
            if events >= self.roulette_start {
                let q = weight.min(MAX_SURVIVAL);
                if unit_open(rng) > q {
                    break;
                }
                weight /= q;
            }
            let law = self.law_at(x, kind);
            if self.connections {
                out.full += weight * self.link.connect(x, &law, self.normals, self.albedo, rng);
            }
            let s = if events == 1 {
                law.sample_at(first.direction)
            } else {
                law.sample(rng)
            };
            weight *= s.weight();
            if weight <= 0.0 {
                break;
            }
            from = Some(Leaving { dir_pdf: s.pdf });
            (o, d) = (x, s.dir);
        }
        out
    }

    /// The scattering law at vertex `x`: the glow share is dropped on a
    /// surface that faces away from the light.
    #[inline]
    fn law_at(&self, x: Vec3, kind: LawKind) -> ScatterLaw {
        let to_light = self.link.light.position - x;
        let glow = match kind {
            LawKind::Surface { n, .. } if n.dot(to_light) <= 0.0 => 0.0,
            _ => self.glow,
        };
        ScatterLaw {
            kind,
            w_l: to_light.normalized(),
            glow,
        }
    }
}
