//! The light's beam in the water: where a ray crosses the cone, which points
//! of water the light reaches, and the single-scattered radiance gathered
//! along a ray (the backscatter integral, also the kernel of the ambient
//! term).

use crate::geometry::light::SpotLight;
use crate::math::Vec3;
use crate::optics::medium::Medium;
use crate::optics::quadrature::unit_rule;

/// Whether the light reaches a point of water directly (the volumetric
/// shadow `vis(z, l)` of the design notes).
pub trait LightVisibility: Sync {
    /// True if the segment from the light to `p` is free of the mesh.
    fn visible(&self, p: Vec3) -> bool;
    /// False if the light is never blocked (lets integrals skip the search
    /// for shadow boundaries).
    fn has_occluders(&self) -> bool {
        true
    }
    /// A distance from the light within which every point is lit (no
    /// surface is nearer to the light), metres; 0 if unknown. Lets line
    /// integrals spend their shadow probes where shadows can be.
    fn lit_within_m(&self) -> f64 {
        0.0
    }
    /// The ray `origin + dir r` prepared for [`LightVisibility::visible_on`]
    /// (an implementation may keep it in its own frame).
    fn ray(&self, origin: Vec3, dir: Vec3) -> VisRay {
        VisRay {
            origin,
            dir,
            local_origin: origin,
            local_dir: dir,
        }
    }
    /// [`LightVisibility::visible`] at the point `r` metres along `ray`
    /// (from [`LightVisibility::ray`] of the same object).
    fn visible_on(&self, ray: &VisRay, r: f64) -> bool {
        self.visible(ray.origin + ray.dir * r)
    }
}

/// A ray along which visibility is queried many times: world origin and
/// direction, and the same in a frame of the [`LightVisibility`] that made
/// it (for the light's distance map, the light's frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VisRay {
    pub origin: Vec3,
    pub dir: Vec3,
    pub local_origin: Vec3,
    pub local_dir: Vec3,
}

impl<T: LightVisibility + ?Sized> LightVisibility for &T {
    fn visible(&self, p: Vec3) -> bool {
        (**self).visible(p)
    }
    fn has_occluders(&self) -> bool {
        (**self).has_occluders()
    }
    fn lit_within_m(&self) -> f64 {
        (**self).lit_within_m()
    }
    fn ray(&self, origin: Vec3, dir: Vec3) -> VisRay {
        (**self).ray(origin, dir)
    }
    fn visible_on(&self, ray: &VisRay, r: f64) -> bool {
        (**self).visible_on(ray, r)
    }
}

/// Nothing blocks the light (a scene without a mesh, or tests).
#[derive(Debug, Clone, Copy, Default)]
pub struct Unoccluded;

impl LightVisibility for Unoccluded {
    fn visible(&self, _p: Vec3) -> bool {
        true
    }
    fn has_occluders(&self) -> bool {
        false
    }
}

/// The parameter interval `[r0, r1]` within `[0, r_max]` over which the ray
/// `origin + r * dir` lies inside the light's one-sided cone, or `None`.
/// The cone is convex (half-angle < 90 deg), so the set is one interval.
pub fn cone_interval(light: &SpotLight, origin: Vec3, dir: Vec3, r_max: f64) -> Option<(f64, f64)> {
    let o = origin - light.position;
    let d = light.direction;
    let c2 = light.cos_half_angle().powi(2);
    let od = o.dot(d);
    let wd = dir.dot(d);
    let a = wd * wd - c2 * dir.norm2();
    let b = 2.0 * (od * wd - c2 * o.dot(dir));
    let k = od * od - c2 * o.norm2();
    cone_interval_of(ConeRay { a, b, k, od, wd }, r_max)
}

/// A ray `o + r w` against the cone (light at the origin of `o`, axis `d`,
/// `c2` the squared cosine of the half-angle): `f(r) = a r^2 + b r + k`
/// is non-negative inside the double cone, `od = o.d`, `wd = w.d`. Lets a
/// caller that casts many rays from one point build it cheaply.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ConeRay {
    pub a: f64,
    pub b: f64,
    pub k: f64,
    pub od: f64,
    pub wd: f64,
}

