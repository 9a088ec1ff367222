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
/// stays near 1 still ends, on average after 5 more events). Measured on
/// the Mitsuba sheet: 0.8 gives the least noise per CPU-second (0.95: 12%
/// less noise variance for 50% more time).
const MAX_SURVIVAL: f64 = 0.8;

/// Light-side connections are made at the first this many scattering
/// vertices of a path (later ones gather light by their next-event
/// estimates only: measured on the Mitsuba sheet, connections at every
/// vertex cost 30% more time for no less noise).
pub const CONNECTED_EVENTS: usize = 2;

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

/// Receives the contributions of light paths with two or more scattering
/// events, with what it takes to reweight each to another medium: a
/// contribution's value scales by `(omega beta / (omega_0 beta_0))^n
/// exp(-(beta - beta_0) L) prod P_g(cos_k) / P_g0(cos_k)` over its `n`
/// water vertices (see [`super::reweight`]).
pub trait Recorder {
    /// Whether anything is recorded (a tracer without a recorder keeps no
    /// path history).
    const ACTIVE: bool;
    /// Whether the light is split into its parts beyond the camera
    /// segment (`RadianceSample::water`, `surface_first`, and the blurred
    /// contributions handed to [`Recorder::blurred`]); a plain trace skips
    /// that bookkeeping.
    const PARTS: bool = false;
    /// One contribution: its value (as traced), the length of its light
    /// path through the water from the light to the camera, m, and the
    /// scattering cosines of its water vertices (`prefix` then `tail`).
    fn record(&mut self, value: f64, length_m: f64, prefix: &[f64], tail: &[f64]);
    /// A contribution whose light met a surface but whose camera ray
    /// scattered in the water before it ([`RadianceSample::blurred`]), with
    /// the surface point whose light it is (the camera path's first surface
    /// vertex, or the lit surface point its light-side end reached).
    #[inline]
    fn blurred(&mut self, _value: f64, _source: Vec3) {}
    /// A new path begins (its prefixes start empty again).
    fn start_path(&mut self) {}
    /// A pass of `paths` paths ended.
    fn end_pass(&mut self, _paths: usize) {}
}

/// Records nothing.
pub struct NoRecorder;

impl Recorder for NoRecorder {
    const ACTIVE: bool = false;
    #[inline]
    fn record(&mut self, _: f64, _: f64, _: &[f64], _: &[f64]) {}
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
    /// The part of `full` whose light never met a surface: the water's
    /// light toward the camera, every order (the model's `B` and more).
    /// Beyond the camera segment only with a [`Recorder::PARTS`] recorder.
    pub water: f64,
    /// The part of `full` whose camera ray met the surface first (no water
    /// event between the camera and that surface point): that point's
    /// radiance, attenuated along the ray, every order of its irradiance
    /// (the model's `rho E` and more). Scales with that point's albedo.
    /// Beyond the camera segment only with a [`Recorder::PARTS`] recorder.
    pub surface_first: f64,
    /// The part of `single` from the surface (`single - single_surface` is
    /// the water's single scattering).
    pub single_surface: f64,
    /// Distance from the origin to the surface the ray meets first, m
    /// (infinite when it meets none, or a face from behind).
    pub first_hit_m: f64,
}

impl RadianceSample {
    /// The part of `full` whose light met a surface but whose camera ray
    /// scattered in the water before it: light of other surface points
    /// scattered into the ray (the forward-scatter blur and the veil).
    /// Meaningful only from a trace with a [`Recorder::PARTS`] recorder.
    pub fn blurred(&self) -> f64 {
        self.full - self.water - self.surface_first
    }
}

/// Which part of a [`RadianceSample`] a contribution belongs to, from the
/// camera path's history and the kind of its light-side end.
#[derive(Debug, Clone, Copy, Default)]
struct History {
    /// The camera path's first vertex is the surface.
    first_surface: bool,
    /// The camera path's first surface vertex so far.
    touched: Option<Vec3>,
}

impl History {
    /// Count `value` in its part; `lit_surface`: the lit surface point its
    /// light-side end reached, if any.
    #[inline]
    fn add<R: Recorder>(
        &self,
        out: &mut RadianceSample,
        rec: &mut R,
        value: f64,
        lit_surface: Option<Vec3>,
    ) {
        if !R::PARTS {
            return;
        }
        if self.first_surface {
            out.surface_first += value;
        } else if let Some(source) = self.touched.or(lit_surface) {
            rec.blurred(value, source);
        } else {
            out.water += value;
        }
    }
}

/// Traces paths in one scene for one light.
pub struct Tracer<'a> {
    link: LightLink<'a>,
    normals: &'a [Vec3],
    albedo: &'a Albedo,
    roulette_start: usize,
    max_order: usize,
    glow_samples: usize,
    connections: bool,
}

/// The vertex a segment leaves from: its law and the density its
/// direction was drawn with (for the weights of the segment's next-event
/// estimates against the light-side connections).
#[derive(Debug, Clone, Copy)]
struct Leaving {
    /// Summed density (per sr) of the strategies that gather light along
    /// the segment's direction (the law's and the glow's).
    dir_pdf: f64,
    /// The law's share of it: the balance-heuristic weight of the light
    /// this segment gathers.
    share: f64,
    /// Whether light-side connections were made at the vertex (the
    /// segment's estimates are then weighted against them).
    connected: bool,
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
            glow_samples: settings.glow_samples,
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
        self.radiance_recorded(origin, dir, first, rng, &mut NoRecorder)
    }

    // long: the path tracer's inner loop, one segment per turn (the last scattering, next-event connections, glow, the next direction); a split waits for an A/B in benches/pathtrace.rs on an idle machine
    /// [`Tracer::radiance_stratified`], handing every contribution of a
    /// light path with two or more scattering events to `rec` with what
    /// reweighting it to another medium needs ([`Recorder`]).
    pub fn radiance_recorded<R: Recorder>(
        &self,
        origin: Vec3,
        dir: Vec3,
        first: FirstChoices,
        rng: &mut impl Rng,
        rec: &mut R,
    ) -> RadianceSample {
        let medium = self.link.medium;
        let beta = medium.beta_per_m;
        let mut out = RadianceSample {
            first_hit_m: f64::INFINITY,
            ..RadianceSample::default()
        };
        let mut hist = History::default();
        let (mut o, mut d) = (origin, dir);
        let mut weight = 1.0;
        let mut from: Option<Leaving> = None;
        // scattering events on the path so far
        let mut events = 0usize;
        // for the recorder: the path's length from the camera to `o`, and
        // the scattering cosines of its water vertices up to `o` (`o`'s own,
        // toward `d`, included)
        let mut len_o = 0.0;
        let mut cosines: Vec<f64> = Vec::new();
        loop {
            out.segments += 1;
            let hit = self.link.bvh.cast(&Ray::new(o, d), f64::INFINITY);
            let t_hit = hit.map_or(f64::INFINITY, |h| h.t);
            let surface = hit.filter(|h| h.front).map(|h| {
                let p = o + d * h.t;
                let n = self.normals[h.face as usize];
                (p, n, self.albedo.at(p, h.face))
            });
            // light whose last scattering is on this segment: in the water,
            // or at the surface that ends it (through the whole segment)
            match from {
                None => {
                    let water = self.link.medium(
                        o,
                        d,
                        t_hit,
                        CAMERA_SEGMENT_NEE_SAMPLES,
                        first.equiangular,
                        None,
                    );
                    let lit = surface.map_or(0.0, |(p, n, rho)| {
                        rho * self.link.surface(p, n, None) * (-beta * t_hit).exp()
                    });
                    if surface.is_some() {
                        out.first_hit_m = t_hit;
                    }
                    out.full += water + lit;
                    out.single = out.full;
                    out.water = water;
                    out.surface_first = lit;
                    out.single_surface = lit;
                }
                Some(f) => {
                    let k = weight * f.share;
                    let c = k * self.segment_light(
                        o,
                        d,
                        t_hit,
                        surface,
                        Some(f.dir_pdf).filter(|_| f.connected),
                        rng.gen(),
                        &mut |v, len, cos| {
                            let lit = if cos.is_none() {
                                surface.map(|s| s.0)
                            } else {
                                None
                            };
                            hist.add(&mut out, rec, k * v, lit);
                            if R::ACTIVE {
                                rec.record(k * v, len_o + len, &cosines, cos.as_slice());
                            }
                        },
                    );
                    out.full += c;
                }
            }
            if events + 1 >= self.max_order {
                break;
            }
            // the next vertex: water before the surface, or the surface
            let t = free_flight_at(beta, if events == 0 { first.flight } else { rng.gen() });
            let len_x = len_o + t.min(t_hit);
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
            if let LawKind::Surface { .. } = kind {
                hist.first_surface |= events == 1;
                hist.touched = hist.touched.or(Some(x));
            }
            if events >= self.roulette_start {
                let q = weight.min(MAX_SURVIVAL);
                if unit_open(rng) > q {
                    break;
                }
                weight /= q;
            }
            let law = self.law_at(x, kind);
            let connected = self.connections && events <= CONNECTED_EVENTS;
            if connected {
                let c = weight
                    * self.link.connect_each(
                        x,
                        &law,
                        self.normals,
                        self.albedo,
                        rng,
                        &mut |v, len, tail, lit_surface| {
                            hist.add(&mut out, rec, weight * v, lit_surface);
                            if R::ACTIVE {
                                rec.record(weight * v, len_x + len, &cosines, tail);
                            }
                        },
                    );
                out.full += c;
            }
            // light gathered along glow directions (no path continues)
            for k in 0..law.glow as usize {
                let u = if events == 1 && k == 0 {
                    [first.direction[0], rng.gen()]
                } else {
                    rng.gen()
                };
                let s = law.sample_glow_at(u);
                let gw = s.gather_weight();
                if gw <= 0.0 {
                    continue;
                }
                out.segments += 1;
                let hit = self.link.bvh.cast(&Ray::new(x, s.dir), f64::INFINITY);
                let t_hit = hit.map_or(f64::INFINITY, |h| h.t);
                let surface = hit.filter(|h| h.front).map(|h| {
                    let p = x + s.dir * h.t;
                    let n = self.normals[h.face as usize];
                    (p, n, self.albedo.at(p, h.face))
                });
                let k = weight * gw;
                let cos_x = law.cos_in(s.dir);
                let c = k * self.segment_light(
                    x,
                    s.dir,
                    t_hit,
                    surface,
                    Some(s.pdf_all).filter(|_| connected),
                    rng.gen(),
                    &mut |v, len, cos| {
                        let lit = if cos.is_none() {
                            surface.map(|s| s.0)
                        } else {
                            None
                        };
                        hist.add(&mut out, rec, k * v, lit);
                        if R::ACTIVE {
                            let (mut tail, mut n) = ([0.0; 2], 0);
                            for c in [cos_x, cos].into_iter().flatten() {
                                tail[n] = c;
                                n += 1;
                            }
                            rec.record(k * v, len_x + len, &cosines, &tail[..n]);
                        }
                    },
                );
                out.full += c;
            }
            // the direction the path continues in, from the law
            let s = if events == 1 {
                law.sample_at([first.direction[1], first.direction[2]])
            } else {
                law.sample(rng)
            };
            let w = s.weight();
            if w <= 0.0 {
                break;
            }
            from = Some(Leaving {
                dir_pdf: s.pdf_all,
                share: s.pdf / s.pdf_all,
                connected,
            });
            weight *= w;
            if R::ACTIVE {
                cosines.extend(law.cos_in(s.dir));
                len_o = len_x;
            }
            (o, d) = (x, s.dir);
        }
        out
    }

    /// The light whose last scattering lies on the segment `o + t d`, `0 <
    /// t < t_hit`, leaving a scattering vertex: one equiangular sample in
    /// the water (`u`) and the surface that ends it, through the whole
    /// segment. `mis`: when light-side connections were made at the
    /// vertex, the summed density (per sr) of the segment's direction there,
    /// to weight these estimates against them.
    /// Each part is also handed to `each` as `(value, length_m, cos)`: the
    /// light path's length from the light to `o` and, for the water sample,
    /// its scattering cosine.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn segment_light(
        &self,
        o: Vec3,
        d: Vec3,
        t_hit: f64,
        surface: Option<(Vec3, Vec3, f64)>,
        mis: Option<f64>,
        u: f64,
        each: &mut impl FnMut(f64, f64, Option<f64>),
    ) -> f64 {
        let mut light = self.link.medium_each(
            o,
            d,
            t_hit,
            self.link.segment_samples,
            u,
            mis,
            &mut |v, len, cos| each(v, len, Some(cos)),
        );
        if let Some((p, n, rho)) = surface {
            let mis = mis.map(|pdf| (pdf, t_hit, -n.dot(d)));
            let v =
                rho * self.link.surface(p, n, mis) * (-self.link.medium.beta_per_m * t_hit).exp();
            if v != 0.0 {
                each(v, t_hit + (self.link.light.position - p).norm(), None);
            }
            light += v;
        }
        light
    }

    /// The scattering law at vertex `x`: the glow directions are dropped on a
    /// surface that faces away from the light.
    #[inline]
    fn law_at(&self, x: Vec3, kind: LawKind) -> ScatterLaw {
        let to_light = self.link.light.position - x;
        let glow = match kind {
            LawKind::Surface { n, .. } if n.dot(to_light) <= 0.0 => 0,
            _ => self.glow_samples,
        };
        ScatterLaw {
            kind,
            w_l: to_light.normalized(),
            glow: glow as f64,
        }
    }
}