/// [`cone_interval`] from the ray's coefficients.
#[inline]
pub(crate) fn cone_interval_of(c: ConeRay, r_max: f64) -> Option<(f64, f64)> {
    let ConeRay { a, b, k, od, wd } = c;
    // Intervals of the double cone f(r) = a r^2 + b r + k >= 0.
    let mut pieces: [(f64, f64); 2] = [(f64::NAN, f64::NAN); 2];
    let mut np = 0;
    let scale = a.abs().max(b.abs()).max(k.abs());
    if a.abs() <= 1e-14 * scale.max(1e-300) {
        // linear
        if b.abs() <= 1e-300 {
            if k >= 0.0 {
                pieces[0] = (f64::NEG_INFINITY, f64::INFINITY);
                np = 1;
            }
        } else {
            let r = -k / b;
            pieces[0] = if b > 0.0 {
                (r, f64::INFINITY)
            } else {
                (f64::NEG_INFINITY, r)
            };
            np = 1;
        }
    } else {
        let disc = b * b - 4.0 * a * k;
        if disc < 0.0 {
            if a > 0.0 {
                pieces[0] = (f64::NEG_INFINITY, f64::INFINITY);
                np = 1;
            }
        } else {
            let sq = disc.sqrt();
            let q = -0.5 * (b + b.signum() * sq);
            let (mut r1, mut r2) = if q != 0.0 { (q / a, k / q) } else { (0.0, 0.0) };
            if r1 > r2 {
                std::mem::swap(&mut r1, &mut r2);
            }
            if a > 0.0 {
                pieces[0] = (f64::NEG_INFINITY, r1);
                pieces[1] = (r2, f64::INFINITY);
                np = 2;
            } else {
                pieces[0] = (r1, r2);
                np = 1;
            }
        }
    }
    // Forward nappe: (o + r w) . d >= 0.
    let (h_lo, h_hi) = if wd.abs() < 1e-300 {
        if od >= 0.0 {
            (f64::NEG_INFINITY, f64::INFINITY)
        } else {
            return None;
        }
    } else if wd > 0.0 {
        (-od / wd, f64::INFINITY)
    } else {
        (f64::NEG_INFINITY, -od / wd)
    };
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for &(p0, p1) in &pieces[..np] {
        let a0 = p0.max(h_lo).max(0.0);
        let a1 = p1.min(h_hi).min(r_max);
        if a1 > a0 {
            lo = lo.min(a0);
            hi = hi.max(a1);
        }
    }
    (hi > lo).then_some((lo, hi))
}

/// How the in-scatter line integral is evaluated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineQuadrature {
    /// Gauss–Legendre nodes per lit sub-interval (in the equiangular
    /// variable, see [`inscattered_radiance`]).
    pub nodes: usize,
    /// Points at which the volumetric shadow is probed along the cone
    /// interval to find lit sub-intervals (0: assume all lit).
    pub shadow_probes: usize,
    /// Bisection steps to locate each shadow boundary between probes.
    pub bisection_steps: usize,
    /// Probes of a second walk, made when the first one met the shadow:
    /// a shadowed stretch can hide lit pieces between the first probes
    /// (rays past a large occluder). Ignored unless above `shadow_probes`.
    pub shadowed_probes: usize,
}

impl LineQuadrature {
    /// Accurate settings for the backscatter along camera rays.
    pub const BACKSCATTER: LineQuadrature = LineQuadrature {
        nodes: 24,
        shadow_probes: 48,
        bisection_steps: 24,
        shadowed_probes: 0,
    };
    /// Cheaper settings for the many rays of the ambient integral.
    pub const AMBIENT: LineQuadrature = LineQuadrature {
        nodes: 4,
        shadow_probes: 6,
        bisection_steps: 8,
        shadowed_probes: 24,
    };
}

/// Single-scattered radiance arriving at `origin` from direction `-dir`,
/// gathered along `origin + r dir` for `0 < r < r_max`, in units of the
/// light's `c0` (e- m^2 / sr) times 1/m^2/sr... i.e. the quantity whose
/// camera-side value is the backscatter B:
///
/// `beta omega  int P_HG(cos th) c0 cone(p) vis(p) exp(-beta (|p-l| + r)) / |p-l|^2 dr`
///
/// with `cos th = ((p - l)/|p - l|) . (-dir)`. The `1/|p-l|^2` peak near the
/// light is taken out by the equiangular substitution
/// `r = r* + b tan(theta)` (`r*` the closest approach to the light, `b` its
/// distance), which turns `dr / |p-l|^2` into `dtheta / b`; the remaining
/// integrand is smooth and integrated by Gauss–Legendre per lit
/// sub-interval.
pub fn inscattered_radiance(
    light: &SpotLight,
    medium: &Medium,
    vis: &dyn LightVisibility,
    origin: Vec3,
    dir: Vec3,
    r_max: f64,
    q: LineQuadrature,
) -> f64 {
    if medium.scattering_per_m() <= 0.0 || light.c0 <= 0.0 {
        return 0.0;
    }
    match cone_interval(light, origin, dir, r_max) {
        Some(iv) => inscattered_radiance_on(light, medium, vis, origin, dir, iv, q),
        None => 0.0,
    }
}

// long: the backscatter line integral and its shadow-probe walk, sharing the ray's closures; a hot loop of the renderer, a split waits for an A/B in benches/render.rs on an idle machine
/// [`inscattered_radiance`] over the ray's part `(r0, r1)` inside the cone
/// (as [`cone_interval`] gives it), for callers that already know it.
pub(crate) fn inscattered_radiance_on(
    light: &SpotLight,
    medium: &Medium,
    vis: &dyn LightVisibility,
    origin: Vec3,
    dir: Vec3,
    (r0, r1): (f64, f64),
    q: LineQuadrature,
) -> f64 {
    let sigma_s = medium.scattering_per_m();
    if sigma_s <= 0.0 || light.c0 <= 0.0 {
        return 0.0;
    }
    let l = light.position;
    let rel = origin - l;
    let r_star = -rel.dot(dir);
    let b = (rel + dir * r_star).norm().max(1e-12);
    let th0 = ((r0 - r_star) / b).atan();
    let th1 = ((r1 - r_star) / b).atan();
    let beta = medium.beta_per_m;
    // At r = r* + b tan(theta) the point is b / cos(theta) from the light
    // and the scattering angle's cosine is -sin(theta).
    let integrand = |th: f64| -> f64 {
        let (s, c) = th.sin_cos();
        // (1 + s) / c without cancellation at either end
        let path = if s < 0.0 {
            c / (1.0 - s)
        } else {
            (1.0 + s) / c
        };
        medium.phase(-s) * (-beta * (r_star + b * path)).exp()
    };
    let rule = unit_rule(q.nodes);
    let mut total = 0.0;
    if q.shadow_probes == 0 || !vis.has_occluders() {
        total += rule.integrate(th0, th1, integrand);
    } else {
        let ray = vis.ray(origin, dir);
        let visible = |r: f64| vis.visible_on(&ray, r);
        // Points nearer to the light than `lit_within_m` are lit: in theta
        // that is |theta| < theta_lit (the point is b / cos(theta) from the
        // light). The probes go to the rest of the interval, where shadows
        // can be, in equal theta steps on each side.
        let radius = vis.lit_within_m();
        let theta_lit = if radius > b { (b / radius).acos() } else { 0.0 };
        let (in0, in1) = ((-theta_lit).max(th0), theta_lit.min(th1));
        let r_of = |t: f64| (r_star + b * t).clamp(r0, r1);
        // The probes are walked in order along the ray; where the
        // visibility flips between two, the boundary is bisected and the
        // lit piece before it integrated.
        struct Walk {
            prev: Option<(f64, bool)>,
            seg_start: f64,
            total: f64,
            shadowed: bool,
        }
        let step = |w: &mut Walk, r: f64, lit: bool| {
            w.shadowed |= !lit;
            let Some((prev_r, prev_lit)) = w.prev else {
                w.prev = Some((r, lit));
                return;
            };
            let r = r.max(prev_r);
            if lit != prev_lit {
                let (mut lo, mut hi) = (prev_r, r);
                for _ in 0..q.bisection_steps {
                    let mid = 0.5 * (lo + hi);
                    if visible(mid) == prev_lit {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                let edge = (((0.5 * (lo + hi)) - r_star) / b)
                    .atan()
                    .clamp(w.seg_start, th1);
                if prev_lit {
                    w.total += rule.integrate(w.seg_start, edge, integrand);
                }
                w.seg_start = edge;
            }
            w.prev = Some((r, lit));
        };
        // m probes at the midpoints of m equal steps of [a, b_]; their
        // tangents by the addition theorem (one tan per side)
        let side = |w: &mut Walk, a: f64, b_: f64, m: usize| {
            let step_th = (b_ - a) / m as f64;
            let tan_step = step_th.tan();
            let mut tan_k = (a + 0.5 * step_th).tan();
            for k in 0..m {
                if k > 0 {
                    // (a non-positive denominator can only come from
                    // rounding at the far end, theta -> pi/2: the probe goes
                    // to r1)
                    let den = 1.0 - tan_k * tan_step;
                    tan_k = if den > 0.0 {
                        (tan_k + tan_step) / den
                    } else {
                        f64::INFINITY
                    };
                }
                let r = r_of(tan_k);
                step(w, r, visible(r));
            }
        };
        // One walk over the ray with n probes: the lit pieces' integral, and
        // whether any probe was in shadow.
        let walk_with = |n: usize| -> (f64, bool) {
            let mut walk = Walk {
                prev: None,
                seg_start: th0,
                total: 0.0,
                shadowed: false,
            };
            if in1 <= in0 {
                side(&mut walk, th0, th1, n);
            } else {
                // probes shared between the sides by their lengths, at least
                // one on a side of non-zero length
                let (left, right) = (in0 - th0, th1 - in1);
                let m_left = if left > 0.0 {
                    (((n as f64) * left / (left + right)).round() as usize).max(1)
                } else {
                    0
                };
                if m_left > 0 {
                    side(&mut walk, th0, in0, m_left);
                }
                // the lit part's ends
                step(&mut walk, r_of(in0.tan()), true);
                step(&mut walk, r_of(in1.tan()), true);
                if right > 0.0 {
                    side(&mut walk, in1, th1, n.saturating_sub(m_left).max(1));
                }
            }
            let mut total = walk.total;
            if walk.prev.is_some_and(|(_, lit)| lit) {
                total += rule.integrate(walk.seg_start, th1, integrand);
            }
            (total, walk.shadowed)
        };
        let n = q.shadow_probes.max(2);
        let (first, shadowed) = walk_with(n);
        total = if shadowed && q.shadowed_probes > n {
            walk_with(q.shadowed_probes).0
        } else {
            first
        };
    }
    sigma_s * light.c0 * total / b
}

#[cfg(test)]
mod tests {
    use super::*;

    fn down_light() -> SpotLight {
        SpotLight::new(Vec3::new(0.0, 0.0, 0.2), -Vec3::Z, 30f64.to_radians(), 1.0)
    }

    /// Water with x > 0 and z < 5 cm shadowed: every point nearer than
    /// 15 cm to a light at 20 cm height is lit.
    struct Slab {
        hint_m: f64,
    }

    impl LightVisibility for Slab {
        fn visible(&self, p: Vec3) -> bool {
            !(p.x > 0.0 && p.z < 0.05)
        }
        fn lit_within_m(&self) -> f64 {
            self.hint_m
        }
    }

    #[test]
    fn probes_skip_the_water_known_to_be_lit() {
        let l = down_light();
        let m = Medium::new(5.0, 0.6);
        let coarse = LineQuadrature {
            nodes: 8,
            shadow_probes: 6,
            bisection_steps: 30,
            shadowed_probes: 0,
        };
        let fine = LineQuadrature {
            nodes: 8,
            shadow_probes: 64,
            bisection_steps: 30,
            shadowed_probes: 0,
        };
        let mut gained = 0;
        for (o, d) in [
            // from the floor up through the shadowed slab into the beam
            (Vec3::new(0.03, 0.0, 0.0), Vec3::new(-0.3, 0.1, 1.0)),
            (Vec3::new(0.06, 0.02, 0.0), Vec3::new(-0.5, 0.0, 1.0)),
            // a camera ray down into the slab
            (Vec3::new(-0.05, 0.0, 0.2), Vec3::new(0.4, 0.05, -1.0)),
            // through a corner of the slab: lit, dark for 1.7 cm, lit
            (Vec3::new(-0.01, 0.0, 0.0), Vec3::new(0.3, 0.0, 1.0)),
        ] {
            let d = d.normalized();
            let reference = inscattered_radiance(&l, &m, &Slab { hint_m: 0.0 }, o, d, 0.3, fine);
            let plain = inscattered_radiance(&l, &m, &Slab { hint_m: 0.0 }, o, d, 0.3, coarse);
            let hinted = inscattered_radiance(&l, &m, &Slab { hint_m: 0.149 }, o, d, 0.3, coarse);
            assert!(reference > 0.0);
            // the hint never costs accuracy, and finds the slab's edges
            assert!((hinted - reference).abs() <= (plain - reference).abs() + 1e-9 * reference);
            assert!(
                (hinted - reference).abs() < 1e-6 * reference,
                "{hinted} vs {reference}"
            );
            gained += ((plain - reference).abs() > 1e-4 * reference) as usize;
        }
        assert!(gained > 0, "no ray where six probes alone miss an edge");
    }

    /// Shadow below 12 cm (a shelf under the light) but for a lit layer
    /// 3 cm thick between two plates, which six probes along a ray from
    /// the floor may step over.
    struct Shelf;

    impl LightVisibility for Shelf {
        fn visible(&self, p: Vec3) -> bool {
            p.z > 0.12 || (0.04..0.07).contains(&p.z)
        }
    }

    #[test]
    fn a_ray_that_meets_the_shadow_is_probed_again_densely() {
        let l = down_light();
        let m = Medium::new(5.0, 0.6);
        let first_only = LineQuadrature {
            nodes: 4,
            shadow_probes: 6,
            bisection_steps: 8,
            shadowed_probes: 0,
        };
        let reference = LineQuadrature {
            nodes: 8,
            shadow_probes: 2000,
            bisection_steps: 30,
            shadowed_probes: 0,
        };
        let (mut worst_first, mut worst_dense) = (0.0f64, 0.0f64);
        for (o, d) in [
            (Vec3::new(0.03, 0.0, 0.0), Vec3::new(-0.3, 0.1, 1.0)),
            (Vec3::new(0.06, 0.02, 0.0), Vec3::new(-0.5, 0.0, 1.0)),
            (Vec3::new(-0.02, 0.01, 0.0), Vec3::new(0.2, -0.1, 1.0)),
        ] {
            let d = d.normalized();
            let exact = inscattered_radiance(&l, &m, &Shelf, o, d, 0.3, reference);
            let at = |q| (inscattered_radiance(&l, &m, &Shelf, o, d, 0.3, q) - exact).abs() / exact;
            worst_first = worst_first.max(at(first_only));
            worst_dense = worst_dense.max(at(LineQuadrature::AMBIENT));
        }
        // six probes alone miss lit gaps; the second walk finds them
        assert!(worst_first > 0.05, "{worst_first}");
        assert!(
            worst_dense < 0.01,
            "{worst_dense} (six probes: {worst_first})"
        );
        // a ray that never meets the shadow is not walked twice: the same
        // value as without the second walk
        let (o, d) = (
            Vec3::new(0.0, 0.0, 0.19),
            Vec3::new(0.1, 0.0, -1.0).normalized(),
        );
        let a = inscattered_radiance(&l, &m, &Shelf, o, d, 0.05, first_only);
        let b = inscattered_radiance(&l, &m, &Shelf, o, d, 0.05, LineQuadrature::AMBIENT);
        assert!(a > 0.0);
        assert_eq!(a, b);
    }

    #[test]
    fn cone_interval_matches_membership() {
        let l = down_light();
        // Walk many rays and compare with point membership on a fine grid.
        let dirs = [
            Vec3::new(0.3, 0.1, -1.0),
            Vec3::new(-1.0, 0.2, 0.05),
            Vec3::new(0.0, 0.0, -1.0),
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(1.0, 0.0, 0.0),
        ];
        let origins = [
            Vec3::new(0.05, 0.0, 0.2),
            Vec3::new(0.2, -0.05, 0.1),
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(-0.3, 0.0, 0.05),
        ];
        for o in origins {
            for d in dirs {
                let d = d.normalized();
                let iv = cone_interval(&l, o, d, 1.0);
                for k in 0..2000 {
                    let r = (k as f64 + 0.5) / 2000.0;
                    let inside = l.in_cone(o + d * r);
                    let in_iv = iv.is_some_and(|(a, b)| r >= a && r <= b);
                    // tolerate the grid point nearest a boundary
                    let near =
                        iv.is_some_and(|(a, b)| (r - a).abs() < 1e-3 || (r - b).abs() < 1e-3);
                    assert!(inside == in_iv || near, "o={o:?} d={d:?} r={r} iv={iv:?}");
                }
            }
        }
    }

    /// Brute force: midpoint rule on a very fine grid in r.
    fn brute(light: &SpotLight, m: &Medium, o: Vec3, d: Vec3, r_max: f64) -> f64 {
        let n = 400_000;
        let h = r_max / n as f64;
        let mut s = 0.0;
        for i in 0..n {
            let r = (i as f64 + 0.5) * h;
            let p = o + d * r;
            if !light.in_cone(p) {
                continue;
            }
            let v = p - light.position;
            let dist = v.norm();
            s += m.phase(-v.dot(d) / dist) * (-m.beta_per_m * (dist + r)).exp() / (dist * dist);
        }
        m.scattering_per_m() * light.c0 * s * h
    }

    #[test]
    fn inscatter_matches_fine_midpoint_rule() {
        let l = down_light();
        let m = Medium::new(5.0, 0.6);
        let cam = Vec3::new(0.03, 0.0, 0.2);
        for d in [
            Vec3::new(0.0, 0.0, -1.0),
            Vec3::new(-0.2, 0.1, -1.0),
            Vec3::new(0.15, -0.1, -1.0),
        ] {
            let d = d.normalized();
            let fast = inscattered_radiance(
                &l,
                &m,
                &Unoccluded,
                cam,
                d,
                0.25,
                LineQuadrature::BACKSCATTER,
            );
            let slow = brute(&l, &m, cam, d, 0.25);
            assert!(fast > 0.0);
            assert!(
                (fast - slow).abs() < 2e-4 * slow,
                "d={d:?}: {fast} vs {slow}"
            );
        }
    }

    struct HalfSpaceShadow;
    impl LightVisibility for HalfSpaceShadow {
        // water with x > 0.01 is shadowed
        fn visible(&self, p: Vec3) -> bool {
            p.x <= 0.01
        }
    }

    #[test]
    fn volumetric_shadow_removes_its_part() {
        let l = down_light();
        let m = Medium::new(5.0, 0.6);
        let o = Vec3::new(0.08, 0.0, 0.2);
        let d = Vec3::new(-1.0, 0.0, -1.0).normalized();
        let full =
            inscattered_radiance(&l, &m, &Unoccluded, o, d, 0.3, LineQuadrature::BACKSCATTER);
        let part = inscattered_radiance(
            &l,
            &m,
            &HalfSpaceShadow,
            o,
            d,
            0.3,
            LineQuadrature::BACKSCATTER,
        );
        // independent: integrate only the x <= 0.01 part by brute force
        let n = 300_000;
        let h = 0.3 / n as f64;
        let mut s = 0.0;
        for i in 0..n {
            let r = (i as f64 + 0.5) * h;
            let p = o + d * r;
            if !l.in_cone(p) || p.x > 0.01 {
                continue;
            }
            let v = p - l.position;
            let dist = v.norm();
            s += m.phase(-v.dot(d) / dist) * (-5.0 * (dist + r)).exp() / (dist * dist);
        }
        let expect = 5.0 * s * h;
        assert!(part < full && part > 0.0);
        assert!((part - expect).abs() < 1e-3 * expect, "{part} vs {expect}");
    }
}
